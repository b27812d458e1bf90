// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/asm_grammar.hpp"

#include "planning/gbnf_recogniser.hpp"

#include <doctest/doctest.h>

#include <random>
#include <string>

namespace {

using gvla_test::gbnf_grammar;

std::string asm_number(std::mt19937& rng) {
  const int decimals = 1 + static_cast<int>(rng() % 3);
  if (rng() % 10 == 0) return "1." + std::string(static_cast<std::size_t>(decimals), '0');
  std::string s = "0.";
  for (int d = 0; d < decimals; ++d) s += static_cast<char>('0' + rng() % 10);
  return s;
}

std::string asm_sep(std::mt19937& rng) { return rng() % 2 ? ", " : ","; }

// A label of `len` bytes over the whole documented alphabet: a letter, then
// [A-Za-z0-9 _-], not ending in a space.
std::string canonical_label(std::mt19937& rng, std::size_t len) {
  static const std::string letters = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz";
  static const std::string rest = letters + "0123456789 _-";
  std::string l(1, letters[rng() % letters.size()]);
  while (l.size() < len) l += rest[rng() % rest.size()];
  if (l.back() == ' ') l.back() = '_';
  return l;
}

std::string canonical_asm(std::mt19937& rng, std::size_t objects, std::size_t points, std::size_t label_len) {
  std::string s = "<ans>[";
  for (std::size_t o = 0; o < objects; ++o) {
    if (o) s += asm_sep(rng);
    s += "[" + canonical_label(rng, label_len);
    for (std::size_t p = 0; p < points; ++p) s += asm_sep(rng) + "(" + asm_number(rng) + asm_sep(rng) + asm_number(rng) + ")";
    s += "]";
  }
  return s + "]</ans>";
}

gvla::asm_parse_options strict_asm(bool reasoning) {
  gvla::asm_parse_options o;
  o.strict = true;
  o.form.reasoning = reasoning;
  o.form.max_reasoning_chars = 300;
  return o;
}

}  // namespace

TEST_CASE("ASM grammar: exact both ways against strict parsing (generated, canonical, mutated)") {
  for (const bool reasoning : {false, true}) {
    CAPTURE(reasoning);
    const auto opt = strict_asm(reasoning);
    const gbnf_grammar g(gvla::asm_gbnf(opt.form));
    auto strict = [&](const std::string& t) {
      auto r = gvla::parse_asm_answer(t, opt);
      if (r)
        for (const auto& w : r->warnings)
          CHECK((w.kind == gvla::warning_kind::reasoning_block || w.kind == gvla::warning_kind::unopened_think));
      return r.has_value();
    };
    // Canonical answers: every label length 1..256 over the whole alphabet, 3..63 points, up to 64 objects.
    std::mt19937 rng{3};
    std::size_t canon = 0;
    for (std::size_t len = 1; len <= 256; ++len) {
      const std::string a = canonical_asm(rng, 1 + rng() % 3, 3 + rng() % 5, len);
      CHECK_MESSAGE(g.accepts(a), a);
      CHECK_MESSAGE(strict(a), a);
      ++canon;
    }
    for (const auto& [objects, points] : {std::pair{64u, 3u}, std::pair{1u, 63u}, std::pair{2u, 40u}}) {
      const std::string a = canonical_asm(rng, objects, points, 11);
      CHECK(g.accepts(a));
      CHECK(strict(a));
      ++canon;
    }
    CHECK(canon == 259);
    // The issue's answer: a two-word label.
    const std::string green = "<ans>[[green block, (0.1, 0.2), (0.2, 0.2), (0.3, 0.3)]]</ans>";
    CHECK(g.accepts(green));
    CHECK(strict(green));
    // Past the bounds: 257-byte label, 65 objects, 64 points, 2 points.
    const std::string long_label = canonical_asm(rng, 1, 3, 257);
    CHECK_FALSE(g.accepts(long_label));
    CHECK_FALSE(strict(long_label));  // the tolerant parser's own label bound is 256 bytes too
    for (const std::string& over : {canonical_asm(rng, 65, 3, 4), canonical_asm(rng, 1, 64, 4), canonical_asm(rng, 1, 2, 4)}) {
      CHECK_FALSE(g.accepts(over));
      CHECK_FALSE(strict(over));
      CHECK(gvla::parse_asm_answer(over).has_value());  // the tolerant parser takes them
    }
    // Generated and mutated.
    std::size_t generated = 0, mutated = 0, agree = 0, in_language = 0;
    for (int i = 0; i < 2000; ++i) {
      const std::string a = g.generate(rng, 5, 40);
      ++generated;
      const bool s = strict(a), m = g.accepts(a);
      CHECK_MESSAGE(m, a);
      CHECK_MESSAGE(s, a);
      agree += s == m;
      in_language += m;
      for (int k = 0; k < 5; ++k) {
        std::string mt = a;
        for (std::size_t e = 0, edits = 1 + rng() % 3; e < edits; ++e) gvla_test::mutate_text(mt, rng);
        ++mutated;
        const bool sm = strict(mt), mm = g.accepts(mt);
        CHECK_MESSAGE(sm == mm, (std::string(mm ? "in the grammar, strict rejects: " : "not in the grammar, strict accepts: ") + mt));
        agree += sm == mm;
        in_language += mm;
      }
    }
    MESSAGE(std::string(reasoning ? "ASM grammar (reasoning)" : "ASM grammar"), ": ", generated, " generated + ", mutated,
            " mutated, agreement ", agree, "/", generated + mutated, ", in the language ", in_language);
    CHECK(generated + mutated >= 10000);
    CHECK(agree == generated + mutated);
    CHECK(in_language > generated + 200);
  }
}

TEST_CASE("ASM strict mode: error codes and offsets") {
  using gvla::parse_errc;
  const auto st = strict_asm(false);
  struct bad {
    std::string text;
    parse_errc code;
    std::size_t offset;
  };
  const std::vector<bad> cases{
      {"<ans>[[cube, (0.1, 0.2), (0.2, 0.2), (0.3, 1.2)]]</ans>", parse_errc::value_out_of_range, 43},
      {"<ans>[[cube, (0.1, 0.2), (0.2, 0.2), (0.3, 0.1234)]]</ans>", parse_errc::bad_number, 43},
      {"<ans>[[cube , (0.1, 0.2), (0.2, 0.2), (0.3, 0.3)]]</ans>", parse_errc::bad_value, 11},
      {"<ans>[[cube!, (0.1, 0.2), (0.2, 0.2), (0.3, 0.3)]]</ans>", parse_errc::bad_value, 11},
      {"<ans>[[3d cube, (0.1, 0.2), (0.2, 0.2), (0.3, 0.3)]]</ans>", parse_errc::missing_label, 7},
      {"<ans>[[\"cube\", (0.1, 0.2), (0.2, 0.2), (0.3, 0.3)]]</ans>", parse_errc::missing_label, 7},
      {"<ans>[[cube, (0.1, 0.2), (0.2, 0.2)]]</ans>", parse_errc::missing_field, 35},
      {"<ans>[[cube,\n(0.1, 0.2), (0.2, 0.2), (0.3, 0.3)]]</ans>", parse_errc::unexpected_character, 12},
      {"<ans>[[cube, (0.1, 0.2), (0.2, 0.2), (0.3, 0.3)]]</ans> ", parse_errc::unexpected_character, 55},
  };
  for (const auto& c : cases) {
    CAPTURE(c.text);
    auto r = gvla::parse_asm_answer(c.text, st);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == c.code);
    CHECK(r.error().offset == c.offset);
  }
  auto grid = st;
  grid.coordinates = gvla::asm_coordinates::grid_1000;
  CHECK(gvla::parse_asm_answer("<ans>[[cube, (0.1, 0.2), (0.2, 0.2), (0.3, 0.3)]]</ans>", grid).error().code ==
        parse_errc::bad_value);
}

TEST_CASE("JSON ASM GBNF: admits only schema-valid documents, and the canonical ones") {
  const gbnf_grammar g(gvla::asm_json_gbnf());
  gvla::asm_parse_options st;
  st.strict = true;
  std::mt19937 rng{9};
  std::size_t mutants = 0, admitted = 0;
  for (int i = 0; i < 1000; ++i) {
    const std::string doc = g.generate(rng, 4, 40);
    auto r = gvla::parse_asm_json(doc, st);
    REQUIRE_MESSAGE(r, std::string(doc + " : " + (r ? std::string() : r.error().what())));
    for (int k = 0; k < 4; ++k) {
      std::string m = doc;
      gvla_test::mutate_text(m, rng);
      ++mutants;
      if (g.accepts(m)) {
        ++admitted;
        CHECK_MESSAGE(gvla::parse_asm_json(m, st), m);
      }
    }
  }
  MESSAGE("JSON ASM GBNF: 1000 generated + ", mutants, " mutated, ", admitted, " mutants admitted, all strictly valid");
  CHECK(g.accepts(R"({"objects":[{"label":"green block","points":[[0.1, 0.2], [1, 0], [0.1234567890123456, 1.0]]}]})"));
  CHECK_FALSE(g.accepts(R"({"objects":[{"label":"green block","points":[[0.1, 0.2], [1, 0], [1.5, 1.0]]}]})"));
}

TEST_CASE("JSON ASM answers: a key the format does not name is ignored with a warning at its value") {
  const std::string text = R"({"objects": [{"label": "cube", "colour": "red", "points": [[0.1, 0.2], [0.2, 0.2], [0.3, 0.2]]}], "n": 1})";
  auto r = gvla::parse_asm_json(text);
  REQUIRE(r);
  CHECK(r->objects.size() == 1);
  REQUIRE(r->warnings.size() == 2);
  CHECK(r->warnings[0].kind == gvla::warning_kind::unknown_key);
  CHECK(r->warnings[0].offset == text.rfind('1'));  // at the value, as errors are
  CHECK(r->warnings[1].kind == gvla::warning_kind::unknown_key);
  CHECK(r->warnings[1].offset == text.find("\"red\""));
  CHECK(gvla::to_string(gvla::warning_kind::unknown_key) == "unknown_key");
}

TEST_CASE("JSON ASM answers with a member name twice are bad_value at the second name") {
  const std::string label = R"({"objects": [{"label": "cube", "label": "bowl", "points": [[0.1, 0.2], [0.2, 0.2], [0.3, 0.2]]}]})";
  auto c = gvla::parse_asm_json(label);
  REQUIRE_FALSE(c);
  CHECK(c.error().code == gvla::parse_errc::bad_value);
  CHECK(c.error().offset == label.rfind("\"label\""));
  // Strict mode refuses it the same way.
  gvla::asm_parse_options strict;
  strict.strict = true;
  auto s = gvla::parse_asm_json(label, strict);
  REQUIRE_FALSE(s);
  CHECK(s.error().code == gvla::parse_errc::bad_value);
}

TEST_CASE("JSON ASM answers: errors at the offending value; strict = the schema") {
  using gvla::parse_errc;
  auto ok = gvla::parse_asm_json(R"({"objects": [{"label": "cube", "points": [[0.1, 0.2], [0.2, 0.2], [0.3, 0.2]]}]})");
  REQUIRE(ok);
  REQUIRE(ok->objects.size() == 1);
  CHECK(ok->objects[0].label == "cube");
  CHECK(ok->objects[0].offset == 13u);
  CHECK(ok->objects[0].points_n[2] == Eigen::Vector2d(0.3, 0.2));
  auto a = gvla::parse_asm_json(R"({"objects": [{"points": [[0.1, 0.2], [0.2, 0.2], [0.3, 0.2]]}]})");
  CHECK(a.error().code == parse_errc::missing_label);
  auto b = gvla::parse_asm_json(R"({"objects": [{"label": "c", "points": [[0.1, 0.2], [0.2, 0.2]]}]})");
  CHECK(b.error().code == parse_errc::missing_field);
  const std::string out = R"({"objects": [{"label": "c", "points": [[0.1, 0.2], [0.2, 1.2], [0, 0]]}]})";
  auto c = gvla::parse_asm_json(out);
  CHECK(c.error().code == parse_errc::value_out_of_range);
  CHECK(c.error().index == 0u);
  CHECK(c.error().offset == out.find("1.2"));
  const std::string huge = R"({"objects": [{"label": "c", "points": [[0.1, 0.2], [0.2, 1e999], [0, 0]]}]})";
  auto h = gvla::parse_asm_json(huge);
  CHECK(h.error().code == parse_errc::bad_number);
  CHECK(h.error().offset == huge.find("1e999"));
  gvla::asm_parse_options st;
  st.strict = true;
  const std::string extra = R"({"objects": [{"label": "c", "points": [[0.1, 0.2], [0.2, 0.2], [0, 0]], "z": 0}]})";
  CHECK(gvla::parse_asm_json(extra).has_value());
  CHECK(gvla::parse_asm_json(extra, st).error().offset == extra.find("0}"));
  std::string long_label = R"({"objects": [{"label": ")" + std::string(257, 'a') + R"(", "points": [[0.1, 0.2], [0.2, 0.2], [0, 0]]}]})";
  CHECK(gvla::parse_asm_json(long_label).has_value());
  CHECK(gvla::parse_asm_json(long_label, st).error().code == parse_errc::bad_value);
  const auto s = gvla::asm_json_schema();
  CHECK(s["properties"]["objects"]["items"]["properties"]["points"]["minItems"] == 3);
  CHECK(s["properties"]["objects"]["maxItems"] == 64);
  const auto k = gvla::asm_constraint(gvla::output_constraint::kind::json_schema);
  CHECK(nlohmann::json::parse(k.text) == s);
  CHECK(k.gbnf == gvla::asm_json_gbnf());
  CHECK(gvla::asm_constraint(gvla::output_constraint::kind::gbnf).text == gvla::asm_gbnf());
}
