// SPDX-License-Identifier: Apache-2.0
#include "gvla/trajectory/assemble_stage.hpp"

#include <doctest/doctest.h>

#include <vector>

namespace {

gvla::world_step step_point(double x, double y, double z) {
  return gvla::world_step{gvla::path_step::kind::point, {x, y, z}, gvla::gripper_action::open_gripper};
}
gvla::world_step step_action(gvla::gripper_action a) { return gvla::world_step{gvla::path_step::kind::action, {}, a}; }

gvla::grasp_candidate top_down_grasp(const Eigen::Vector3d& tcp) {
  gvla::grasp_candidate c;
  c.T_world_grasp.linear() << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  c.T_world_grasp.translation() = tcp;
  c.width_m = 0.04;
  return c;
}

}  // namespace

TEST_CASE("assemble_stage: a validated trajectory, and its text") {
  const std::vector<gvla::world_step> path{step_point(0.1, 0.0, 0.2), step_action(gvla::gripper_action::grasp), step_point(0.3, 0.0, 0.3),
                                           step_action(gvla::gripper_action::open_gripper)};
  const auto t = gvla::assemble_stage(path, top_down_grasp({0.1, 0.0, 0.05}));
  REQUIRE(t.ok());
  REQUIRE(t.report.grasp_waypoint.has_value());
  const std::string text = gvla::describe_trajectory(t.report);
  CHECK(text.find("pre_grasp at (0.100, 0.000, 0.150)") != std::string::npos);
  CHECK(text.find("Grasp / Close Gripper") != std::string::npos);
  CHECK(text.find("Open Gripper") != std::string::npos);
  // Every waypoint names the path step it comes from.
  for (const auto& w : t.report.waypoints) CHECK(w.source_step < path.size());
}

TEST_CASE("assemble_stage: failures name their step") {
  SUBCASE("a Grasp with no grasp") {
    const std::vector<gvla::world_step> path{step_point(0, 0, 0.2), step_action(gvla::gripper_action::grasp)};
    const auto t = gvla::assemble_stage(path, std::nullopt);
    REQUIRE_FALSE(t.ok());
    CHECK(t.failure->step == "assemble");
    CHECK(t.failure->error.code == gvla::trajectory_errc::bad_grasp);
  }
  SUBCASE("an empty path") {
    const auto t = gvla::assemble_stage(std::vector<gvla::world_step>{}, std::nullopt);
    REQUIRE_FALSE(t.ok());
    CHECK(t.failure->error.code == gvla::trajectory_errc::empty_path);
  }
  SUBCASE("a Close Gripper action alone is described as such") {
    const std::vector<gvla::world_step> path{step_point(0, 0, 0.2), step_action(gvla::gripper_action::close_gripper)};
    const auto t = gvla::assemble_stage(path, std::nullopt);
    REQUIRE(t.ok());
    const std::string text = gvla::describe_trajectory(t.report);
    CHECK(text.find(" Close Gripper") != std::string::npos);
    CHECK(text.find("Grasp / Close") == std::string::npos);
  }
}
