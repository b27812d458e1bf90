// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/asm_parser.hpp"
#include "test_util.hpp"

#include <ostream>

#include <doctest/doctest.h>

#include <string>
#include <vector>

namespace {

using gvla::parse_errc;
using gvla::warning_kind;
using WK = warning_kind;

struct expected_object {
  std::string label;
  std::vector<std::pair<double, double>> points;
};

struct good_case {
  std::string name;
  std::string text;
  std::vector<expected_object> objects;
  std::vector<WK> warnings;  // kinds, in order
};

const std::vector<expected_object> cube3 = {{"cube", {{0.25, 0.21}, {0.22, 0.23}, {0.23, 0.24}}}};
const std::vector<expected_object> cube_mat = {
    {"red cube", {{0.25, 0.21}, {0.22, 0.23}, {0.23, 0.24}}},
    {"green mat", {{0.5, 0.5}, {0.6, 0.4}, {0.55, 0.45}}},
};

std::vector<good_case> good_cases() {
  const std::string canonical = "[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]";
  const std::string two =
      "[[red cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)],\n[green mat,(0.5, 0.5),(0.6, 0.4),(0.55, 0.45)]]";
  return {
      {"canonical", "<ans>" + canonical + "</ans>", cube3, {}},
      {"two objects with spaces in labels, newline", "<ans>" + two + "</ans>", cube_mat, {}},
      {"paper angle brackets",
       "\xE2\x9F\xA8" "ans\xE2\x9F\xA9" + two + "\xE2\x9F\xA8/ans\xE2\x9F\xA9", cube_mat, {WK::angle_bracket_tags}},
      {"deepseek reasoning", "<think>The cube is at (0.3, 0.2)... maybe 0.25</think>\n\n<ans>" + canonical + "</ans>",
       cube3, {WK::reasoning_block}},
      {"reasoning without opening tag", "Looking at the image, 3 points.\n</think>\n<ans>" + canonical + "</ans>",
       cube3, {WK::unopened_think}},
      {"markdown fence inside", "<ans>\n```json\n" + canonical + "\n```\n</ans>", cube3, {WK::code_fence}},
      {"markdown fence around", "```\n<ans>" + canonical + "</ans>\n```", cube3, {WK::code_fence}},
      {"prose around, last block wins",
       "Sure! Format: <ans>[[x,(0.9,0.9)]]</ans>. My answer:\n<ans>" + canonical + "</ans>\nHope it helps.", cube3,
       {WK::several_answer_blocks, WK::prose_around_answer}},
      {"extra whitespace and newlines",
       "<ans>\n[\n  [ cube ,\n    ( 0.25 ,0.21 ) ,\n    (0.22,\n 0.23),(0.23,0.24)\n  ]\n]\n</ans>", cube3, {}},
      {"trailing commas",
       "<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24),],]</ans>", cube3, {WK::trailing_comma, WK::trailing_comma}},
      {"trailing comma inside a point", "<ans>[[cube,(0.25, 0.21,),(0.22, 0.23),(0.23, 0.24)]]</ans>", cube3,
       {WK::trailing_comma}},
      {"double comma", "<ans>[[cube,,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>", cube3, {WK::double_comma}},
      {"square tuples", "<ans>[[cube,[0.25, 0.21],[0.22, 0.23],[0.23, 0.24]]]</ans>", cube3,
       {WK::square_tuple, WK::square_tuple, WK::square_tuple}},
      {"integers", "<ans>[[corner,(0, 1),(1, 0)]]</ans>", {{"corner", {{0.0, 1.0}, {1.0, 0.0}}}},
       {WK::integer_value, WK::integer_value, WK::integer_value, WK::integer_value}},
      {"leading dot and exponent", "<ans>[[cube,(.25, 2.1e-1),(0.22, 0.23),(0.23, 0.24)]]</ans>", cube3,
       {WK::leading_dot, WK::exponent}},
      {"full-width commas",
       "<ans>[[cube\xEF\xBC\x8C(0.25\xEF\xBC\x8C 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>", cube3,
       {WK::fullwidth_punctuation, WK::fullwidth_punctuation}},
      {"full-width parens and brackets",
       "<ans>\xEF\xBC\xBB[cube,\xEF\xBC\x88" "0.25, 0.21\xEF\xBC\x89,(0.22, 0.23),(0.23, 0.24)]\xEF\xBC\xBD</ans>",
       cube3,
       {WK::fullwidth_punctuation, WK::fullwidth_punctuation, WK::fullwidth_punctuation, WK::fullwidth_punctuation}},
      {"unicode minus zero", "<ans>[[edge,(\xE2\x88\x92" "0, 0.5),(0.5, 0.5)]]</ans>", {{"edge", {{-0.0, 0.5}, {0.5, 0.5}}}},
       {WK::unicode_minus, WK::integer_value}},
      {"double-quoted label", "<ans>[[\"red cube\",(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>",
       {{"red cube", {{0.25, 0.21}, {0.22, 0.23}, {0.23, 0.24}}}}, {WK::quoted_label}},
      {"single-quoted label with comma", "<ans>[['cube, small',(0.25, 0.21)]]</ans>",
       {{"cube, small", {{0.25, 0.21}}}}, {WK::quoted_label}},
      {"unwrapped single object", "<ans>[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]</ans>", cube3,
       {WK::unwrapped_list}},
      {"unwrapped several objects",
       "<ans>[red cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)],\n[green mat,(0.5, 0.5),(0.6, 0.4),(0.55, 0.45)]</ans>",
       cube_mat, {WK::unwrapped_list}},
      {"upper-case tags", "<ANS>" + canonical + "</ANS>", cube3, {WK::case_normalised}},
      {"plus sign", "<ans>[[cube,(+0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>", cube3, {WK::plus_sign}},
      {"label with digits and hyphen", "<ans>[[3D-printed part_2,(0.1, 0.2)]]</ans>",
       {{"3D-printed part_2", {{0.1, 0.2}}}}, {}},
  };
}

struct bad_case {
  std::string name;
  std::string text;
  parse_errc code;
  std::size_t offset;
  std::optional<std::size_t> index{};
};

std::vector<bad_case> bad_cases() {
  auto at = [](const std::string& s, const std::string& needle, std::size_t skip = 0) {
    std::size_t p = s.find(needle);
    for (std::size_t i = 0; i < skip; ++i) p = s.find(needle, p + 1);
    return p;
  };
  std::vector<bad_case> v;
  auto add = [&](std::string name, std::string text, parse_errc code, std::size_t offset,
                 std::optional<std::size_t> index = std::nullopt) {
    v.push_back({std::move(name), std::move(text), code, offset, index});
  };
  add("no tags", "[[cube,(0.25, 0.21)]]", parse_errc::no_answer_block, 0);
  add("unclosed", "x <ans>[[cube,(0.25, 0.21)]]", parse_errc::unclosed_block, 2);
  add("empty body", "<ans>  </ans>", parse_errc::empty_answer, 7);
  add("empty list", "<ans>[ ]</ans>", parse_errc::empty_answer, 5);
  {
    const std::string s = "<ans>[[cube,(1.25, 0.21)]]</ans>";
    add("x above 1", s, parse_errc::value_out_of_range, at(s, "1.25"), 0);
  }
  {
    const std::string s = "<ans>[[a,(0.1,0.1)],[cube,(0.5, -0.01)]]</ans>";
    add("negative y, second object", s, parse_errc::value_out_of_range, at(s, "-0.01"), 1);
  }
  {
    const std::string s = "<ans>[[cube,(250, 210)]]</ans>";
    add("pixels instead of normalised", s, parse_errc::value_out_of_range, at(s, "250"), 0);
  }
  {
    const std::string s = "<ans>[[cube,(0.25, 0.21, 0.3)]]</ans>";
    add("three numbers", s, parse_errc::bad_tuple, at(s, "("), 0);
  }
  {
    const std::string s = "<ans>[[cube,(0.25)]]</ans>";
    add("one number", s, parse_errc::bad_tuple, at(s, "("), 0);
  }
  {
    const std::string s = "<ans>[[cube,()]]</ans>";
    add("empty tuple", s, parse_errc::bad_tuple, at(s, "("), 0);
  }
  {
    const std::string s = "<ans>[[cube,(0.25, 0.21]]]</ans>";
    add("mismatched brackets", s, parse_errc::bad_tuple, at(s, "]"), 0);
  }
  {
    const std::string s = "<ans>[[cube, 0.25, 0.21]]</ans>";
    add("bare numbers instead of tuples", s, parse_errc::bad_tuple, at(s, "0.25"), 0);
  }
  {
    const std::string s = "<ans>[[(0.25, 0.21),(0.1,0.2)]]</ans>";
    add("no label", s, parse_errc::missing_label, at(s, "("), 0);
  }
  {
    const std::string s = "<ans>[[0.25, (0.1,0.2)]]</ans>";
    add("number as label", s, parse_errc::missing_label, at(s, "0.25"), 0);
  }
  {
    const std::string s = "<ans>[[ , (0.1,0.2)]]</ans>";
    add("empty bare label", s, parse_errc::missing_label, at(s, ","), 0);
  }
  {
    const std::string s = "<ans>[[\"\", (0.1,0.2)]]</ans>";
    add("empty quoted label", s, parse_errc::missing_label, at(s, "\""), 0);
  }
  {
    const std::string s = "<ans>[[\"cube, (0.1,0.2)]]</ans>";
    add("unterminated quote", s, parse_errc::unclosed_block, at(s, "\""), std::nullopt);
  }
  {
    const std::string s = "<ans>[[cube]]</ans>";
    add("no points", s, parse_errc::missing_field, at(s, "]"), 0);
  }
  {
    const std::string s = "<ans>[[cube,(0.2,0.x)]]</ans>";
    add("bad number", s, parse_errc::bad_number, at(s, "0.x") + 2, 0);
  }
  {
    const std::string s = "<ans>[[cube,(0.2,nan)]]</ans>";
    add("nan", s, parse_errc::bad_number, at(s, "nan"), 0);
  }
  {
    const std::string s = "<ans>[[cube,(0.2,0.3)] [mug,(0.1,0.1)]]</ans>";
    add("missing comma between objects", s, parse_errc::unexpected_character, at(s, "[mug"), 0);
  }
  {
    const std::string s = "<ans>[[cube,(0.2,0.3)(0.1,0.1)]]</ans>";
    add("missing comma between points", s, parse_errc::unexpected_character, at(s, "(0.1"), 0);
  }
  {
    const std::string s = "<ans>[[cube,(0.2,0.3)]] and more</ans>";
    add("text after the list", s, parse_errc::unexpected_character, at(s, "and"));
  }
  {
    const std::string s = "<ans>[[cube,(0.2,0.3)</ans>";
    add("truncated inside the list", s, parse_errc::unexpected_end, at(s, "</ans>"), 0);
  }
  {
    const std::string s = "<ans>[[cube,(0.2,</ans>";
    add("truncated inside a point", s, parse_errc::unexpected_end, at(s, "</ans>"), 0);
  }
  {
    const std::string s = "<ans>[[[[[[[[[[[[0.1,0.2]]]]]]]]]]]]</ans>";
    add("deep nesting", s, parse_errc::missing_label, at(s, "[", 2), 0);
  }
  {
    const std::string s = "<ans>{\"cube\": [[0.1,0.2]]}</ans>";
    add("json object", s, parse_errc::unexpected_character, at(s, "{"));
  }
  return v;
}

}  // namespace

TEST_CASE("parse_asm_answer: real-world answer shapes") {
  for (const auto& c : good_cases()) {
    CAPTURE(c.name);
    auto r = gvla::parse_asm_answer(c.text);
    REQUIRE_MESSAGE(r.has_value(), (r ? std::string() : r.error().what()));
    REQUIRE(r->objects.size() == c.objects.size());
    for (std::size_t i = 0; i < c.objects.size(); ++i) {
      CHECK(r->objects[i].label == c.objects[i].label);
      REQUIRE(r->objects[i].points_n.size() == c.objects[i].points.size());
      for (std::size_t j = 0; j < c.objects[i].points.size(); ++j) {
        CHECK(r->objects[i].points_n[j].x() == c.objects[i].points[j].first);
        CHECK(r->objects[i].points_n[j].y() == c.objects[i].points[j].second);
      }
    }
    std::vector<WK> kinds;
    for (const auto& w : r->warnings) kinds.push_back(w.kind);
    std::string got;
    for (auto k : kinds) got += std::string(gvla::to_string(k)) + " ";
    CAPTURE(got);
    CHECK(kinds == c.warnings);
    for (const auto& w : r->warnings) CHECK(w.offset < c.text.size());
  }
}

TEST_CASE("parse_asm_answer: malformed answers give the exact code and offset") {
  for (const auto& c : bad_cases()) {
    CAPTURE(c.name);
    auto r = gvla::parse_asm_answer(c.text);
    REQUIRE_FALSE(r.has_value());
    const std::string what = r.error().what();
    CAPTURE(what);
    CHECK(r.error().code == c.code);
    CHECK(r.error().offset == c.offset);
    if (c.index) CHECK(r.error().index == c.index);
    CHECK_FALSE(r.error().message.empty());
  }
}

TEST_CASE("parse_asm_answer: object offsets and warning offsets point into the original text") {
  const std::string s = "<think>x</think><ans>[[cube,[0.25, 0.21]],[mug,(1, 0.5)]]</ans>";
  auto r = gvla::parse_asm_answer(s);
  REQUIRE(r);
  REQUIRE(r->objects.size() == 2);
  CHECK(r->objects[0].offset == s.find("[cube"));
  CHECK(r->objects[1].offset == s.find("[mug"));
  REQUIRE(r->warnings.size() == 3);
  CHECK(r->warnings[0].kind == WK::reasoning_block);
  CHECK(r->warnings[1].kind == WK::square_tuple);
  CHECK(r->warnings[1].offset == s.find("[0.25"));
  CHECK(r->warnings[2].kind == WK::integer_value);
  CHECK(r->warnings[2].offset == s.find("1, 0.5"));
  CHECK(r->block.begin == s.find("[[cube"));
  CHECK(r->block.end == s.find("</ans>"));
}

TEST_CASE("parse_asm_answer: the 0-1000 grid when configured") {
  gvla::asm_parse_options opt;
  opt.coordinates = gvla::asm_coordinates::grid_1000;
  auto r = gvla::parse_asm_answer("<ans>[[cube,(250, 210),(1000, 0)]]</ans>", opt);
  REQUIRE(r);
  CHECK(r->objects[0].points_n[0].x() == 0.25);
  CHECK(r->objects[0].points_n[0].y() == 0.21);
  CHECK(r->objects[0].points_n[1].x() == 1.0);
  CHECK(r->objects[0].points_n[1].y() == 0.0);
  const std::string s = "<ans>[[cube,(250, 1000.5)]]</ans>";
  auto bad = gvla::parse_asm_answer(s, opt);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code == parse_errc::value_out_of_range);
  CHECK(bad.error().offset == s.find("1000.5"));
}

TEST_CASE("parse_asm_answer: minimum points and limits") {
  gvla::asm_parse_options opt;
  opt.min_points = 3;
  const std::string s = "<ans>[[cube,(0.1,0.1),(0.2,0.2)]]</ans>";
  auto r = gvla::parse_asm_answer(s, opt);
  REQUIRE_FALSE(r);
  CHECK(r.error().code == parse_errc::missing_field);
  CHECK(r.error().offset == s.find("]]"));
  CHECK(r.error().index == 0u);

  gvla::asm_parse_options small;
  small.limits.max_items = 3;  // one object + two points
  auto ok = gvla::parse_asm_answer(s, small);
  CHECK(ok);
  small.limits.max_items = 2;
  auto over = gvla::parse_asm_answer(s, small);
  REQUIRE_FALSE(over);
  CHECK(over.error().code == parse_errc::too_many_items);
  CHECK(over.error().offset == s.find("(0.2"));

  gvla::asm_parse_options shallow;
  shallow.limits.max_depth = 2;
  auto deep = gvla::parse_asm_answer(s, shallow);
  REQUIRE_FALSE(deep);
  CHECK(deep.error().code == parse_errc::too_deep);

  gvla::asm_parse_options tiny;
  tiny.limits.max_input_bytes = 10;
  auto big = gvla::parse_asm_answer(s, tiny);
  REQUIRE_FALSE(big);
  CHECK(big.error().code == parse_errc::too_large);

  const std::string long_label = "<ans>[[" + std::string(300, 'a') + ",(0.1,0.1)]]</ans>";
  auto ll = gvla::parse_asm_answer(long_label);
  REQUIRE_FALSE(ll);
  CHECK(ll.error().code == parse_errc::too_large);
  CHECK(ll.error().offset == 7u);
}

TEST_CASE("parse_asm_answer: a huge answer parses in one pass") {
  std::string s = "<ans>[";
  for (int i = 0; i < 1000; ++i) s += "[obj" + std::to_string(i) + ",(0.5, 0.5),(0.25, 0.75),(1.0, 0.0)],";
  s.back() = ']';
  s += "</ans>";
  auto r = gvla::parse_asm_answer(s);
  REQUIRE(r);
  CHECK(r->objects.size() == 1000);
  CHECK(r->objects[999].label == "obj999");
  CHECK(r->objects[999].points_n[2] == Eigen::Vector2d(1.0, 0.0));
  CHECK(r->warnings.empty());
}

TEST_CASE("answer points to pixels and back at the corners (bottom-left convention)") {
  const int W = 640, H = 480;
  auto r = gvla::parse_asm_answer("<ans>[[corners,(0.0, 0.0),(1.0, 1.0),(0.0, 1.0),(1.0, 0.0),(0.5, 0.5)]]</ans>");
  REQUIRE(r);
  const auto px = gvla::to_pixels(r->objects[0], W, H);
  REQUIRE(px.size() == 5);
  // (0,0) normalised is the bottom-left corner of the bottom-left pixel.
  CHECK(px[0] == Eigen::Vector2d(-0.5, H - 0.5));
  CHECK(px[1] == Eigen::Vector2d(W - 0.5, -0.5));
  CHECK(px[2] == Eigen::Vector2d(-0.5, -0.5));
  CHECK(px[3] == Eigen::Vector2d(W - 0.5, H - 0.5));
  CHECK(px[4] == Eigen::Vector2d((W - 1) / 2.0, (H - 1) / 2.0));
  const auto back = gvla::to_normalized(px, W, H);
  for (std::size_t i = 0; i < px.size(); ++i) CHECK((back[i] - r->objects[0].points_n[i]).norm() < 1e-12);
  // The containing pixels: corners map to the corner pixels.
  CHECK(gvla::normalized_to_pixel_index(r->objects[0].points_n[0], W, H).value() == gvla::pixel{0, H - 1});
  CHECK(gvla::normalized_to_pixel_index(r->objects[0].points_n[1], W, H).value() == gvla::pixel{W - 1, 0});
  // Pixel centres round-trip.
  const Eigen::Vector2d centre_n = gvla::pixel_to_normalized(Eigen::Vector2d(0, 0), W, H);
  CHECK(centre_n.x() == 0.5 / W);
  CHECK(centre_n.y() == 1.0 - 0.5 / H);
}

TEST_CASE("asm_parse_options::validate: every field, and parse_asm_answer returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::perception_errc::invalid_settings;
  CHECK(gvla::asm_parse_options{}.validate());
  gvla::asm_parse_options o;
  std::string field;
  SUBCASE("coordinates") {
    field = "asm_parse_options::coordinates";
    o.coordinates = static_cast<gvla::asm_coordinates>(2);
  }
  SUBCASE("min_points") {
    field = "asm_parse_options::min_points";
    o.limits.max_items = 10;
    o.min_points = 10;
    CHECK(o.validate());
    o.min_points = 11;
  }
  SUBCASE("form: one no answer could meet") {
    SUBCASE("max_objects") {
      field = "asm_form::max_objects";
      o.form.max_objects = 0;
    }
    SUBCASE("min_points") {
      field = "asm_form::min_points";
      o.form.min_points = 0;
    }
    SUBCASE("max_points below min_points") {
      field = "asm_form::max_points";
      o.form.min_points = 10;
      o.form.max_points = 3;
    }
    SUBCASE("max_label_bytes") {
      field = "asm_form::max_label_bytes";
      o.form.max_label_bytes = 0;
    }
  }
  SUBCASE("limits.max_input_bytes") {
    field = "asm_parse_options::limits.max_input_bytes";
    o.limits.max_input_bytes = 0;
  }
  SUBCASE("limits.max_depth") {
    field = "asm_parse_options::limits.max_depth";
    o.limits.max_depth = 0;
  }
  SUBCASE("limits.max_items") {
    field = "asm_parse_options::limits.max_items";
    o.limits.max_items = 0;
    o.min_points = 0;
  }
  check_setting_error(o.validate(), bad, field);
  check_setting_error(gvla::parse_asm_answer("<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>", o), bad, field);
}
