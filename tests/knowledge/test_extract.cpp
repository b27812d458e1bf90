// SPDX-License-Identifier: Apache-2.0
#include "gvla/knowledge/extract.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <ostream>

namespace {

using gvla::test::has_warning;

const char* two_items =
    "# Memory Item 1\n"
    "## Title Approach from above\n"
    "## Description Small objects are best grasped vertically.\n"
    "## Content Move 10 cm above the object, then descend.\n"
    "Close the gripper before lifting.\n"
    "\n"
    "# Memory Item 2\n"
    "## Title: Keep clearance\n"
    "## Description\n"
    "Obstacles need a margin.\n"
    "## Content\n"
    "Pass obstacles at least 5 cm above their top.\n";

}  // namespace

TEST_CASE("extraction_messages: success asks for strategies, failure for pitfalls") {
  gvla::episode_summary ep{"open the drawer", "drawer handle at (0.5,0.2,0.3)", "(0.5,0.2,0.3) Close Gripper"};
  auto s = gvla::extraction_messages(ep, {gvla::outcome::success, "it opened"});
  REQUIRE(s.size() == 2);
  CHECK(s[0].content.find("SUCCEEDED") != std::string::npos);
  CHECK(s[0].content.find("at most 3 validated strategies") != std::string::npos);
  CHECK(s[0].content.find("# Memory Item 1\n## Title <") != std::string::npos);
  CHECK(s[1].content.find("Judgement: success (it opened)") != std::string::npos);
  auto f = gvla::extraction_messages(ep, {gvla::outcome::failure, "slipped"}, 2);
  CHECK(f[0].content.find("FAILED") != std::string::npos);
  CHECK(f[0].content.find("at most 2 items") != std::string::npos);
  CHECK(f[0].content.find("guardrail") != std::string::npos);
}

TEST_CASE("parse_extraction: the canonical shape") {
  auto r = gvla::parse_extraction(two_items).value();
  REQUIRE(r.items.size() == 2);
  CHECK(r.items[0].title == "Approach from above");
  CHECK(r.items[0].description == "Small objects are best grasped vertically.");
  CHECK(r.items[0].content == "Move 10 cm above the object, then descend. Close the gripper before lifting.");
  CHECK(r.items[0].offset == 0u);
  CHECK(r.items[1].title == "Keep clearance");
  CHECK(r.items[1].description == "Obstacles need a margin.");
  CHECK(r.items[1].content == "Pass obstacles at least 5 cm above their top.");
  CHECK(r.items[1].offset == std::string_view(two_items).find("# Memory Item 2"));
  CHECK(r.warnings.empty());
}

TEST_CASE("parse_extraction: tolerated deviations") {
  using gvla::warning_kind;
  const std::string text = std::string("<think>let me see</think>Sure, here they are:\n```markdown\n") + two_items + "```\n";
  auto r = gvla::parse_extraction(text).value();
  CHECK(r.items.size() == 2);
  CHECK(has_warning(r.warnings, warning_kind::reasoning_block));
  CHECK(has_warning(r.warnings, warning_kind::code_fence));
  CHECK(has_warning(r.warnings, warning_kind::prose_around_answer));
  r = gvla::parse_extraction("## MEMORY ITEM\n**Title:** A\n**Description:** B\n**Content:** C\n").value();
  REQUIRE(r.items.size() == 1);
  CHECK(r.items[0] == gvla::extracted_item{"A", "B", "C", 0});
  CHECK(has_warning(r.warnings, warning_kind::case_normalised));
  r = gvla::parse_extraction("# Memory Item 1\n## title x\n## Description y\n## Notes ignored\n## Content z\nContent words stay.\n").value();
  CHECK(r.items[0].content == "z Content words stay.");
  CHECK(has_warning(r.warnings, warning_kind::prose_around_answer));
}

TEST_CASE("parse_extraction: every bad answer gets its code, offset and index") {
  using gvla::parse_errc;
  const auto err = [](std::string_view t, std::size_t n = 3) { return gvla::parse_extraction(t, n).error(); };
  CHECK(err("").code == parse_errc::empty_answer);
  CHECK(err("Use a top grasp.").code == parse_errc::no_answer_block);
  CHECK(err("<think>unfinished").code == parse_errc::unclosed_block);
  auto e = err("# Memory Item 1\n## Title A\n## Content C\n");
  CHECK(e.code == parse_errc::missing_field);
  CHECK(e.message == "memory item without a Description");
  CHECK(e.offset == 0u);
  CHECK(e.index == 0u);
  const std::string ok = "# Memory Item\n## Title A\n## Description B\n## Content C\n";
  e = err(ok + "# Memory Item\n## Title A\n## Description B\n## Content\n");
  CHECK(e.code == parse_errc::missing_field);
  CHECK(e.offset == ok.size());
  CHECK(e.index == 1u);
  e = err("# Memory Item\n## Title A\n## Title B\n");
  CHECK(e.code == parse_errc::bad_value);
  e = err(ok + ok + ok + ok);
  CHECK(e.code == parse_errc::too_many_items);
  CHECK(e.offset == 3 * ok.size());
  CHECK(e.index == 3u);
  CHECK(err(ok + ok, 1).code == parse_errc::too_many_items);
  CHECK(gvla::parse_extraction(ok + ok + ok).value().items.size() == 3);
}
