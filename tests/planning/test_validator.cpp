// SPDX-License-Identifier: Apache-2.0
#include "gvla/planning/validator.hpp"
#include "planning/planning_test_util.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <random>

namespace {

using gvla::gripper_action;
using gvla::path_step;
using gvla::planning_errc;

gvla::workspace box_ws() { return *gvla::workspace::create({-1, -1, 0}, {1, 1, 1}); }  // 2 x 2 x 1 m

using gvla::test::A;
using gvla::test::P;

std::vector<planning_errc> codes(const gvla::path_validation& v) {
  std::vector<planning_errc> c;
  for (const auto& f : v.findings) c.push_back(f.code);
  return c;
}
std::vector<std::size_t> steps(const gvla::path_validation& v) {
  std::vector<std::size_t> c;
  for (const auto& f : v.findings) c.push_back(f.step);
  return c;
}

}  // namespace

TEST_CASE("a clean path validates and converts to world coordinates exactly") {
  const gvla::unit_path p{P(0.5, 0.5, 0.2), A(gripper_action::grasp), P(0.25, 0.75, 0.5), A(gripper_action::open_gripper)};
  const auto v = gvla::validate_path(p, box_ws());
  CHECK(v.ok());
  CHECK(v.notes.empty());
  auto w = gvla::to_world(v, box_ws());
  REQUIRE(w);
  REQUIRE(w->size() == 4);
  CHECK((*w)[0].p_world == Eigen::Vector3d(0.0, 0.0, 0.2));
  CHECK_FALSE((*w)[1].is_point());
  CHECK((*w)[1].action == gripper_action::grasp);
  CHECK((*w)[2].p_world == Eigen::Vector3d(-0.5, 0.5, 0.5));
  CHECK((*w)[3].action == gripper_action::open_gripper);
}

TEST_CASE("point count: none, exactly the limit, one over; the limit is configurable") {
  const auto none = gvla::validate_path({A(gripper_action::close_gripper)}, box_ws());
  CHECK(codes(none) == std::vector{planning_errc::no_points});
  CHECK(steps(none) == std::vector<std::size_t>{1});
  CHECK(gvla::validate_path({}, box_ws()).findings.at(0).code == planning_errc::no_points);
  gvla::unit_path p;
  for (int i = 0; i < 20; ++i) p.push_back(P(0.5, 0.5, 0.01 * i));
  CHECK(gvla::validate_path(p, box_ws()).ok());
  p.insert(p.begin() + 3, A(gripper_action::close_gripper));
  p.push_back(P(0.5, 0.5, 0.5));
  p.push_back(P(0.5, 0.5, 0.6));
  const auto over = gvla::validate_path(p, box_ws());
  CHECK(codes(over) == std::vector{planning_errc::too_many_points});
  CHECK(steps(over) == std::vector<std::size_t>{21});
  CHECK(over.findings[0].message == "step 21: point 21 exceeds the limit of 20 points");
  gvla::path_validation_settings st;
  st.max_points = 25;
  CHECK(gvla::validate_path(p, box_ws(), st).ok());
}

TEST_CASE("finite and in bounds: reject, tolerance clamp, clamp policy") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const gvla::unit_path p{P(0.5, nan, 0.5), P(1.02, 0.5, 0.5), P(-0.3, 0.5, 0.5), P(0.5, 0.5, 0.5)};
  const auto v = gvla::validate_path(p, box_ws());
  CHECK(codes(v) == std::vector{planning_errc::non_finite_point, planning_errc::outside_workspace,
                                planning_errc::outside_workspace});
  CHECK(steps(v) == std::vector<std::size_t>{0, 1, 2});
  CHECK(v.findings[0].message == "step 0: point (0.500, nan, 0.500) is not finite");
  CHECK(v.findings[1].message ==
        "step 1: point (1.020, 0.500, 0.500) is outside the workspace; every coordinate must be between 0 and 1");
  gvla::path_validation_settings st;
  st.tolerance = 0.05;
  const auto t = gvla::validate_path(p, box_ws(), st);
  CHECK(codes(t) == std::vector{planning_errc::non_finite_point, planning_errc::outside_workspace});
  CHECK(steps(t) == std::vector<std::size_t>{0, 2});
  REQUIRE(t.notes.size() == 1);
  CHECK(t.notes[0].step == 1);
  CHECK(t.path[1].p_unit == Eigen::Vector3d(1.0, 0.5, 0.5));
  st.bounds = gvla::bounds_policy::clamp;
  const auto c = gvla::validate_path(p, box_ws(), st);
  CHECK(codes(c) == std::vector{planning_errc::non_finite_point});
  CHECK(c.notes.size() == 2);
  CHECK(c.path[2].p_unit == Eigen::Vector3d(0.0, 0.5, 0.5));
  CHECK(c.notes[1].message == "step 2: point (-0.300, 0.500, 0.500) clamped to (0.000, 0.500, 0.500)");
  const auto z = gvla::validate_path(p, box_ws(), gvla::path_validation_settings{0});
  CHECK(codes(z) == std::vector{planning_errc::invalid_settings});
}

TEST_CASE("gripper logic: double close, double open, grasp before any point, start state") {
  const gvla::unit_path p{A(gripper_action::grasp),         P(0.1, 0.1, 0.1), A(gripper_action::close_gripper),
                          A(gripper_action::open_gripper),  A(gripper_action::open_gripper), P(0.2, 0.2, 0.2),
                          A(gripper_action::close_gripper), A(gripper_action::grasp)};
  const auto v = gvla::validate_path(p, box_ws());
  CHECK(codes(v) == std::vector{planning_errc::action_before_point, planning_errc::gripper_already_closed,
                                planning_errc::gripper_already_open, planning_errc::gripper_already_closed});
  CHECK(steps(v) == std::vector<std::size_t>{0, 2, 4, 7});
  CHECK(v.findings[3].message == "step 7: Grasp but the gripper is already closed");
  gvla::path_validation_settings st;
  st.start_open = false;
  const auto w = gvla::validate_path({P(0.1, 0.1, 0.1), A(gripper_action::open_gripper)}, box_ws(), st);
  CHECK(w.ok());
  const auto x = gvla::validate_path({P(0.1, 0.1, 0.1), A(gripper_action::grasp)}, box_ws(), st);
  CHECK(codes(x) == std::vector{planning_errc::gripper_already_closed});
}

TEST_CASE("maximum step length is in world metres through the workspace") {
  gvla::path_validation_settings st;
  st.max_step_m = 0.5;
  // x extent is 2 m: 0.25 unit = 0.5 m (allowed); 0.3 unit = 0.6 m (too long). z extent 1 m.
  const gvla::unit_path p{P(0.0, 0.0, 0.0), P(0.25, 0.0, 0.0), A(gripper_action::close_gripper), P(0.55, 0.0, 0.0),
                          P(0.55, 0.0, 0.5)};
  const auto v = gvla::validate_path(p, box_ws(), st);
  CHECK(codes(v) == std::vector{planning_errc::step_too_long});
  CHECK(steps(v) == std::vector<std::size_t>{3});
  CHECK(v.findings[0].message ==
        "step 3: the move from step 1 is 0.600 m long, more than the maximum of 0.500 m; add intermediate points");
}

TEST_CASE("obstacle clearance: a path through an obstacle is flagged at the segment's end step") {
  // An obstacle column at world (0, 0), z 0..0.3.
  std::vector<Eigen::Vector3f> obst;
  for (int i = 0; i <= 30; ++i) obst.emplace_back(0.0f, 0.0f, 0.01f * static_cast<float>(i));
  gvla::path_validation_settings st;
  st.clearance_m = 0.05;
  const gvla::unit_path through{P(0.25, 0.5, 0.1), P(0.75, 0.5, 0.1)};  // x -0.5 -> 0.5 at z 0.1: crosses it
  const auto v = gvla::validate_path(through, box_ws(), obst, st);
  CHECK(codes(v) == std::vector{planning_errc::obstacle_too_close});
  CHECK(steps(v) == std::vector<std::size_t>{1});
  CHECK(v.findings[0].message ==
        "step 1: the move from step 0 passes 0.000 m from an obstacle (point 10), less than the clearance of 0.050 m; "
        "go around or above it");
  const gvla::unit_path over{P(0.25, 0.5, 0.4), A(gripper_action::grasp), P(0.75, 0.5, 0.4)};  // 0.1 m above the top
  CHECK(gvla::validate_path(over, box_ws(), obst, st).ok());
  st.clearance_m = 0.11;
  const auto near = gvla::validate_path(over, box_ws(), obst, st);
  CHECK(codes(near) == std::vector{planning_errc::obstacle_too_close});
  CHECK(steps(near) == std::vector<std::size_t>{2});
  // A one-point path inside the obstacle.
  const auto one = gvla::validate_path({P(0.5, 0.5, 0.2)}, box_ws(), obst, st);
  CHECK(codes(one) == std::vector{planning_errc::obstacle_too_close});
  CHECK(one.findings[0].message.rfind("step 0: the point passes 0.000 m", 0) == 0);
  // No obstacles at all.
  const std::vector<Eigen::Vector3f> none;
  CHECK(gvla::validate_path(through, box_ws(), none, st).ok());
}

TEST_CASE("obstacle clearance agrees with a brute-force oracle on random paths") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<float> u(-1.0f, 1.0f), uz(0.0f, 1.0f);
  std::uniform_real_distribution<double> uu(0.0, 1.0);
  std::vector<Eigen::Vector3f> obst;
  for (int i = 0; i < 400; ++i) obst.emplace_back(u(rng) * 0.6f, u(rng) * 0.6f, uz(rng) * 0.4f);
  gvla::path_validation_settings st;
  st.clearance_m = 0.04;
  const gvla::path_validator<std::vector<Eigen::Vector3f>> validator(box_ws(), obst, st);
  const auto w = box_ws();
  std::size_t flagged = 0, total = 0;
  for (int trial = 0; trial < 200; ++trial) {
    gvla::unit_path p;
    const int n = 1 + static_cast<int>(rng() % 8);
    for (int i = 0; i < n; ++i) p.push_back(P(uu(rng), uu(rng), uu(rng)));
    std::vector<std::size_t> expect;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3f b = w.from_unit(p[static_cast<std::size_t>(i)].p_unit).cast<float>();
      const Eigen::Vector3f a = w.from_unit(p[static_cast<std::size_t>(i == 0 ? 0 : i - 1)].p_unit).cast<float>();
      if (i == 0 && n > 1) continue;
      float best = std::numeric_limits<float>::infinity();
      for (const auto& q : obst) best = std::min(best, gvla::detail::point_segment_distance(q, a, b));
      if (best < 0.04f) expect.push_back(static_cast<std::size_t>(i));
    }
    const auto v = validator.validate(p);
    CHECK(steps(v) == expect);
    flagged += expect.size();
    total += static_cast<std::size_t>(n == 1 ? 1 : n - 1);
  }
  // The oracle must see both outcomes for the test to mean anything.
  CHECK(flagged > 20);
  CHECK(flagged < total - 20);
}

TEST_CASE("obstacle_points collects the scene's obstacle points only, and to_world reports the first finding") {
  std::vector<gvla::scene_object> objs(2);
  objs[0].role = gvla::object_role::target;
  objs[0].points_world = {{1, 1, 1}};
  objs[1].role = gvla::object_role::obstacle;
  objs[1].points_world = {{0.5, 0, 0}, {std::numeric_limits<double>::infinity(), 0, 0}, {0, 0.5, 0}};
  const auto pts = gvla::obstacle_points(objs);
  REQUIRE(pts.size() == 2);
  CHECK(pts[1] == Eigen::Vector3f(0, 0.5f, 0));
  const auto v = gvla::validate_path({A(gripper_action::open_gripper), P(2, 0, 0)}, box_ws());
  auto w = gvla::to_world(v, box_ws());
  REQUIRE_FALSE(w);
  CHECK(w.error().code == planning_errc::invalid_path);
  CHECK(w.error().index == 0u);
  CHECK(w.error().message == "step 0: Open Gripper but the gripper is already open (and 1 more)");
}

TEST_CASE("path_validation_settings::validate: every field, and the validators report the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = planning_errc::invalid_settings;
  CHECK(gvla::path_validation_settings{}.validate());
  gvla::path_validation_settings s;
  std::string field;
  SUBCASE("max_points") {
    field = "path_validation_settings::max_points";
    s.max_points = 0;
  }
  SUBCASE("tolerance") {
    field = "path_validation_settings::tolerance";
    s.tolerance = std::numeric_limits<double>::quiet_NaN();
    check_setting_error(s.validate(), bad, field);
    s.tolerance = std::numeric_limits<double>::infinity();
    check_setting_error(s.validate(), bad, field);
    s.tolerance = -0.01;
  }
  SUBCASE("bounds") {
    field = "path_validation_settings::bounds";
    s.bounds = static_cast<gvla::bounds_policy>(9);
  }
  SUBCASE("max_step_m") {
    field = "path_validation_settings::max_step_m";
    s.max_step_m = std::numeric_limits<double>::quiet_NaN();
    check_setting_error(s.validate(), bad, field);
    s.max_step_m = 0.0;
  }
  SUBCASE("clearance_m") {
    field = "path_validation_settings::clearance_m";
    s.clearance_m = std::numeric_limits<double>::infinity();
    check_setting_error(s.validate(), bad, field);
    s.clearance_m = -0.01;
  }
  SUBCASE("start_open: both values") {
    s.start_open = false;
    CHECK(s.validate());
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    const gvla::unit_path p{gvla::test::P(0.5, 0.5, 0.5), gvla::test::P(2.0, 0.5, 0.5)};
    const std::vector<Eigen::Vector3f> obstacles{{0.0f, 0.0f, 0.5f}};
    for (const auto& v : {gvla::validate_path(p, box_ws(), s), gvla::validate_path(p, box_ws(), obstacles, s)}) {
      CHECK(codes(v) == std::vector{planning_errc::invalid_settings});  // the only finding: nothing else checked
      CHECK(steps(v) == std::vector<std::size_t>{p.size()});
      CHECK(v.findings[0].message.find(field) != std::string::npos);
    }
  }
}

namespace {
/// The most digits before a '.' anywhere in `s` (a complete fixed-notation number).
std::size_t longest_integer_part(const std::string& s) {
  std::size_t best = 0, run = 0;
  for (char c : s) {
    if (c >= '0' && c <= '9') ++run;
    else {
      if (c == '.') best = std::max(best, run);
      run = 0;
    }
  }
  return best;
}
}  // namespace

TEST_CASE("messages about extreme points are complete printable text (no unwritten buffer bytes)") {
  using L = std::numeric_limits<double>;
  for (const double v : {1e61, -1e61, 1e308, -1e308, L::max(), L::lowest(), L::denorm_min(), L::infinity(),
                         -L::infinity(), L::quiet_NaN()}) {
    CAPTURE(v);
    const gvla::unit_path p{P(v, 0.5, 0.5), P(0.5, v, 0.5), A(gripper_action::grasp), P(0.5, 0.5, v)};
    for (const bool clamp : {false, true}) {
      gvla::path_validation_settings st;
      if (clamp) st.bounds = gvla::bounds_policy::clamp;
      const auto r = gvla::validate_path(p, box_ws(), st);
      for (const auto* list : {&r.findings, &r.notes})
        for (const auto& f : *list) {
          CAPTURE(f.message);
          for (char c : f.message) CHECK((static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) <= 0x7E));
          if (std::abs(v) >= 1e61 && std::isfinite(v) && f.code == planning_errc::outside_workspace)
            CHECK(longest_integer_part(f.message) >= 61);
        }
    }
  }
}
