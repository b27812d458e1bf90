// SPDX-License-Identifier: Apache-2.0
#include "gvla/grasp/selection.hpp"

#include "grasp/grasp_test_util.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

using namespace gvla;
using gvla::test::make_candidate;

namespace {

filter_result all_accepted(std::size_t n) {
  filter_result f;
  f.reasons.assign(n, rejection_reason::none);
  for (std::size_t i = 0; i < n; ++i) f.accepted.push_back(static_cast<std::uint32_t>(i));
  f.counts.accepted = n;
  return f;
}

Eigen::Matrix3d top_down() {
  Eigen::Matrix3d R;
  R.col(0) = Eigen::Vector3d(1, 0, 0);
  R.col(2) = Eigen::Vector3d(0, 0, -1);
  R.col(1) = R.col(2).cross(R.col(0));
  return R;
}

}  // namespace

TEST_CASE("object_centre: centroid of the finite points") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<Eigen::Vector3d> pts{{0, 0, 0}, {1, 0, 0}, {nan, 0, 0}, {0, 2, 1}};
  auto c = object_centre(pts);
  REQUIRE(c);
  CHECK((*c - Eigen::Vector3d(1.0 / 3.0, 2.0 / 3.0, 1.0 / 3.0)).norm() < 1e-15);
  CHECK(object_centre({}).error().code == grasp_errc::empty_object);
  const std::vector<Eigen::Vector3d> bad{{nan, 0, 0}};
  CHECK(object_centre(bad).error().code == grasp_errc::empty_object);
}

TEST_CASE("nearest centre among the accepted, rejected ones ignored") {
  const Eigen::Matrix3d R = top_down();
  const std::vector<grasp_candidate> cs{make_candidate(R, {0.00, 0, 0.1}, 0.04, 0.9),   // nearest, but rejected
                                        make_candidate(R, {0.05, 0, 0.1}, 0.04, 0.1),
                                        make_candidate(R, {0.02, 0, 0.1}, 0.04, 0.2),   // chosen
                                        make_candidate(R, {0.03, 0, 0.1}, 0.04, 0.99)};
  filter_result f = all_accepted(4);
  f.reasons[0] = rejection_reason::palm;
  auto s = select_nearest_centre(cs, f, Eigen::Vector3d(0, 0, 0.1));
  REQUIRE(s);
  CHECK(s->index == 2);
  CHECK(s->distance_m == doctest::Approx(0.02));
  CHECK(s->considered == 3);
  CHECK(s->outside_cone == 0);

  // Weighting the score: cost = d - 0.05 * score: 0.02 - 0.01 = 0.01 vs 0.03 - 0.0495 = -0.0195.
  selection_settings w;
  w.score_weight_m = 0.05;
  auto sw = select_nearest_centre(cs, f, Eigen::Vector3d(0, 0, 0.1), w);
  REQUIRE(sw);
  CHECK(sw->index == 3);
  CHECK(sw->cost == doctest::Approx(0.03 - 0.05 * 0.99));
}

TEST_CASE("ties: the higher score, then the lower index") {
  const Eigen::Matrix3d R = top_down();
  const std::vector<grasp_candidate> cs{make_candidate(R, {0.25, 0, 0}, 0.04, 0.3),
                                        make_candidate(R, {-0.25, 0, 0}, 0.04, 0.7),
                                        make_candidate(R, {0, 0.25, 0}, 0.04, 0.7)};
  auto s = select_nearest_centre(cs, all_accepted(3), Eigen::Vector3d::Zero());
  REQUIRE(s);
  CHECK(s->index == 1);  // equal distance 0.25 (exact): higher score beats index 0; index 1 beats 2
}

TEST_CASE("approach cone: top-down within 30 degrees") {
  auto tilted = [](double deg) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(deg * std::numbers::pi / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix() * top_down();
    return R;
  };
  const std::vector<grasp_candidate> cs{make_candidate(tilted(45), {0.0, 0, 0.1}, 0.04),   // nearest, outside
                                        make_candidate(tilted(20), {0.04, 0, 0.1}, 0.04),  // inside
                                        make_candidate(tilted(0), {0.06, 0, 0.1}, 0.04)};  // inside, farther
  selection_settings s;
  s.cone = approach_cone{};  // (0, 0, -1), pi / 6
  auto r = select_nearest_centre(cs, all_accepted(3), Eigen::Vector3d(0, 0, 0.1), s);
  REQUIRE(r);
  CHECK(r->index == 1);
  CHECK(r->outside_cone == 1);
  CHECK(r->considered == 2);
  auto no_cone = select_nearest_centre(cs, all_accepted(3), Eigen::Vector3d(0, 0, 0.1));
  CHECK(no_cone->index == 0);
  s.cone->half_angle_rad = 10.0 * std::numbers::pi / 180.0;
  CHECK(select_nearest_centre(cs, all_accepted(3), Eigen::Vector3d(0, 0, 0.1), s)->index == 2);
  s.cone->axis_world = Eigen::Vector3d(1, 0, 0);  // nobody approaches along +x
  auto none = select_nearest_centre(cs, all_accepted(3), Eigen::Vector3d(0, 0, 0.1), s);
  REQUIRE(!none);
  CHECK(none.error().code == grasp_errc::no_feasible_grasp);
  CHECK(none.error().message.find("outside cone 3") != std::string::npos);
}

TEST_CASE("selection errors: no candidates, mismatch, nothing feasible, bad settings") {
  const Eigen::Matrix3d R = top_down();
  const std::vector<grasp_candidate> cs{make_candidate(R, {0, 0, 0}, 0.04), make_candidate(R, {1, 0, 0}, 0.04)};
  const Eigen::Vector3d c = Eigen::Vector3d::Zero();
  CHECK(select_nearest_centre({}, filter_result{}, c).error().code == grasp_errc::no_candidates);
  CHECK(select_nearest_centre(cs, all_accepted(3), c).error().code == grasp_errc::size_mismatch);
  filter_result rejected;
  rejected.reasons = {rejection_reason::finger, rejection_reason::empty};
  rejected.counts.finger = 1;
  rejected.counts.empty = 1;
  auto e = select_nearest_centre(cs, rejected, c);
  REQUIRE(!e);
  CHECK(e.error().code == grasp_errc::no_feasible_grasp);
  CHECK(e.error().message ==
        "no collision-free grasp among 2 candidates (accepted 0, invalid 0, finger 1, palm 0, corridor 0, empty 1, "
        "occluded 0, obstacle 0, outside cone 0)");
  CHECK(select_nearest_centre(cs, all_accepted(2), Eigen::Vector3d(std::nan(""), 0, 0)).error().code ==
        grasp_errc::invalid_settings);
  selection_settings s;
  s.score_weight_m = -1.0;
  CHECK(select_nearest_centre(cs, all_accepted(2), c, s).error().code == grasp_errc::invalid_settings);
  s = {};
  s.cone = approach_cone{Eigen::Vector3d::Zero(), 0.5};
  CHECK(select_nearest_centre(cs, all_accepted(2), c, s).error().code == grasp_errc::invalid_settings);
  s.cone = approach_cone{Eigen::Vector3d(0, 0, -1), 4.0};
  CHECK(select_nearest_centre(cs, all_accepted(2), c, s).error().code == grasp_errc::invalid_settings);
}

TEST_CASE("filter then select on the rendered scene: the pick is accepted and nearest") {
  const sim::scene sc = sim::render(sim::scene_config::benchmark(200, 150, 3));
  std::vector<std::uint8_t> labels;
  const auto scene = test::world_cloud(sc, &labels);
  std::vector<Eigen::Vector3f> object;
  std::vector<Eigen::Vector3d> object_d;
  for (std::size_t i = 0; i < scene.size(); ++i)
    if (labels[i] == 1) {
      object.push_back(scene[i]);
      object_d.push_back(scene[i].cast<double>());
    }
  const auto cs = test::candidates_around_target(sc, 1500, 11);
  auto f = filter_grasps(std::span<const grasp_candidate>(cs), scene, object);
  REQUIRE(f);
  const Eigen::Vector3d centre = object_centre(object_d).value();
  auto s = select_nearest_centre(cs, *f, centre);
  REQUIRE(s);
  CHECK(f->reasons[s->index] == rejection_reason::none);
  for (const std::uint32_t i : f->accepted) CHECK((cs[i].tcp_world() - centre).norm() >= s->distance_m);
}

TEST_CASE("selection_settings::validate: every field, and select_nearest_centre returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = grasp_errc::invalid_settings;
  CHECK(selection_settings{}.validate());
  selection_settings s;
  s.cone = approach_cone{};
  CHECK(s.validate());
  std::string field;
  SUBCASE("score_weight_m") {
    field = "selection_settings::score_weight_m";
    s.score_weight_m = std::nan("");
    check_setting_error(s.validate(), bad, field);
    s.score_weight_m = -0.5;
  }
  SUBCASE("cone.axis_world") {
    field = "selection_settings::cone.axis_world";
    s.cone->axis_world = Eigen::Vector3d(0, std::nan(""), 1);
    check_setting_error(s.validate(), bad, field);
    s.cone->axis_world = Eigen::Vector3d::Zero();
  }
  SUBCASE("cone.half_angle_rad") {
    field = "selection_settings::cone.half_angle_rad";
    s.cone->half_angle_rad = -0.1;
    check_setting_error(s.validate(), bad, field);
    s.cone->half_angle_rad = 3.2;
  }
  check_setting_error(s.validate(), bad, field);
  const Eigen::Matrix3d R = top_down();
  const std::vector<grasp_candidate> cs{make_candidate(R, {0, 0, 0}, 0.04), make_candidate(R, {1, 0, 0}, 0.04)};
  check_setting_error(select_nearest_centre(cs, all_accepted(2), Eigen::Vector3d::Zero(), s), bad, field);
}
