// SPDX-License-Identifier: Apache-2.0
#include "gvla/backends/template_llm.hpp"

#include "gvla/knowledge/extract.hpp"
#include "gvla/knowledge/judge.hpp"
#include "gvla/planning/path_parser.hpp"
#include "gvla/planning/prompt.hpp"
#include "gvla/planning/validator.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

using namespace gvla;

namespace {

scene_object box(std::string label, object_role role, Eigen::Vector3d c, double half, double height) {
  scene_object o;
  o.label = std::move(label);
  o.role = role;
  o.points_world = {c + Eigen::Vector3d(-half, -half, height), c + Eigen::Vector3d(half, 0, height),
                    c + Eigen::Vector3d(0, half, height / 2), c + Eigen::Vector3d(0, -half, height / 2)};
  return o;
}

struct planned {
  completion answer;
  result<parsed_path> parsed;
  path_validation validation;
};

planned plan_for(std::string_view task, std::vector<scene_object> objects) {
  const workspace ws = workspace::create({-0.5, -0.5, 0.0}, {0.5, 0.5, 0.4}).value();
  auto msgs = build_agent_prompt(objects, ws, task, "").value();
  const template_llm llm;
  planned p{llm.complete(msgs, {}).value(), tl::unexpected<error>(error{}), {}};
  p.parsed = parse_path(p.answer);
  std::vector<Eigen::Vector3f> none;
  if (p.parsed) p.validation = path_validator<std::vector<Eigen::Vector3f>>(ws, none).validate(p.parsed->steps);
  return p;
}

std::vector<gripper_action> actions(const unit_path& path) {
  std::vector<gripper_action> a;
  for (const auto& s : path)
    if (s.is_action()) a.push_back(s.action);
  return a;
}

}  // namespace

TEST_CASE("template llm: reads the scene block it is given") {
  const auto objs = detail::read_scene_block(
      "[green block (target), (0.412, 0.530, 0.061), (0.40, 0.52, 0.10)], [red mat (other), (0.7, 0.6, 0.01)], [junk], "
      "[blue (obstacle), (0.1, 0.1, x)]");
  REQUIRE(objs.size() == 2);
  CHECK(objs[0].label == "green block");
  CHECK(objs[0].role == "target");
  CHECK(objs[0].points.size() == 2);
  CHECK(objs[0].points[0].x() == doctest::Approx(0.412));
  CHECK(objs[1].label == "red mat");
}

TEST_CASE("template llm: pick and place answers a valid path that grasps, carries and releases over the mat") {
  const auto p = plan_for("pick up the green block and put it on the red mat",
                          {box("green block", object_role::target, {-0.1, 0.0, 0.0}, 0.025, 0.05),
                           box("red mat", object_role::other, {0.15, 0.05, 0.0}, 0.06, 0.004)});
  CHECK(p.answer.text.find("<think>") == 0);  // a reasoning block first, with numbers and gripper words
  INFO(p.answer.text);
  REQUIRE(p.parsed.has_value());
  CHECK(p.validation.ok());
  CHECK(actions(p.parsed->steps) == std::vector<gripper_action>{gripper_action::grasp, gripper_action::open_gripper});
  // The release point is above the mat: x = (0.15 + 0.5) / 1.0.
  const auto& steps = p.parsed->steps;
  std::size_t open_at = 0;
  for (std::size_t i = 0; i < steps.size(); ++i)
    if (steps[i].is_action() && steps[i].action == gripper_action::open_gripper) open_at = i;
  CHECK(steps[open_at - 1].p_unit.x() == doctest::Approx(0.65).epsilon(0.02));
}

TEST_CASE("template llm: pick and lift, push, and tasks it cannot plan") {
  auto lift = plan_for("lift the blue block", {box("blue block", object_role::target, {0.0, 0.0, 0.0}, 0.02, 0.07)});
  REQUIRE(lift.parsed.has_value());
  CHECK(lift.validation.ok());
  CHECK(actions(lift.parsed->steps) == std::vector<gripper_action>{gripper_action::grasp});
  auto push = plan_for("push the blue block to the left", {box("blue block", object_role::target, {0.0, 0.0, 0.0}, 0.02, 0.07)});
  REQUIRE(push.parsed.has_value());
  CHECK(push.validation.ok());
  CHECK(actions(push.parsed->steps) == std::vector<gripper_action>{gripper_action::close_gripper, gripper_action::open_gripper});
  // Pushing left: the end point is left of the start.
  std::vector<Eigen::Vector3d> pts;
  for (const auto& s : push.parsed->steps)
    if (s.is_point()) pts.push_back(s.p_unit);
  CHECK(pts.back().x() < pts.front().x());
  auto unknown = plan_for("open the drawer", {box("blue block", object_role::target, {0.0, 0.0, 0.0}, 0.02, 0.07)});
  REQUIRE_FALSE(unknown.parsed.has_value());
  CHECK(unknown.parsed.error().code == parse_errc::no_answer_block);
}

TEST_CASE("template llm: judge and extraction answers parse with the knowledge parsers") {
  const template_llm llm;
  episode_summary ok{"put the green block on the red mat", "- green block (target)\n- red mat (other)\n",
             "pre_grasp at (0.1, 0.2, 0.2)\nclose at (0.1, 0.2, 0.05) Grasp / Close Gripper\nopen at (0.3, 0.1, 0.06) Open Gripper\n", {}};
  auto v = parse_judge(llm.complete(judge_messages(ok), {})->text);
  REQUIRE(v.has_value());
  CHECK(v->verdict.status == outcome::success);
  episode_summary never_released = ok;
  never_released.trajectory = "close at (0.1, 0.2, 0.05) Grasp / Close Gripper\n";
  auto f = parse_judge(llm.complete(judge_messages(never_released), {})->text);
  REQUIRE(f.has_value());
  CHECK(f->verdict.status == outcome::failure);
  for (const auto& verdict : {v->verdict, f->verdict}) {
    auto items = parse_extraction(llm.complete(extraction_messages(ok, verdict, 3), {})->text);
    REQUIRE(items.has_value());
    CHECK(!items->items.empty());
  }
}

TEST_CASE("template_llm_settings::validate: every field, and complete() returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = backend_errc::invalid_settings;
  CHECK(template_llm_settings{}.validate());
  template_llm_settings s;
  std::string field;
  SUBCASE("approach_height") {
    field = "template_llm_settings::approach_height";
    s.approach_height = -0.1;
  }
  SUBCASE("carry_clearance") {
    field = "template_llm_settings::carry_clearance";
    s.carry_clearance = std::nan("");
  }
  SUBCASE("place_clearance") {
    field = "template_llm_settings::place_clearance";
    s.place_clearance = 1.5;
  }
  SUBCASE("push_backoff") {
    field = "template_llm_settings::push_backoff";
    s.push_backoff = std::numeric_limits<double>::infinity();
  }
  SUBCASE("push_distance") {
    field = "template_llm_settings::push_distance";
    s.push_distance = -1.0;
  }
  SUBCASE("decimals") {
    field = "template_llm_settings::decimals";
    s.decimals = 0;
    check_setting_error(s.validate(), bad, field);
    s.decimals = 10;
  }
  SUBCASE("inline_reasoning: both values") {
    s.inline_reasoning = false;
    CHECK(s.validate());
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    template_llm llm;
    llm.settings = s;
    const std::vector<chat_message> msgs{{chat_role::user, "<quest>pick up the cube</quest> <scene>[]</scene>"}};
    check_setting_error(llm.complete(msgs, {}), bad, field);
  }
}
