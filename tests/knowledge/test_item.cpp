// SPDX-License-Identifier: Apache-2.0
#include "gvla/knowledge/item.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <ostream>

#include <string>
#include <vector>

namespace {

gvla::knowledge_item sample() {
  gvla::knowledge_item it;
  it.title = "Approach from above";
  it.description = "Small objects are grasped best from above.";
  it.content = "Move 10 cm above the object first, then descend vertically.";
  it.source_task = "pick up the red cube";
  it.created_unix_ms = 1700000000000;
  return it;
}

}  // namespace

TEST_CASE("knowledge_errc is a registered error-code enum") {
  std::error_code ec = gvla::knowledge_errc::torn_line;
  CHECK(std::string(ec.category().name()) == "gvla.knowledge");
  CHECK(ec.message() == "torn last line");
  CHECK(ec == gvla::knowledge_errc::torn_line);
  CHECK(ec != gvla::knowledge_errc::corrupt_line);
  auto e = gvla::make_error(gvla::knowledge_errc::corrupt_line, "line 3: x", 10, 3);
  CHECK(e.value().what() == "gvla.knowledge: corrupt line: line 3: x (at byte 10) (index 3)");
}

TEST_CASE("make_item_id is stable, fixed and field sensitive") {
  const auto it = sample();
  const std::string id = gvla::make_item_id(it);
  CHECK(id == "e2191efcf661e607");
  CHECK(id == gvla::make_item_id(sample()));
  // The value is fixed across machines and runs (FNV-1a + splitmix64, no std::hash).
  CHECK(gvla::detail::fnv1a64("") == 0xcbf29ce484222325ull);
  CHECK(gvla::detail::fnv1a64("a") == 0xaf63dc4c8601ec8cull);
  CHECK(gvla::detail::fnv1a64("foobar") == 0x85944171f73967e8ull);
  auto other = sample();
  other.created_unix_ms += 1;
  CHECK(gvla::make_item_id(other) != id);
  other = sample();
  other.source_outcome = gvla::outcome::failure;
  CHECK(gvla::make_item_id(other) != id);
  other = sample();
  other.tags = {"x"};  // tags are not part of the id
  CHECK(gvla::make_item_id(other) == id);
  // Field boundaries matter: "ab"+"c" differs from "a"+"bc".
  auto a = sample(), b = sample();
  a.title = "ab";
  a.description = "c";
  b.title = "a";
  b.description = "bc";
  CHECK(gvla::make_item_id(a) != gvla::make_item_id(b));
}

TEST_CASE("validate_item rejects each bad field with a specific code") {
  CHECK(gvla::validate_item(sample()).has_value());
  auto it = sample();
  it.title.clear();
  CHECK(gvla::validate_item(it).error().code == gvla::knowledge_errc::bad_item);
  it = sample();
  it.content.clear();
  CHECK(gvla::validate_item(it).error().code == gvla::knowledge_errc::bad_item);
  it = sample();
  it.content = std::string("bad \xC3\x28 utf8");
  CHECK(gvla::validate_item(it).error().message == "content is not valid UTF-8");
  it = sample();
  it.title = std::string(513, 'x');
  CHECK(gvla::validate_item(it).error().code == gvla::knowledge_errc::bad_item);
  it = sample();
  it.id = "has space";
  CHECK(gvla::validate_item(it).error().code == gvla::knowledge_errc::bad_item);
  it = sample();
  it.tags = {"ok", std::string("\xFF")};
  auto r = gvla::validate_item(it);
  CHECK(r.error().code == gvla::knowledge_errc::bad_item);
  CHECK(r.error().index == 1u);
  it = sample();
  it.embedding = {0.5f, std::numeric_limits<float>::quiet_NaN()};
  r = gvla::validate_item(it);
  CHECK(r.error().code == gvla::knowledge_errc::bad_embedding);
  CHECK(r.error().index == 1u);
  it.embedding = {std::numeric_limits<float>::infinity()};
  CHECK(gvla::validate_item(it).error().code == gvla::knowledge_errc::bad_embedding);
}

TEST_CASE("valid_utf8 oracle cases") {
  using gvla::detail::valid_utf8;
  CHECK(valid_utf8(""));
  CHECK(valid_utf8("abc \xE2\x9F\xA8 \xF0\x9F\x98\x80"));
  CHECK_FALSE(valid_utf8("\xC0\xAF"));          // overlong
  CHECK_FALSE(valid_utf8("\xED\xA0\x80"));      // surrogate
  CHECK_FALSE(valid_utf8("\xF4\x90\x80\x80"));  // > U+10FFFF
  CHECK_FALSE(valid_utf8("\xE2\x9F"));          // truncated
  CHECK_FALSE(valid_utf8("\x80"));
}

TEST_CASE("render_knowledge gives the planner's block, empty for no items") {
  CHECK(gvla::render_knowledge(std::vector<gvla::scored_item>{}).empty());
  auto a = sample();
  auto b = sample();
  b.title = "Close the gripper before lifting";
  b.description = "A lift with an open gripper drops the object.";
  b.content = "Always close the gripper at the grasp point.";
  b.source_outcome = gvla::outcome::failure;
  b.source_task = "move the cup";
  std::vector<gvla::scored_item> hits{{a, 0.9f}, {b, 0.5f}};
  gvla::render_options opt;
  opt.header = "Knowledge:";
  opt.show_scores = true;
  CHECK(gvla::render_knowledge(hits, opt) ==
        "Knowledge:\n"
        "\n## Knowledge 1: Approach from above (from a successful task: \"pick up the red cube\") (similarity 0.90)\n"
        "Small objects are grasped best from above.\n"
        "Move 10 cm above the object first, then descend vertically.\n"
        "\n## Knowledge 2: Close the gripper before lifting (from a failed task: \"move the cup\") (similarity 0.50)\n"
        "A lift with an open gripper drops the object.\n"
        "Always close the gripper at the grasp point.\n");
  opt.max_bytes = 10;  // the first item is always kept
  const auto one = gvla::render_knowledge(hits, opt);
  CHECK(one.find("Knowledge 1") != std::string::npos);
  CHECK(one.find("Knowledge 2") == std::string::npos);
}

TEST_CASE("render_options::validate: the header must be UTF-8; the other fields take any value") {
  using gvla::test::check_setting_error;
  gvla::render_options o;
  CHECK(o.validate());
  o.show_scores = true;
  o.show_source_task = false;
  o.max_bytes = 0;
  o.header.clear();
  CHECK(o.validate());
  o.header = "knowledge \xC3";
  check_setting_error(o.validate(), gvla::knowledge_errc::invalid_settings, "render_options::header");
}

TEST_CASE("item_limits::validate: limits that refuse every item") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::knowledge_errc::invalid_settings;
  CHECK(gvla::item_limits{}.validate("x"));
  gvla::item_limits l;
  l.max_title_bytes = 0;
  check_setting_error(l.validate("owner::limits"), bad, "owner::limits.max_title_bytes");
  l = {};
  l.max_content_bytes = 0;
  check_setting_error(l.validate("owner::limits"), bad, "owner::limits.max_content_bytes");
  l = {};
  l.max_id_bytes = 15;
  check_setting_error(l.validate("owner::limits"), bad, "owner::limits.max_id_bytes");
}
