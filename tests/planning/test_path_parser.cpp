// SPDX-License-Identifier: Apache-2.0
#include "gvla/planning/path_parser.hpp"

#include "gvla/planning/grammar.hpp"
#include "planning/planning_test_util.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <set>

namespace {

using gvla::gripper_action;
using gvla::parse_errc;
using gvla::path_step;
using W = gvla::warning_kind;

using gvla::test::A;
using gvla::test::P;
constexpr auto OPEN = gripper_action::open_gripper;
constexpr auto CLOSE = gripper_action::close_gripper;
constexpr auto GRASP = gripper_action::grasp;

bool same_steps(const gvla::unit_path& a, const gvla::unit_path& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (!a[i].same_as(b[i])) return false;
  return true;
}

std::set<W> kinds(const std::vector<gvla::parse_warning>& w) {
  std::set<W> k;
  for (const auto& x : w) k.insert(x.kind);
  return k;
}

struct good_case {
  std::string name;
  std::string text;
  gvla::unit_path steps;
  std::set<W> warnings;
};

struct bad_case {
  std::string name;
  std::string text;
  parse_errc code;
  std::size_t offset;
};

}  // namespace

TEST_CASE("the issue's example parses exactly, without warnings") {
  const std::string t =
      "<ans>[(0.25, 0.32, 0.10), (0.32, 0.17, 0.10), <action>Close Gripper</action>, (0.13, 0.24, 0.10), "
      "<action>Open Gripper</action>, (0.74, 0.21, 0.20), <action>Grasp</action>]</ans>";
  auto r = gvla::parse_path(t);
  REQUIRE(r);
  CHECK(same_steps(r->steps, {P(0.25, 0.32, 0.10), P(0.32, 0.17, 0.10), A(CLOSE), P(0.13, 0.24, 0.10), A(OPEN),
                              P(0.74, 0.21, 0.20), A(GRASP)}));
  CHECK(r->warnings.empty());
  CHECK(r->steps[0].offset == 6);
  CHECK(r->steps[2].offset == t.find("<action>Close"));
  gvla::path_parse_settings strict;
  strict.strict = true;
  CHECK(gvla::parse_path(t, strict));
}

TEST_CASE("table of real-world answer shapes") {
  const std::string reasoning =
      "Okay, the cube is at (0.25, 0.21, 0.11), so I should Close Gripper there, then maybe "
      "<action>Open Gripper</action> at (9, 9, 9)... Let me format: <ans>[(0.9, 0.9, 0.9)]</ans> no wait.\n";
  const std::vector<good_case> cases{
      {"R1 reasoning block with <think>",
       "<think>\n" + reasoning + "</think>\n\n<ans>[(0.25, 0.21, 0.20), <action>Grasp</action>]</ans>",
       {P(0.25, 0.21, 0.20), A(GRASP)},
       {W::reasoning_block}},
      {"R1 reasoning without the opening <think>",
       reasoning + "</think><ans>[(0.25, 0.21, 0.20), <action>Grasp</action>]</ans>",
       {P(0.25, 0.21, 0.20), A(GRASP)},
       {W::unopened_think}},
      {"fenced with prose",
       "Here is the trajectory:\n```\n<ans>[(0.1, 0.2, 0.3),\n (0.4, 0.5, 0.6)]</ans>\n```\nHope this helps!",
       {P(0.1, 0.2, 0.3), P(0.4, 0.5, 0.6)},
       {W::code_fence, W::prose_around_answer}},
      {"fence inside the tags", "<ans>```json\n[(0.1, 0.2, 0.3)]\n```</ans>", {P(0.1, 0.2, 0.3)}, {W::code_fence}},
      {"several answer blocks: the last wins",
       "First try <ans>[(0.9, 0.9, 0.9)]</ans>, corrected: <ans>[(0.1, 0.1, 0.1)]</ans>",
       {P(0.1, 0.1, 0.1)},
       {W::several_answer_blocks, W::prose_around_answer}},
      {"the paper's angle brackets and spacing",
       "\xE2\x9F\xA8" "ans\xE2\x9F\xA9[(0.25, 0.32, 0.10), \xE2\x9F\xA8" "action\xE2\x9F\xA9  Close Gripper\xE2\x9F\xA8/action\xE2\x9F\xA9,(0.74,\n"
       " 0.21, 0.20)]\xE2\x9F\xA8/ans\xE2\x9F\xA9",
       {P(0.25, 0.32, 0.10), A(CLOSE), P(0.74, 0.21, 0.20)},
       {W::angle_bracket_tags, W::extra_whitespace}},
      {"the paper's double comma", "<ans>[(0.23, 0.24, ,0.11)]</ans>", {P(0.23, 0.24, 0.11)}, {W::double_comma}},
      {"the paper's trailing '...' is not accepted, but trailing commas are",
       "<ans>[(0.1, 0.2, 0.3,), <action>Grasp</action>,   ]</ans>",
       {P(0.1, 0.2, 0.3), A(GRASP)},
       {W::trailing_comma}},
      {"square tuples", "<ans>[[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]</ans>", {P(0.1, 0.2, 0.3), P(0.4, 0.5, 0.6)},
       {W::square_tuple}},
      {"unwrapped list starting with a square tuple", "<ans>[0.1, 0.2, 0.3], (0.4, 0.5, 0.6)</ans>",
       {P(0.1, 0.2, 0.3), P(0.4, 0.5, 0.6)},
       {W::square_tuple, W::unwrapped_list}},
      {"unwrapped list", "<ans>(0.1, 0.2, 0.3), <action>Open Gripper</action></ans>", {P(0.1, 0.2, 0.3), A(OPEN)},
       {W::unwrapped_list}},
      {"newlines everywhere", "<ans>\n[\n(\n0.1\n,\n0.2\n,\n0.3\n)\n,\n<action>\nGrasp\n</action>\n]\n</ans>",
       {P(0.1, 0.2, 0.3), A(GRASP)},
       {W::extra_whitespace}},
      {"case and spacing of actions",
       "<ANS>[(0.1, 0.2, 0.3), <Action>close   gripper</ACTION>, <action>OpenGripper</action>, "
       "<action>open_gripper</action>]</ans>",
       {P(0.1, 0.2, 0.3), A(CLOSE), A(OPEN), A(OPEN)},
       {W::case_normalised, W::extra_whitespace, W::missing_whitespace}},
      {"number forms", "<ans>[(0, 1, .5), (+0.25, 2.5e-1, 0.30)]</ans>", {P(0, 1, 0.5), P(0.25, 0.25, 0.3)},
       {W::integer_value, W::leading_dot, W::plus_sign, W::exponent}},
      {"full-width punctuation and unicode minus",
       "<ans>[\xEF\xBC\x88" "0.1\xEF\xBC\x8C 0.2, \xE2\x88\x92" "0.3\xEF\xBC\x89]</ans>",
       {P(0.1, 0.2, -0.3)},
       {W::fullwidth_punctuation, W::unicode_minus}},
      {"gripper words and numbers in prose before the answer do not leak",
       "I will Close Gripper at (0.5, 0.5, 0.5) and Grasp. <ans>[(0.2, 0.2, 0.2)]</ans>",
       {P(0.2, 0.2, 0.2)},
       {W::prose_around_answer}},
  };
  for (const auto& c : cases) {
    CAPTURE(c.name);
    auto r = gvla::parse_path(c.text);
    REQUIRE_MESSAGE(r, (r ? std::string() : r.error().what()));
    CHECK(same_steps(r->steps, c.steps));
    CHECK(kinds(r->warnings) == c.warnings);
    for (const auto& w : r->warnings) CHECK(w.offset < c.text.size());
  }
}

TEST_CASE("table of malformed answers: exact code and byte offset") {
  const std::vector<bad_case> cases{
      {"no answer block", "I think we should move to (0.1, 0.2, 0.3).", parse_errc::no_answer_block, 0},
      {"answer only inside the reasoning", "<think><ans>[(0.1, 0.2, 0.3)]</ans></think> done", parse_errc::no_answer_block,
       43},
      {"truncated reasoning", "<think>the cube is at (0.1", parse_errc::no_answer_block, 0},
      {"unclosed block", "ok <ans>[(0.1, 0.2, 0.3)", parse_errc::unclosed_block, 3},
      {"empty list", "<ans>[]</ans>", parse_errc::empty_answer, 5},
      {"empty body", "<ans>  </ans>", parse_errc::empty_answer, 5},
      {"two numbers", "<ans>[(0.1, 0.2)]</ans>", parse_errc::bad_tuple, 6},
      {"four numbers", "<ans>[(0.1, 0.2, 0.3, 0.4)]</ans>", parse_errc::bad_tuple, 6},
      {"missing comma in a tuple", "<ans>[(0.1 0.2, 0.3)]</ans>", parse_errc::bad_tuple, 11},
      {"unclosed tuple", "<ans>[(0.1, 0.2, 0.3</ans>", parse_errc::bad_tuple, 6},
      {"mismatched bracket", "<ans>[(0.1, 0.2, 0.3]]</ans>", parse_errc::bad_tuple, 20},
      {"a word for a number", "<ans>[(0.1, high, 0.3)]</ans>", parse_errc::bad_number, 12},
      {"nan", "<ans>[(0.1, nan, 0.3)]</ans>", parse_errc::bad_number, 12},
      {"a number with junk", "<ans>[(0.1, 0.2x, 0.3)]</ans>", parse_errc::bad_number, 15},
      {"two dots", "<ans>[(0.1, 0.2.3, 0.3)]</ans>", parse_errc::bad_number, 15},
      {"overflow", "<ans>[(0.1, 1e999, 0.3)]</ans>", parse_errc::bad_number, 12},
      {"unknown action", "<ans>[(0.1, 0.2, 0.3), <action>Rotate Wrist</action>]</ans>", parse_errc::unknown_action, 31},
      {"empty action", "<ans>[(0.1, 0.2, 0.3), <action> </action>]</ans>", parse_errc::unknown_action, 31},
      {"unclosed action", "<ans>[(0.1, 0.2, 0.3), <action>Grasp]</ans>", parse_errc::unclosed_block, 23},
      {"action not closed before the next", "<ans>[<action>Grasp, <action>Grasp</action>]</ans>",
       parse_errc::unclosed_block, 6},
      {"bare action word", "<ans>[(0.1, 0.2, 0.3), Close Gripper]</ans>", parse_errc::unexpected_character, 23},
      {"missing comma between steps", "<ans>[(0.1, 0.2, 0.3) (0.4, 0.5, 0.6)]</ans>", parse_errc::unexpected_character,
       22},
      {"list not closed", "<ans>[(0.1, 0.2, 0.3),</ans>", parse_errc::unexpected_end, 22},
      {"text after the list", "<ans>[(0.1, 0.2, 0.3)] and then</ans>", parse_errc::unexpected_character, 23},
      {"triple nesting", "<ans>[[[0.1, 0.2, 0.3]]]</ans>", parse_errc::bad_tuple, 7},
      {"stray closing action tag", "<ans>[</action>]</ans>", parse_errc::unexpected_character, 6},
      {"the paper's ellipsis", "<ans>[(0.1, 0.2, 0.3), ...]</ans>", parse_errc::unexpected_character, 23},
  };
  for (const auto& c : cases) {
    CAPTURE(c.name);
    auto r = gvla::parse_path(c.text);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == c.code);
    CHECK(r.error().offset == c.offset);
    if (r.error().offset != c.offset) MESSAGE(r.error().what());
    CHECK_FALSE(r.error().message.empty());
  }
}

TEST_CASE("limits: huge input, too many steps, capped warnings; strict mode") {
  gvla::path_parse_settings st;
  st.limits.max_input_bytes = 64;
  auto big = gvla::parse_path(std::string(65, ' '), st);
  REQUIRE_FALSE(big);
  CHECK(big.error().code == parse_errc::too_large);
  std::string many = "<ans>[";
  for (int i = 0; i < 30; ++i) many += "(0.1, 0.2, 0.3),,";
  many += "]</ans>";
  st = {};
  st.limits.max_items = 20;
  st.limits.max_warnings = 5;
  auto r = gvla::parse_path(many, st);
  REQUIRE_FALSE(r);
  CHECK(r.error().code == parse_errc::too_many_items);
  st.limits.max_items = 30;
  auto ok = gvla::parse_path(many, st);
  REQUIRE(ok);
  CHECK(ok->steps.size() == 30);
  CHECK(ok->warnings.size() == 5);
  st.strict = true;
  auto s = gvla::parse_path(many, st);
  REQUIRE_FALSE(s);
  CHECK(s.error().code == parse_errc::unexpected_character);
  CHECK(s.error().offset == many.find(",,"));  // the first deviation: two commas
}

TEST_CASE("a completion with a separate reasoning field: only the text is read") {
  gvla::completion c;
  c.reasoning = "Maybe <ans>[(0.9, 0.9, 0.9), <action>Grasp</action>]</ans>";
  c.text = "<ans>[(0.1, 0.2, 0.3)]</ans>";
  auto r = gvla::parse_path(c);
  REQUIRE(r);
  CHECK(same_steps(r->steps, {P(0.1, 0.2, 0.3)}));
  CHECK(r->warnings.empty());
  c.text = "no answer here";
  auto e = gvla::parse_path(c);
  REQUIRE_FALSE(e);
  CHECK(e.error().code == parse_errc::no_answer_block);
}

TEST_CASE("huge answers and deep nesting are bounded") {
  // 5000 points (~100 kB): more than the default 4096 items.
  std::string big = "<think>" + std::string(200000, 'x') + "</think><ans>[";
  for (int i = 0; i < 5000; ++i) big += "(0.1, 0.2, 0.3), ";
  big += "]</ans>";
  auto r = gvla::parse_path(big);
  REQUIRE_FALSE(r);
  CHECK(r.error().code == parse_errc::too_many_items);
  CHECK(r.error().offset == big.find("<ans>[") + 6 + 4096 * 17);
  // Over 1 MiB in total.
  auto h = gvla::parse_path(std::string((1u << 20) + 1, '('));
  REQUIRE_FALSE(h);
  CHECK(h.error().code == parse_errc::too_large);
  // 100000 nested brackets: an error at the third bracket, no recursion.
  const std::string deep = "<ans>" + std::string(100000, '[') + std::string(100000, ']') + "</ans>";
  auto d = gvla::parse_path(deep);
  REQUIRE_FALSE(d);
  CHECK(d.error().code == parse_errc::bad_tuple);
  CHECK(d.error().offset == 7u);
  const std::string deep_json = std::string(100000, '[') + std::string(100000, ']');
  auto dj = gvla::parse_path_json(deep_json);
  REQUIRE_FALSE(dj);
  CHECK(dj.error().code == parse_errc::too_deep);
  CHECK(dj.error().offset == 8u);
}

TEST_CASE("path_parse_settings::validate: every field, and both parsers return the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::planning_errc::invalid_settings;
  CHECK(gvla::path_parse_settings{}.validate());
  gvla::path_parse_settings s;
  std::string field;
  SUBCASE("limits.max_input_bytes") {
    field = "path_parse_settings::limits.max_input_bytes";
    s.limits.max_input_bytes = 0;
  }
  SUBCASE("limits.max_depth") {
    field = "path_parse_settings::limits.max_depth";
    s.limits.max_depth = 0;
  }
  SUBCASE("limits.max_items") {
    field = "path_parse_settings::limits.max_items";
    s.limits.max_items = 0;
  }
  SUBCASE("form.max_points: no answer has 0 points, tolerant or strict") {
    field = "path_form::max_points";
    s.form.max_points = 0;
  }
  SUBCASE("limits.max_warnings and strict: any value") {
    s.limits.max_warnings = 0;
    s.strict = true;
    CHECK(s.validate());
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    check_setting_error(gvla::parse_path("<ans>[(0.1, 0.2, 0.3)]</ans>", s), bad, field);
    check_setting_error(gvla::parse_path_json(R"({"steps": [{"point": [0.1, 0.2, 0.3]}]})", s), bad, field);
  }
}
