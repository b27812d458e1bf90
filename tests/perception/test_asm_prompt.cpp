// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/asm_prompt.hpp"
#include "gvla/perception/asm_parser.hpp"

#include <ostream>

#include <doctest/doctest.h>

#include <string>

TEST_CASE("build_asm_prompt: the paper's prompt with the task substituted") {
  auto p = gvla::build_asm_prompt("put the red cube on the green mat");
  REQUIRE(p);
  CHECK(p->find("<quest>put the red cube on the green mat</quest>") != std::string::npos);
  CHECK(p->find("{quest}") == std::string::npos);
  CHECK(p->find("enclosed by <ans> and </ans> tags") != std::string::npos);
  CHECK(p->find("Each object contains more than 3 points.") != std::string::npos);
  CHECK(p->find("floats ranging between 0 and 1") != std::string::npos);
  CHECK(p->find("with (0,0) at the bottom-left corner") != std::string::npos);
  CHECK(p->size() == gvla::default_asm_template.size() - 7 + 33);
  // The example in the prompt is itself a valid answer shape (apart from the "..." line).
  const std::string example = "<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>";
  CHECK(p->find("<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)],") != std::string::npos);
  CHECK(gvla::parse_asm_answer(example));
}

TEST_CASE("build_asm_prompt: a replaceable template") {
  auto p = gvla::build_asm_prompt("open the drawer", "Task: {quest}. Answer in {{json}}; again: {quest}");
  REQUIRE(p);
  CHECK(*p == "Task: open the drawer. Answer in {json}; again: open the drawer");
  // Braces inside the task are inserted verbatim, not interpreted.
  auto q = gvla::build_asm_prompt("move {x}", "<{quest}>");
  REQUIRE(q);
  CHECK(*q == "<move {x}>");
}

TEST_CASE("build_asm_prompt: template and query errors") {
  struct bad {
    const char* tmpl;
    gvla::perception_errc code;
    std::size_t offset;
  };
  const bad cases[] = {
      {"Task: {task}", gvla::perception_errc::unknown_placeholder, 6},
      {"Task: {quest} {}", gvla::perception_errc::unknown_placeholder, 14},
      {"Task: {quest", gvla::perception_errc::bad_template, 6},
      {"Task: {qu{quest}", gvla::perception_errc::bad_template, 6},
      {"Task: {quest} }", gvla::perception_errc::bad_template, 14},
  };
  for (const auto& c : cases) {
    CAPTURE(std::string(c.tmpl));
    auto r = gvla::build_asm_prompt("x", c.tmpl);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == c.code);
    CHECK(r.error().offset == c.offset);
  }
  auto m = gvla::build_asm_prompt("x", "no placeholder {{quest}}");
  REQUIRE_FALSE(m);
  CHECK(m.error().code == gvla::perception_errc::missing_placeholder);
  auto e = gvla::build_asm_prompt(" \n\t");
  REQUIRE_FALSE(e);
  CHECK(e.error().code == gvla::perception_errc::empty_query);
  CHECK(std::string(e.error().code.category().name()) == "gvla.perception");
}
