// SPDX-License-Identifier: Apache-2.0
#include "gvla/text/answer.hpp"

#include <ostream>

#include <doctest/doctest.h>

#include <algorithm>
#include <optional>
#include <random>
#include <string>
#include <vector>

namespace {

using gvla::parse_errc;
using gvla::warning_kind;

struct located {
  std::string body;
  std::vector<gvla::parse_warning> warnings;
};

located locate_ok(std::string_view text) {
  located out;
  auto r = gvla::locate_answer(text, out.warnings);
  REQUIRE_MESSAGE(r.has_value(), (r ? std::string() : r.error().what()));
  out.body = std::string(text.substr(r->begin, r->end - r->begin));
  return out;
}

bool has_kind(const std::vector<gvla::parse_warning>& w, warning_kind k) {
  for (const auto& x : w)
    if (x.kind == k) return true;
  return false;
}

const gvla::parse_warning* find_kind(const std::vector<gvla::parse_warning>& w, warning_kind k) {
  for (const auto& x : w)
    if (x.kind == k) return &x;
  return nullptr;
}

}  // namespace

TEST_CASE("parse_errc is a registered error-code enum in category gvla.parse") {
  const std::error_code ec = parse_errc::bad_number;
  CHECK(std::string(ec.category().name()) == "gvla.parse");
  CHECK(ec.message() == "bad number");
  CHECK(ec.value() == 5);
  CHECK(ec == parse_errc::bad_number);
  CHECK(ec != parse_errc::bad_tuple);
  CHECK(gvla::make_error_code(parse_errc::no_answer_block).value() == 1);
  CHECK(gvla::make_error_code(parse_errc::bad_value).value() == 15);
  CHECK(std::string(gvla::make_error_code(parse_errc::bad_value).message()) == "bad value");
  CHECK(gvla::to_string(warning_kind::square_tuple) == "square_tuple");
}

TEST_CASE("locate_answer: the plain block") {
  auto r = locate_ok("<ans>[1, 2]</ans>");
  CHECK(r.body == "[1, 2]");
  CHECK(r.warnings.empty());
}

TEST_CASE("locate_answer: byte offsets into the original text") {
  std::vector<gvla::parse_warning> w;
  const std::string_view text = "ok <ans>xy</ans>";
  auto r = gvla::locate_answer(text, w);
  REQUIRE(r);
  CHECK(r->begin == 8);
  CHECK(r->end == 10);
  REQUIRE(w.size() == 1);
  CHECK(w[0].kind == warning_kind::prose_around_answer);
  CHECK(w[0].offset == 0);
}

TEST_CASE("locate_answer: reasoning block, with and without <think>") {
  {
    auto r = locate_ok("<think>maybe <ans>[0]</ans> is wrong</think><ans>[1]</ans>");
    CHECK(r.body == "[1]");
    REQUIRE(r.warnings.size() == 1);
    CHECK(r.warnings[0].kind == warning_kind::reasoning_block);
    CHECK(r.warnings[0].offset == 0);
  }
  {
    const std::string text = "I think the cube is left.</think>\n<ans>[2]</ans>";
    auto r = locate_ok(text);
    CHECK(r.body == "[2]");
    REQUIRE(r.warnings.size() == 1);
    CHECK(r.warnings[0].kind == warning_kind::unopened_think);
    CHECK(r.warnings[0].offset == text.find("</think>"));
  }
}

TEST_CASE("locate_answer: the last block wins; several blocks warn") {
  const std::string text = "first <ans>[1]</ans> then <ans>[2]</ans>";
  auto r = locate_ok(text);
  CHECK(r.body == "[2]");
  auto* w = find_kind(r.warnings, warning_kind::several_answer_blocks);
  REQUIRE(w);
  CHECK(w->offset == text.rfind("<ans>"));
  CHECK(has_kind(r.warnings, warning_kind::prose_around_answer));
}

TEST_CASE("locate_answer: the paper's angle-bracket tags and letter case") {
  const std::string text = "\xE2\x9F\xA8" "ans\xE2\x9F\xA9[3]\xE2\x9F\xA8/ans\xE2\x9F\xA9";
  auto r = locate_ok(text);
  CHECK(r.body == "[3]");
  REQUIRE(r.warnings.size() == 1);
  CHECK(r.warnings[0].kind == warning_kind::angle_bracket_tags);
  CHECK(r.warnings[0].offset == 0);

  auto u = locate_ok("<ANS>[4]</Ans>");
  CHECK(u.body == "[4]");
  REQUIRE(u.warnings.size() == 1);
  CHECK(u.warnings[0].kind == warning_kind::case_normalised);
}

TEST_CASE("locate_answer: markdown fences around and inside the tags") {
  {
    auto r = locate_ok("```\n<ans>[5]</ans>\n```");
    CHECK(r.body == "[5]");
    REQUIRE(r.warnings.size() == 1);
    CHECK(r.warnings[0].kind == warning_kind::code_fence);
  }
  {
    auto r = locate_ok("<ans>```json\n[6]\n```</ans>");
    CHECK(r.body == "\n[6]\n");
    REQUIRE(r.warnings.size() == 1);
    CHECK(r.warnings[0].kind == warning_kind::code_fence);
    CHECK(r.warnings[0].offset == 5);
  }
  {
    auto r = locate_ok("Here:\n```text\n<ans>[7]</ans>\n```\nDone.");
    CHECK(r.body == "[7]");
    CHECK(has_kind(r.warnings, warning_kind::code_fence));
    CHECK(has_kind(r.warnings, warning_kind::prose_around_answer));
  }
}

TEST_CASE("locate_answer: errors with codes and offsets") {
  std::vector<gvla::parse_warning> w;
  {
    auto r = gvla::locate_answer("no tags here [1]", w);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == parse_errc::no_answer_block);
    CHECK(r.error().offset == 0u);
  }
  {
    auto r = gvla::locate_answer("a <ans>[1, 2", w);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == parse_errc::unclosed_block);
    CHECK(r.error().offset == 2u);
  }
  {
    // The answer only inside the reasoning is not an answer.
    auto r = gvla::locate_answer("<think><ans>[1]</ans></think> done", w);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == parse_errc::no_answer_block);
    CHECK(r.error().offset == 29u);
  }
  {
    auto r = gvla::locate_answer("<think>still thinking <ans>[1]</ans>", w);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == parse_errc::no_answer_block);
    CHECK(r.error().offset == 0u);
  }
  {
    gvla::parse_limits lim;
    lim.max_input_bytes = 8;
    auto r = gvla::locate_answer("<ans>[1]</ans>", w, lim);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == parse_errc::too_large);
    CHECK(r.error().offset == 0u);
  }
  {
    auto r = gvla::locate_answer("", w);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == parse_errc::no_answer_block);
  }
  {
    // A lone '<' or a truncated multibyte tag at the very end is safe.
    auto r = gvla::locate_answer("<ans>x</ans><", w);
    CHECK(r);
    auto r2 = gvla::locate_answer("<ans>x\xE2\x9F", w);
    REQUIRE_FALSE(r2);
    CHECK(r2.error().code == parse_errc::unclosed_block);
  }
}

namespace {
/// The tag searches of locate_answer as separate find_tag / rfind_tag calls (the code
/// before the one-pass scan): the oracle of scan_answer_tags.
gvla::text::answer_tags answer_tags_by_searches(std::string_view text) {
  using namespace gvla::text;
  answer_tags out;
  std::size_t from = 0;
  out.last_think_close = rfind_tag(text, 0, text.size(), "think", true);
  if (out.last_think_close) {
    from = out.last_think_close->pos + out.last_think_close->len;
    out.first_think_open = find_tag(text, 0, out.last_think_close->pos, "think", false);
  }
  out.think_open = find_tag(text, from, text.size(), "think", false);
  out.last_ans_open = rfind_tag(text, from, text.size(), "ans", false);
  if (!out.last_ans_open) return out;
  out.ans_opens = find_tag(text, from, out.last_ans_open->pos, "ans", false) ? 2 : 1;
  out.close_after_last =
      find_tag(text, out.last_ans_open->pos + out.last_ans_open->len, text.size(), "ans", true);
  return out;
}

bool same_tag(const std::optional<gvla::text::tag_match>& a, const std::optional<gvla::text::tag_match>& b) {
  if (a.has_value() != b.has_value()) return false;
  return !a || (a->pos == b->pos && a->len == b->len && a->angle == b->angle && a->exact == b->exact);
}
}  // namespace

TEST_CASE("scan_answer_tags finds the tags of the separate searches (random tag soup)") {
  static const char* pieces[] = {"<ans>", "</ans>", "<ANS>", "</Ans>", ("\xE2\x9F\xA8" "ans\xE2\x9F\xA9"),
                                 "\xE2\x9F\xA8/ans>", "<ans\xE2\x9F\xA9", "<think>", "</think>", "<Think>",
                                 "\xE2\x9F\xA8/think\xE2\x9F\xA9", "</THINK>", "<", "</", "<a", "<an", "<t", "\xE2",
                                 "\xE2\x9F", "\xE2\x9F\xA8", "x", " [1] ", "<action>", ">", "/", "ans", "think"};
  std::mt19937 rng{16};
  for (int trial = 0; trial < 4000; ++trial) {
    std::string text;
    const int n = static_cast<int>(rng() % 12);
    for (int k = 0; k < n; ++k) text += pieces[rng() % (sizeof pieces / sizeof pieces[0])];
    CAPTURE(text);
    const auto got = gvla::text::scan_answer_tags(text);
    const auto want = answer_tags_by_searches(text);
    CHECK(same_tag(got.last_think_close, want.last_think_close));
    if (want.last_think_close) {  // the first <think> matters only before the last </think>
      const bool before = got.first_think_open && got.first_think_open->pos < want.last_think_close->pos;
      CHECK(same_tag(before ? got.first_think_open : std::nullopt, want.first_think_open));
    }
    CHECK(same_tag(got.think_open, want.think_open));
    CHECK(same_tag(got.last_ans_open, want.last_ans_open));
    CHECK(std::min<std::size_t>(got.ans_opens, 2) == want.ans_opens);
    CHECK(same_tag(got.close_after_last, want.close_after_last));
  }
}

TEST_CASE("locate_answer: warnings are capped") {
  std::vector<gvla::parse_warning> w;
  gvla::parse_limits lim;
  lim.max_warnings = 1;
  auto r = gvla::locate_answer("<think>x</think> p <ans>[1]</ans>", w, lim);
  REQUIRE(r);
  CHECK(w.size() == 1);
}

TEST_CASE("text_scanner: punctuation with full-width variants") {
  std::vector<gvla::parse_warning> w;
  const std::string s = " ( \xEF\xBC\x8C \xEF\xBC\xBB ]\xEF\xBC\x89";
  gvla::text_scanner sc(s, 0, s.size(), w);
  CHECK(sc.peek('('));
  CHECK_FALSE(sc.consume(','));
  CHECK(sc.consume('('));
  CHECK(sc.consume(','));
  CHECK(sc.consume('['));
  CHECK(sc.consume(']'));
  CHECK(sc.consume(')'));
  CHECK(sc.at_end());
  REQUIRE(w.size() == 3);
  CHECK(w[0].kind == warning_kind::fullwidth_punctuation);
  CHECK(w[0].offset == 3);
  CHECK(w[1].offset == 7);
  CHECK(w[2].offset == s.size() - 3);
}

TEST_CASE("text_scanner: ideographic and no-break spaces") {
  std::vector<gvla::parse_warning> w;
  const std::string s = "\xE3\x80\x80\xC2\xA0,";
  gvla::text_scanner sc(s, 0, s.size(), w);
  CHECK(sc.consume(','));
  REQUIRE(w.size() == 2);
  CHECK(w[0].kind == warning_kind::fullwidth_punctuation);
  CHECK(w[1].kind == warning_kind::extra_whitespace);
  CHECK(w[1].offset == 3);
}

namespace {

struct number_case {
  const char* text;
  double value;
  std::vector<warning_kind> warnings;
};

}  // namespace

TEST_CASE("text_scanner: numbers in the forms models emit") {
  const std::vector<number_case> cases = {
      {"0.25", 0.25, {}},
      {"  0.25", 0.25, {}},
      {"-0.5", -0.5, {}},
      {"1", 1.0, {warning_kind::integer_value}},
      {"0", 0.0, {warning_kind::integer_value}},
      {".5", 0.5, {warning_kind::leading_dot}},
      {"5.", 5.0, {warning_kind::trailing_dot}},
      {"+0.5", 0.5, {warning_kind::plus_sign}},
      {"2.5e-1", 0.25, {warning_kind::exponent}},
      {"25E-2", 0.25, {warning_kind::exponent}},
      {"\xE2\x88\x92" "0.5", -0.5, {warning_kind::unicode_minus}},
      {"\xEF\xBC\x90\xEF\xBC\x8E\xEF\xBC\x95", 0.5, {warning_kind::fullwidth_punctuation}},
      {"0.1234567890123", 0.1234567890123, {}},
  };
  for (const auto& c : cases) {
    const std::string shown = c.text;
    CAPTURE(shown);
    std::vector<gvla::parse_warning> w;
    const std::string_view s = c.text;
    gvla::text_scanner sc(s, 0, s.size(), w);
    auto v = sc.number();
    REQUIRE_MESSAGE(v.has_value(), (v ? std::string() : v.error().what()));
    CHECK(*v == c.value);
    CHECK(sc.at_end());
    REQUIRE(w.size() == c.warnings.size());
    for (std::size_t i = 0; i < w.size(); ++i) CHECK(w[i].kind == c.warnings[i]);
  }
}

TEST_CASE("text_scanner: a number stops at punctuation and leaves it") {
  std::vector<gvla::parse_warning> w;
  const std::string_view s = "0.5,0.25)";
  gvla::text_scanner sc(s, 0, s.size(), w);
  REQUIRE(sc.number() == 0.5);
  CHECK(sc.offset() == 3);
  CHECK(sc.consume(','));
  REQUIRE(sc.number() == 0.25);
  CHECK(sc.consume(')'));
  CHECK(sc.at_end());
  // "2e" with no exponent digits: the 'e' is not a number character.
  const std::string_view t = "2e,";
  gvla::text_scanner st(t, 0, t.size(), w);
  auto r = st.number();
  REQUIRE_FALSE(r);
  CHECK(r.error().code == parse_errc::bad_number);
  CHECK(r.error().offset == 1u);
}

TEST_CASE("text_scanner: bad numbers have codes and offsets") {
  struct bad {
    const char* text;
    parse_errc code;
    std::size_t offset;
  };
  const std::vector<bad> cases = {
      {"abc", parse_errc::bad_number, 0},      {"  x", parse_errc::bad_number, 2},
      {"nan", parse_errc::bad_number, 0},      {"inf", parse_errc::bad_number, 0},
      {"-", parse_errc::bad_number, 0},        {".", parse_errc::bad_number, 0},
      {"0x1p3", parse_errc::bad_number, 1},    {"0.5.5", parse_errc::bad_number, 3},
      {"1e999", parse_errc::bad_number, 0},    {"", parse_errc::unexpected_end, 0},
      {"   ", parse_errc::unexpected_end, 3},  {"0.5abc", parse_errc::bad_number, 3},
  };
  for (const auto& c : cases) {
    const std::string shown = c.text;
    CAPTURE(shown);
    std::vector<gvla::parse_warning> w;
    const std::string_view s = c.text;
    gvla::text_scanner sc(s, 0, s.size(), w);
    auto r = sc.number();
    REQUIRE_FALSE(r);
    CHECK(r.error().code == c.code);
    CHECK(r.error().offset == c.offset);
  }
  std::vector<gvla::parse_warning> w;
  const std::string long_number = "0." + std::string(100, '1');
  gvla::text_scanner sc(long_number, 0, long_number.size(), w);
  auto r = sc.number();
  REQUIRE_FALSE(r);
  CHECK(r.error().code == parse_errc::bad_number);
  CHECK(r.error().offset == 0u);
}

TEST_CASE("text_scanner: the scanned range is respected") {
  std::vector<gvla::parse_warning> w;
  const std::string_view s = "[0.5]0.75";
  gvla::text_scanner sc(s, 1, 4, w);
  auto v = sc.number();
  REQUIRE(v);
  CHECK(*v == 0.5);
  CHECK(sc.at_end());
  CHECK(sc.offset() == 4);
}

TEST_CASE("text_scanner: quoted strings and tags") {
  std::vector<gvla::parse_warning> w;
  const std::string s = R"( "red \"cube\"" 'mug' )"
                        "\xE2\x80\x9C" "big box\xE2\x80\x9D <action>x</ACTION> \"open";
  gvla::text_scanner sc(s, 0, s.size(), w);
  auto a = sc.quoted();
  REQUIRE(a);
  REQUIRE(*a);
  CHECK(**a == "red \"cube\"");
  auto b = sc.quoted();
  REQUIRE(b);
  CHECK(b->value() == "mug");
  auto c = sc.quoted();
  REQUIRE(c);
  CHECK(c->value() == "big box");
  CHECK_FALSE(sc.quoted());
  CHECK(sc.consume_tag("action", false));
  CHECK_FALSE(sc.consume_tag("action", true));
  sc.seek(sc.offset() + 1);
  CHECK(sc.consume_tag("action", true));
  CHECK(has_kind(w, warning_kind::case_normalised));
  auto d = sc.quoted();
  REQUIRE(d);
  REQUIRE_FALSE(*d);
  CHECK(d->error().code == parse_errc::unclosed_block);
  CHECK(d->error().offset == s.rfind('"'));
}

TEST_CASE("scan_json_nesting: balance, depth limit, strings and stray brackets") {
  using gvla::text::scan_json_nesting;
  constexpr auto npos = std::string_view::npos;
  // The close that balances the first opener; brackets inside strings (with escapes) do not count.
  const std::string_view a = R"(x {"k": "}\"]", "v": [1, {"w": 2}]} tail})";
  const auto na = scan_json_nesting(a, 2, a.size(), 8, true);
  CHECK(na.close == a.find("} tail"));
  CHECK(na.too_deep_at == npos);
  CHECK(na.stray_close == npos);
  // Depth limit: the first bracket past it, in both modes.
  const std::string_view deep = "[[[[1]]]]";
  CHECK(scan_json_nesting(deep, 0, deep.size(), 3, true).too_deep_at == 3);
  CHECK(scan_json_nesting(deep, 0, deep.size(), 3, false).too_deep_at == 3);
  CHECK(scan_json_nesting(deep, 0, deep.size(), 4, false).too_deep_at == npos);
  // A stray close at depth 0 stops a balance scan; a whole-range scan goes on past it.
  const std::string_view stray = "] [[[1]]]";
  CHECK(scan_json_nesting(stray, 0, stray.size(), 8, true).stray_close == 0);
  CHECK(scan_json_nesting(stray, 0, stray.size(), 2, false).too_deep_at == 4);
  // Unbalanced: no close; an unterminated string hides what follows.
  CHECK(scan_json_nesting("{\"a\": [1", 0, 8, 8, true).close == npos);
  CHECK(scan_json_nesting("{\"[[[[", 0, 6, 2, false).too_deep_at == npos);
  // The range is respected, also past the end of the text.
  CHECK(scan_json_nesting("{}", 0, 1, 8, true).close == npos);
  CHECK(scan_json_nesting("{}", 0, 99, 8, true).close == 1);
  static_assert(scan_json_nesting("[{}]", 0, 4, 8, true).close == 3);
}
