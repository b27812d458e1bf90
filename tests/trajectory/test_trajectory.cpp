// SPDX-License-Identifier: Apache-2.0
#include "gvla/trajectory/trajectory.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>

using namespace gvla;

namespace {

world_step pt(double x, double y, double z) { return world_step{path_step::kind::point, {x, y, z}, gripper_action::open_gripper}; }
world_step act(gripper_action a) { return world_step{path_step::kind::action, Eigen::Vector3d::Zero(), a}; }

/// A top-down grasp at (0.1, 0.2, 0.03): approach -z, closing +x.
grasp_candidate top_down(double x = 0.1, double y = 0.2, double z = 0.03) {
  grasp_candidate g;
  g.T_world_grasp.linear() << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  g.T_world_grasp.translation() = Eigen::Vector3d(x, y, z);
  g.width_m = 0.05;
  g.score = 1.0;
  return g;
}

}  // namespace

TEST_CASE("trajectory: pick and place with a grasp pose, hand-computed") {
  const std::vector<world_step> path{pt(0.1, 0.2, 0.25), pt(0.1, 0.2, 0.04), act(gripper_action::grasp), pt(0.1, 0.2, 0.3),
                                     pt(0.3, 0.1, 0.3),  pt(0.3, 0.1, 0.06), act(gripper_action::open_gripper), pt(0.3, 0.1, 0.3)};
  auto t = assemble_trajectory(path, top_down());
  REQUIRE(t.has_value());
  const auto& w = t->waypoints;
  REQUIRE(w.size() == 9);
  // 0: approach point as planned, open, grasp orientation.
  CHECK(w[0].kind == waypoint_kind::path);
  CHECK(w[0].p_world.isApprox(Eigen::Vector3d(0.1, 0.2, 0.25)));
  CHECK_FALSE(w[0].gripper_closed);
  // 1, 2: the point before Grasp is replaced by pre-grasp (10 cm back along the approach, i.e. up) and grasp.
  CHECK(w[1].kind == waypoint_kind::pre_grasp);
  CHECK(w[1].p_world.isApprox(Eigen::Vector3d(0.1, 0.2, 0.13)));
  CHECK(w[2].kind == waypoint_kind::grasp);
  CHECK(w[2].p_world.isApprox(Eigen::Vector3d(0.1, 0.2, 0.03)));
  REQUIRE(t->grasp_waypoint == std::optional<std::size_t>(2));
  // 3: close at the grasp pose.
  CHECK(w[3].kind == waypoint_kind::close);
  CHECK(w[3].gripper_closed);
  CHECK(w[3].p_world.isApprox(w[2].p_world));
  // 4..6: carried points shifted by the grasp offset (0.03 - 0.04 = -0.01 in z), closed.
  CHECK(w[4].p_world.isApprox(Eigen::Vector3d(0.1, 0.2, 0.29)));
  CHECK(w[6].p_world.isApprox(Eigen::Vector3d(0.3, 0.1, 0.05)));
  CHECK(w[6].gripper_closed);
  // 7: open where the path says; 8: retreat open.
  CHECK(w[7].kind == waypoint_kind::open);
  CHECK_FALSE(w[7].gripper_closed);
  CHECK_FALSE(w[8].gripper_closed);
  // Orientation: the grasp's everywhere (hold mode).
  const Eigen::Quaterniond q(top_down().T_world_grasp.linear());
  for (const auto& x : w) CHECK(x.q_world_tcp.angularDistance(q) < 1e-12);
  CHECK(validate_trajectory(*t).has_value());
}

TEST_CASE("trajectory: no carry offset keeps the planned points") {
  const std::vector<world_step> path{pt(0.1, 0.2, 0.04), act(gripper_action::grasp), pt(0.1, 0.2, 0.3)};
  trajectory_settings s;
  s.carry_offset = false;
  auto t = assemble_trajectory(path, top_down(), s);
  REQUIRE(t.has_value());
  CHECK(t->waypoints.back().p_world.isApprox(Eigen::Vector3d(0.1, 0.2, 0.3)));
}

TEST_CASE("trajectory: interpolated orientation goes from the start orientation to the grasp orientation") {
  grasp_candidate g = top_down();
  g.T_world_grasp.linear() = Eigen::AngleAxisd(0.8, Eigen::Vector3d::UnitY()).toRotationMatrix() * g.T_world_grasp.linear();
  const std::vector<world_step> path{pt(0.0, 0.0, 0.3), pt(0.05, 0.1, 0.2), pt(0.1, 0.2, 0.04), act(gripper_action::grasp)};
  trajectory_settings s;
  s.orientation = orientation_mode::interpolate;
  auto t = assemble_trajectory(path, g, s);
  REQUIRE(t.has_value());
  const Eigen::Quaterniond qg(g.T_world_grasp.linear());
  CHECK(t->waypoints[0].q_world_tcp.angularDistance(s.start_orientation) < 1e-12);
  const double mid = t->waypoints[1].q_world_tcp.angularDistance(s.start_orientation);
  CHECK(mid > 0.0);
  CHECK(mid < s.start_orientation.angularDistance(qg));
  CHECK(t->waypoints[2].q_world_tcp.angularDistance(qg) < 1e-12);  // pre-grasp
  CHECK(validate_trajectory(*t).has_value());
}

TEST_CASE("trajectory: a push without Grasp keeps points and closes where asked") {
  const std::vector<world_step> path{pt(0.0, 0.0, 0.2), pt(0.0, 0.0, 0.02), act(gripper_action::close_gripper), pt(0.2, 0.0, 0.02),
                                     act(gripper_action::open_gripper)};
  auto t = assemble_trajectory(path, std::nullopt);
  REQUIRE(t.has_value());
  REQUIRE(t->waypoints.size() == 5);
  CHECK_FALSE(t->grasp_waypoint.has_value());
  CHECK(t->waypoints[2].kind == waypoint_kind::close);
  CHECK(t->waypoints[3].gripper_closed);
  CHECK(t->waypoints[3].p_world.isApprox(Eigen::Vector3d(0.2, 0.0, 0.02)));
  CHECK(t->waypoints[0].q_world_tcp.angularDistance(trajectory_settings{}.start_orientation) < 1e-12);
  CHECK(validate_trajectory(*t).has_value());
}

TEST_CASE("trajectory: bad paths, grasps and settings have codes") {
  const std::vector<world_step> no_points{act(gripper_action::open_gripper)};
  CHECK(assemble_trajectory(no_points, std::nullopt).error().code == trajectory_errc::empty_path);
  const std::vector<world_step> two_grasps{pt(0, 0, 0.1), act(gripper_action::grasp), pt(0, 0, 0.2), act(gripper_action::open_gripper),
                                           pt(0, 0, 0.1), act(gripper_action::grasp)};
  auto e = assemble_trajectory(two_grasps, top_down());
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == trajectory_errc::bad_path);
  CHECK(e.error().index == std::optional<std::size_t>(5));
  const std::vector<world_step> grasp_first{act(gripper_action::grasp), pt(0, 0, 0.1)};
  CHECK(assemble_trajectory(grasp_first, top_down()).error().code == trajectory_errc::bad_path);
  const std::vector<world_step> nan_point{pt(0, std::nan(""), 0.1)};
  CHECK(assemble_trajectory(nan_point, std::nullopt).error().index == std::optional<std::size_t>(0));
  const std::vector<world_step> grasping{pt(0, 0, 0.1), act(gripper_action::grasp)};
  CHECK(assemble_trajectory(grasping, std::nullopt).error().code == trajectory_errc::bad_grasp);
  grasp_candidate skew = top_down();
  skew.T_world_grasp.linear()(0, 1) = 0.5;
  CHECK(assemble_trajectory(grasping, skew).error().code == trajectory_errc::bad_grasp);
  grasp_candidate nan_pose = top_down();
  nan_pose.T_world_grasp.translation().x() = std::nan("");
  CHECK(assemble_trajectory(grasping, nan_pose).error().code == trajectory_errc::bad_grasp);
  trajectory_settings s;
  s.pre_grasp_backoff_m = -1;
  CHECK(assemble_trajectory(grasping, top_down(), s).error().code == trajectory_errc::invalid_settings);
}

TEST_CASE("trajectory: validate_trajectory catches NaN, non-unit quaternions and stray gripper changes") {
  const std::vector<world_step> path{pt(0.1, 0.2, 0.04), act(gripper_action::grasp), pt(0.1, 0.2, 0.3)};
  const trajectory good = assemble_trajectory(path, top_down()).value();
  REQUIRE(validate_trajectory(good).has_value());
  trajectory t = good;
  t.waypoints[3].p_world.z() = std::numeric_limits<double>::infinity();
  CHECK(validate_trajectory(t).error().index == std::optional<std::size_t>(3));
  t = good;
  t.waypoints[0].q_world_tcp.coeffs() *= 1.5;
  CHECK(validate_trajectory(t).error().code == trajectory_errc::invalid_trajectory);
  t = good;
  t.waypoints[3].gripper_closed = false;  // opens at a path waypoint
  auto e = validate_trajectory(t);
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().index == std::optional<std::size_t>(3));
}

TEST_CASE("trajectory_settings::validate: every field, and assemble_trajectory returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = trajectory_errc::invalid_settings;
  CHECK(trajectory_settings{}.validate());
  trajectory_settings s;
  std::string field;
  SUBCASE("pre_grasp_backoff_m") {
    field = "trajectory_settings::pre_grasp_backoff_m";
    s.pre_grasp_backoff_m = std::nan("");
    check_setting_error(s.validate(), bad, field);
    s.pre_grasp_backoff_m = -0.01;
  }
  SUBCASE("orientation") {
    field = "trajectory_settings::orientation";
    s.orientation = static_cast<orientation_mode>(2);
  }
  SUBCASE("start_orientation") {
    field = "trajectory_settings::start_orientation";
    s.start_orientation = Eigen::Quaterniond(0, 0, 0, 0);
    check_setting_error(s.validate(), bad, field);
    s.start_orientation = Eigen::Quaterniond(std::nan(""), 0, 0, 1);
  }
  SUBCASE("carry_offset and start_open: both values") {
    s.carry_offset = false;
    s.start_open = false;
    CHECK(s.validate());
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    const std::vector<world_step> path{pt(0.1, 0.2, 0.25), act(gripper_action::grasp)};
    check_setting_error(assemble_trajectory(path, top_down(), s), bad, field);
  }
}
