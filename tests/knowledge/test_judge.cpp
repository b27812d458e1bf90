// SPDX-License-Identifier: Apache-2.0
#include "gvla/knowledge/judge.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <ostream>

namespace {

using gvla::test::has_warning;

}  // namespace

TEST_CASE("judge_messages carries the episode and the answer format") {
  gvla::episode_summary ep{"put the cube in the bowl", "cube at (0.2, 0.3, 0.1)", "(0.2,0.3,0.2) Close Gripper (0.5,0.5,0.2) Open Gripper"};
  const auto m = gvla::judge_messages(ep);
  REQUIRE(m.size() == 2);
  CHECK(m[0].role == gvla::chat_role::system);
  CHECK(m[0].content.find("Thoughts: <") != std::string::npos);
  CHECK(m[0].content.find("Status: success | failure") != std::string::npos);
  CHECK(m[1].content.find("Task: put the cube in the bowl") == 0);
  CHECK(m[1].content.find("cube at (0.2, 0.3, 0.1)") != std::string::npos);
  CHECK(m[1].content.find("Close Gripper") != std::string::npos);
}

TEST_CASE("parse_judge: canonical two-line answer") {
  auto r = gvla::parse_judge("Thoughts: The cube ends inside the bowl.\nStatus: success").value();
  CHECK(r.verdict == gvla::judge_verdict{gvla::outcome::success, "The cube ends inside the bowl."});
  CHECK(r.warnings.empty());
  r = gvla::parse_judge("Thoughts: never closed\nthe gripper at the cube.\nStatus: failure\n").value();
  CHECK(r.verdict == gvla::judge_verdict{gvla::outcome::failure, "never closed the gripper at the cube."});
}

TEST_CASE("parse_judge: tolerated deviations, each warned") {
  using gvla::warning_kind;
  auto r = gvla::parse_judge("<think>Maybe Status: success? no.</think>\nThoughts: missed it.\nStatus: Failure.").value();
  CHECK(r.verdict.status == gvla::outcome::failure);
  CHECK(r.verdict.thoughts == "missed it.");
  CHECK(has_warning(r.warnings, warning_kind::reasoning_block));
  CHECK(has_warning(r.warnings, warning_kind::case_normalised));
  r = gvla::parse_judge("reasoning without opening</think>Thoughts: ok\nStatus: success").value();
  CHECK(has_warning(r.warnings, warning_kind::unopened_think));
  r = gvla::parse_judge("Here is my evaluation.\n**Thoughts:** grasped and placed\n**Status:** `success`").value();
  CHECK(r.verdict == gvla::judge_verdict{gvla::outcome::success, "grasped and placed"});
  CHECK(has_warning(r.warnings, warning_kind::prose_around_answer));
  r = gvla::parse_judge("Thoughts: a\nStatus: success\nThoughts: b\nStatus: failed").value();
  CHECK(r.verdict == gvla::judge_verdict{gvla::outcome::failure, "b"});
  CHECK(has_warning(r.warnings, warning_kind::several_answer_blocks));
  r = gvla::parse_judge("Reason: too far left\nStatus: failure - nothing grasped").value();
  CHECK(r.verdict == gvla::judge_verdict{gvla::outcome::failure, "too far left"});
  CHECK(has_warning(r.warnings, warning_kind::prose_around_answer));
  r = gvla::parse_judge("Thoughts\xEF\xBC\x9A fine\nStatus\xEF\xBC\x9A \"success\"").value();
  CHECK(r.verdict == gvla::judge_verdict{gvla::outcome::success, "fine"});
}

TEST_CASE("parse_judge: the JSON twin") {
  auto r = gvla::parse_judge(R"({"thoughts": "placed", "status": "success"})").value();
  CHECK(r.verdict == gvla::judge_verdict{gvla::outcome::success, "placed"});
  CHECK(r.warnings.empty());
  r = gvla::parse_judge("```json\n{\"Status\": \"FAILED\", \"reason\": \"dropped {it}\"}\n```").value();
  CHECK(r.verdict == gvla::judge_verdict{gvla::outcome::failure, "dropped {it}"});
  CHECK(has_warning(r.warnings, gvla::warning_kind::code_fence));
  CHECK(has_warning(r.warnings, gvla::warning_kind::case_normalised));
}

TEST_CASE("parse_judge: a JSON verdict with a field twice is refused, not read last-wins") {
  using gvla::parse_errc;
  const std::string pre = "Here it is: ";
  const std::string twice = pre + R"({"thoughts": "ok", "status": "success", "status": "failure"})";
  auto a = gvla::parse_judge(twice);
  REQUIRE_FALSE(a);
  CHECK(a.error().code == parse_errc::bad_value);
  CHECK(a.error().offset == twice.rfind("\"status\""));
  const std::string alias = R"({"thoughts": "ok", "status": "success", "Verdict": "failure"})";
  auto b = gvla::parse_judge(alias);
  REQUIRE_FALSE(b);
  CHECK(b.error().code == parse_errc::bad_value);
  CHECK(b.error().message.find("Verdict") != std::string::npos);
  CHECK(b.error().offset == alias.find("\"Verdict\""));
  const std::string reasons = R"({"thoughts": "a", "reason": "b", "status": "success"})";
  auto c = gvla::parse_judge(reasons);
  REQUIRE_FALSE(c);
  CHECK(c.error().code == parse_errc::bad_value);
  CHECK(c.error().offset == reasons.find("\"reason\""));
  // One of each is fine.
  CHECK(gvla::parse_judge(R"({"reason": "b", "verdict": "success"})"));
}

TEST_CASE("parse_judge: every bad answer gets its code and offset") {
  using gvla::parse_errc;
  const auto err = [](std::string_view t) { return gvla::parse_judge(t).error(); };
  CHECK(err("").code == parse_errc::empty_answer);
  CHECK(err("<think>all reasoning</think>   ").code == parse_errc::empty_answer);
  auto e = err("Thoughts: x\n<think>cut off");
  CHECK(e.code == parse_errc::unclosed_block);
  CHECK(e.offset == 12u);
  CHECK(err("The robot did well.").code == parse_errc::missing_field);
  e = err("Thoughts: fine\nStatus: partial");
  CHECK(e.code == parse_errc::bad_value);
  CHECK(e.offset == 23u);
  CHECK(err("Thoughts: fine\nStatus: success or failure").code == parse_errc::bad_value);
  CHECK(err("Status: success").code == parse_errc::missing_field);
  CHECK(err("Thoughts:   \nStatus: success").code == parse_errc::missing_field);
  CHECK(err(R"({"status": "maybe", "thoughts": "x"})").code == parse_errc::bad_value);
  CHECK(err(R"({"status": 1, "thoughts": "x"})").code == parse_errc::bad_value);
  CHECK(err(R"({"status": "success"})").code == parse_errc::missing_field);
  gvla::parse_limits small;
  small.max_input_bytes = 8;
  CHECK(gvla::parse_judge("Thoughts: x\nStatus: success", small).error().code == parse_errc::too_large);
}
