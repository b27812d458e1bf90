// SPDX-License-Identifier: Apache-2.0
#include "gvla/planning/planner.hpp"

#include "gvla/backends/scripted_llm.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

namespace {

using gvla::planning_errc;

gvla::workspace ws() { return *gvla::workspace::create({0, 0, 0}, {1, 1, 1}); }

std::vector<gvla::scene_object> scene() {
  std::vector<gvla::scene_object> objs(2);
  objs[0].label = "cube";
  objs[0].points_world = {{0.2, 0.2, 0.05}, {0.22, 0.2, 0.05}, {0.2, 0.22, 0.05}};
  objs[1].label = "wall";
  objs[1].role = gvla::object_role::obstacle;
  for (int i = 0; i <= 20; ++i) objs[1].points_world.emplace_back(0.5, 0.5, 0.01 * i);  // a post at (0.5, 0.5), 0..0.2 m
  return objs;
}

const std::string good = "<think>The cube is at 0.2; Close Gripper later.</think><ans>[(0.2, 0.2, 0.1), "
                         "<action>Grasp</action>, (0.5, 0.5, 0.4), (0.8, 0.8, 0.1), <action>Open Gripper</action>]</ans>";
const std::string through_post = "<ans>[(0.2, 0.2, 0.1), <action>Grasp</action>, (0.8, 0.8, 0.1)]</ans>";
const std::string unparseable = "<ans>[(0.2, 0.2), <action>Grasp</action>]</ans>";

gvla::planner<gvla::scripted_llm> make_planner() {
  gvla::planner<gvla::scripted_llm> p;
  p.settings.validation.clearance_m = 0.05;
  p.settings.options.temperature = 0.0;
  return p;
}

}  // namespace

TEST_CASE("planner: success on attempt 1") {
  auto p = make_planner();
  p.llm.then_text(good);
  const auto objs = scene();
  const auto planned = p.plan(objs, ws(), "put the cube on the far corner", "lift above obstacles");
  const auto& r = planned.report;
  REQUIRE(planned.ok());
  CHECK(r.path->attempts == 1);
  REQUIRE(r.attempts.size() == 1);
  CHECK(r.attempts[0].errors.empty());
  CHECK(r.attempts[0].feedback.empty());
  REQUIRE(r.path->path_world.size() == 5);
  CHECK(r.path->path_world[2].p_world == Eigen::Vector3d(0.5, 0.5, 0.4));
  CHECK(r.path->path_world[4].action == gvla::gripper_action::open_gripper);
  CHECK(r.path->warnings.size() == 1);  // the reasoning block
  const auto reqs = p.llm.requests();
  REQUIRE(reqs.size() == 1);
  CHECK(reqs[0].messages.size() == 2);
  CHECK(reqs[0].messages[0].content.find("lift above obstacles") != std::string::npos);
  CHECK(reqs[0].options.temperature == 0.0);
}

TEST_CASE("planner: success on attempt 2 after a parse error; the retry states it precisely") {
  auto p = make_planner();
  p.llm.then_text(unparseable).then_text(good);
  const auto objs = scene();
  const auto planned = p.plan(objs, ws(), "t");
  const auto& r = planned.report;
  REQUIRE(planned.ok());
  CHECK(r.path->attempts == 2);
  REQUIRE(r.attempts.size() == 2);
  REQUIRE(r.attempts[0].errors.size() == 1);
  CHECK(r.attempts[0].errors[0].code == gvla::parse_errc::bad_tuple);
  CHECK(r.attempts[0].feedback ==
        "Your answer could not be read: bad tuple: a point has 3 numbers (x, y, z), this tuple has 2, at "
        "\"(0.2, 0.2), <action>Grasp</act\". " + std::string(gvla::detail::retry_tail));
  const auto reqs = p.llm.requests();
  REQUIRE(reqs.size() == 2);
  REQUIRE(reqs[1].messages.size() == 4);
  CHECK(reqs[1].messages[2] == gvla::chat_message{gvla::chat_role::assistant, unparseable});
  CHECK(reqs[1].messages[3] == gvla::chat_message{gvla::chat_role::user, r.attempts[0].feedback});
  CHECK(r.attempts[1].prompt == reqs[1].messages);
}

TEST_CASE("planner: success on attempt 3 after a path through an obstacle and a truncated answer") {
  auto p = make_planner();
  p.llm.then_text(through_post).then_text("<think>long...", gvla::finish_reason::length).then_text(good);
  const auto objs = scene();
  const auto planned = p.plan(objs, ws(), "t");
  const auto& r = planned.report;
  REQUIRE(planned.ok());
  CHECK(r.path->attempts == 3);
  REQUIRE(r.attempts.size() == 3);
  REQUIRE(r.attempts[0].errors.size() == 1);
  CHECK(r.attempts[0].errors[0].code == planning_errc::obstacle_too_close);
  CHECK(r.attempts[0].errors[0].index == 2u);
  CHECK(r.attempts[0].feedback.rfind("Your path has 1 problem:\n- step 2: the move from step 0 passes 0.000 m from an "
                                     "obstacle", 0) == 0);
  REQUIRE(r.attempts[1].errors.size() == 1);
  CHECK(r.attempts[1].errors[0].code == planning_errc::truncated_answer);
  CHECK(r.attempts[1].feedback.find("cut off") != std::string::npos);
  CHECK(p.llm.requests()[2].messages.size() == 6);
}

TEST_CASE("planner: never succeeds; the last failure decides the code; attempts are configurable") {
  auto p = make_planner();
  p.llm.then_text(unparseable).then_text(unparseable).then_text(through_post).then_text(good);
  const auto objs = scene();
  const auto planned = p.plan(objs, ws(), "t");
  const auto& r = planned.report;
  REQUIRE_FALSE(planned.ok());
  CHECK(planned.failure->error.code == planning_errc::invalid_path);
  CHECK(planned.failure->error.index == 2u);
  CHECK(planned.failure->error.message.rfind("no valid path after 3 attempts; last: attempt 3: step 2:", 0) == 0);
  CHECK(r.attempts.size() == 3);
  CHECK(r.attempts[2].feedback.empty());  // nothing is sent after the last attempt
  CHECK(p.llm.remaining() == 1);
  p.llm.rewind();
  p.settings.max_attempts = 1;
  const auto one = p.plan(objs, ws(), "t");
  REQUIRE_FALSE(one.ok());
  CHECK(one.failure->error.code == planning_errc::invalid_answer);
  CHECK(one.failure->step == "attempts");
  CHECK(one.failure->error.offset == 6u);
  CHECK(one.report.attempts.size() == 1);
  p.settings.max_attempts = 0;
  const auto none = p.plan(objs, ws(), "t");
  REQUIRE_FALSE(none.ok());
  CHECK(none.failure->error.code == planning_errc::invalid_settings);
  CHECK(none.failure->step == "settings");
  CHECK(none.report.attempts.empty());
}

TEST_CASE("planner: truncated every time") {
  auto p = make_planner();
  for (int i = 0; i < 3; ++i) p.llm.then_text(good, gvla::finish_reason::length);
  const auto objs = scene();
  const auto planned = p.plan(objs, ws(), "t");
  const auto& r = planned.report;
  REQUIRE_FALSE(planned.ok());
  CHECK(planned.failure->error.code == planning_errc::truncated_answer);
  CHECK(r.attempts.size() == 3);
}

TEST_CASE("planner: a backend error ends the attempts with that error") {
  auto p = make_planner();
  p.llm.then_text(unparseable).then_error(gvla::backend_errc::refused, "content filter").then_text(good);
  const auto objs = scene();
  const auto planned = p.plan(objs, ws(), "t");
  const auto& r = planned.report;
  REQUIRE_FALSE(planned.ok());
  CHECK(planned.failure->error.code == gvla::backend_errc::refused);
  CHECK(planned.failure->error.message == "content filter");
  REQUIRE(r.attempts.size() == 2);
  CHECK_FALSE(r.attempts[1].answer.has_value());
  CHECK(p.llm.calls() == 2);
}

TEST_CASE("planner: a bad prompt input never calls the backend") {
  auto p = make_planner();
  p.llm.then_text(good);
  auto objs = scene();
  objs[0].points_world.resize(2);
  const auto planned = p.plan(objs, ws(), "t");
  const auto& r = planned.report;
  REQUIRE_FALSE(planned.ok());
  CHECK(planned.failure->error.code == planning_errc::too_few_object_points);
  CHECK(r.attempts.empty());
  CHECK(p.llm.calls() == 0);
}

TEST_CASE("planner: with a JSON-schema constraint the answer is read as JSON and the schema is sent") {
  auto p = make_planner();
  p.settings.options.constraint = gvla::path_constraint(gvla::output_constraint::kind::json_schema);
  p.llm.then_text("{\"steps\": [{\"point\": [0.2, 0.2, 0.1]}, {\"action\": \"Grasp\"}]}");
  const auto objs = scene();
  const auto planned = p.plan(objs, ws(), "t");
  const auto& r = planned.report;
  REQUIRE(planned.ok());
  CHECK(r.path->path_unit.size() == 2);
  CHECK(p.llm.requests()[0].options.constraint.type == gvla::output_constraint::kind::json_schema);
  CHECK(p.llm.requests()[0].options.constraint.text == gvla::path_json_schema().dump());
}

TEST_CASE("planner_settings::validate: every field, and plan() returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = planning_errc::invalid_settings;
  CHECK(gvla::planner_settings{}.validate());
  gvla::planner_settings s;
  SUBCASE("max_attempts") {
    s.max_attempts = 0;
    check_setting_error(s.validate(), bad, "planner_settings::max_attempts");
  }
  SUBCASE("prompt") {
    s.prompt.decimals = 10;
    check_setting_error(s.validate(), bad, "planner_settings::prompt: agent_prompt_settings::decimals");
  }
  SUBCASE("parse") {
    s.parse.limits.max_items = 0;
    check_setting_error(s.validate(), bad, "planner_settings::parse: path_parse_settings::limits.max_items");
  }
  SUBCASE("validation") {
    s.validation.tolerance = -0.1;
    check_setting_error(s.validate(), bad, "planner_settings::validation: path_validation_settings::tolerance");
  }
  SUBCASE("options") {
    s.options.max_tokens = 0;
    check_setting_error(s.validate(), bad, "planner_settings::options: completion_options::max_tokens");
  }
  if (!s.validate()) {
    auto p = make_planner();
    p.llm.then_text(good);
    p.settings = s;
    const auto r = p.plan(scene(), ws(), "t");
    REQUIRE_FALSE(r.ok());
    CHECK(r.failure->step == "settings");
    CHECK(r.failure->error.code == bad);
    CHECK(r.failure->error.message == s.validate().error().message);
    CHECK(r.report.attempts.empty());
    CHECK(p.llm.remaining() == 1);  // the model was not asked
  }
}

TEST_CASE("planner: an answer outside the grammar sent is noted (the server may have ignored the grammar)") {
  auto p = make_planner();
  p.settings.options.constraint = gvla::path_constraint(gvla::output_constraint::kind::gbnf);
  // Parses (tolerant), but is not in the grammar's language: prose and a tab.
  p.llm.then_text("Sure! <ans>[(0.2, 0.2,\t0.1), <action>Grasp</action>]</ans>");
  const auto objs = scene();
  auto r = p.plan(objs, ws(), "t");
  REQUIRE(r.ok());
  REQUIRE(r.report.attempts.size() == 1);
  CHECK(r.report.attempts[0].constraint_note.find("may have ignored the grammar") != std::string::npos);
  // In the language (a reasoning preamble is allowed): no note.
  auto q = make_planner();
  q.settings.options.constraint = gvla::path_constraint(gvla::output_constraint::kind::gbnf);
  q.llm.then_text("<think>low cube</think>\n<ans>[(0.2, 0.2, 0.1), <action>Grasp</action>]</ans>");
  r = q.plan(objs, ws(), "t");
  REQUIRE(r.ok());
  CHECK(r.report.attempts[0].constraint_note.empty());
  // No constraint: no note.
  auto n = make_planner();
  n.llm.then_text("Sure! <ans>[(0.2, 0.2,\t0.1)]</ans>");
  r = n.plan(objs, ws(), "t");
  CHECK(r.report.attempts[0].constraint_note.empty());
  // JSON: outside the schema (a coordinate above 1 that the validator clamps is still noted).
  auto j = make_planner();
  j.settings.options.constraint = gvla::path_constraint(gvla::output_constraint::kind::json_schema);
  j.llm.then_text("{\"steps\": [{\"point\": [0.2, 0.2, 0.1], \"why\": \"x\"}, {\"action\": \"Grasp\"}]}");
  r = j.plan(objs, ws(), "t");
  REQUIRE(r.ok());
  CHECK(r.report.attempts[0].constraint_note.find("JSON schema") != std::string::npos);
}
