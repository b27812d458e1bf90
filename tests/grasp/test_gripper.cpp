// SPDX-License-Identifier: Apache-2.0
#include "gvla/grasp/gripper.hpp"
#include "grasp/grasp_test_util.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>

using namespace gvla;

namespace {

using gvla::test::dyadic_gripper;

}  // namespace

TEST_CASE("gripper defaults: Panda opening and TCP offset, W6 finger/palm/corridor sizes") {
  const parallel_jaw_gripper g = parallel_jaw_gripper::panda();
  CHECK(g.max_opening_m == 0.08);
  CHECK(g.tcp_from_hand_base_m == 0.1034);
  CHECK(g.finger_width_m == 0.01);
  CHECK(g.finger_length_m == 0.06);
  CHECK(g.finger_height_m == 0.02);
  CHECK(g.palm_thickness_m == 0.01);
  CHECK(g.corridor_length_m == 0.03);
  CHECK(g.has_corridor());
  CHECK(g.depth_extent_m() == doctest::Approx(0.10));
  CHECK(g.validate());
}

TEST_CASE("gripper validation: every bad dimension is invalid_gripper") {
  auto check_bad = [](auto mutate) {
    parallel_jaw_gripper g;
    mutate(g);
    auto r = g.validate();
    REQUIRE(!r);
    CHECK(r.error().code == grasp_errc::invalid_gripper);
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  check_bad([](parallel_jaw_gripper& g) { g.max_opening_m = 0.0; });
  check_bad([&](parallel_jaw_gripper& g) { g.max_opening_m = nan; });
  check_bad([](parallel_jaw_gripper& g) { g.finger_width_m = -0.01; });
  check_bad([](parallel_jaw_gripper& g) { g.finger_length_m = 0.0; });
  check_bad([](parallel_jaw_gripper& g) { g.finger_height_m = std::numeric_limits<double>::infinity(); });
  check_bad([](parallel_jaw_gripper& g) { g.palm_thickness_m = 0.0; });
  check_bad([](parallel_jaw_gripper& g) { g.palm_height_m = -1.0; });
  check_bad([](parallel_jaw_gripper& g) { g.corridor_length_m = -0.01; });
  check_bad([](parallel_jaw_gripper& g) { g.corridor_height_m = 0.0; });
  check_bad([&](parallel_jaw_gripper& g) { g.tcp_from_hand_base_m = nan; });
  parallel_jaw_gripper no_corridor;
  no_corridor.corridor_length_m = 0.0;
  no_corridor.corridor_height_m = 0.0;  // irrelevant without a corridor
  CHECK(no_corridor.validate());
  CHECK(!no_corridor.has_corridor());
}

TEST_CASE("gripper boxes for an opening (grasp frame)") {
  const parallel_jaw_gripper g;
  const gripper_boxes b = g.boxes(0.04);
  REQUIRE(b.size() == 4);
  CHECK(b[0].part == gripper_part::finger);
  CHECK(b[0].side == -1);
  CHECK((b[0].centre_grasp - Eigen::Vector3d(-0.025, 0, -0.03)).norm() < 1e-15);
  CHECK((b[0].half_extents_m - Eigen::Vector3d(0.005, 0.01, 0.03)).norm() < 1e-15);
  CHECK(b[1].side == 1);
  CHECK((b[1].centre_grasp - Eigen::Vector3d(0.025, 0, -0.03)).norm() < 1e-15);
  CHECK(b[2].part == gripper_part::palm);
  CHECK((b[2].centre_grasp - Eigen::Vector3d(0, 0, -0.065)).norm() < 1e-15);
  CHECK((b[2].half_extents_m - Eigen::Vector3d(0.03, 0.01, 0.005)).norm() < 1e-15);
  CHECK(b[3].part == gripper_part::corridor);
  CHECK((b[3].centre_grasp - Eigen::Vector3d(0, 0, -0.085)).norm() < 1e-15);
  CHECK((b[3].half_extents_m - Eigen::Vector3d(0.03, 0.01, 0.015)).norm() < 1e-15);
  for (const gripper_box& x : b) CHECK(x.R_grasp_box.isIdentity());
  parallel_jaw_gripper nc;
  nc.corridor_length_m = 0.0;
  CHECK(nc.boxes(0.04).size() == 3);
  const gripper_box r = g.closing_region(0.04);
  CHECK((r.half_extents_m - Eigen::Vector3d(0.02, 0.01, 0.03)).norm() < 1e-15);
}

TEST_CASE("inside convention on faces: fingers open, palm/corridor closed towards the fingertips") {
  const parallel_jaw_gripper g = dyadic_gripper();
  const double w = 0.0625;  // half 0.03125, outer 0.046875
  auto part = [&](double x, double y, double z) { return g.part_at(Eigen::Vector3d(x, y, z), w); };
  auto between = [&](double x, double y, double z) { return g.between_fingers(Eigen::Vector3d(x, y, z), w); };
  CHECK(part(0.04, 0.0, -0.03) == gripper_part::finger);
  CHECK(part(-0.04, 0.0, -0.03) == gripper_part::finger);
  CHECK(part(0.03125, 0.0, -0.03) == gripper_part::none);    // inner face
  CHECK(part(0.046875, 0.0, -0.03) == gripper_part::none);   // outer face
  CHECK(part(0.04, 0.0, 0.0) == gripper_part::none);         // fingertip face
  CHECK(part(0.04, 0.015625, -0.03) == gripper_part::none);  // height face
  CHECK(part(0.04, -0.015625, -0.03) == gripper_part::none);
  CHECK(part(0.04, 0.0, -0.0625) == gripper_part::palm);     // finger base face belongs to the palm
  CHECK(part(0.0, 0.0, -0.0625) == gripper_part::palm);      // palm face under the closing region
  CHECK(part(0.046875, 0.0, -0.065) == gripper_part::none);  // palm side face open
  CHECK(part(0.0, 0.015625, -0.065) == gripper_part::none);  // palm height face open
  CHECK(part(0.0, 0.0, -0.0703125) == gripper_part::corridor);  // palm back face belongs to the corridor
  CHECK(part(0.0, 0.0, -0.1015625) == gripper_part::none);      // corridor back face open
  CHECK(part(0.0, 0.0, -0.03) == gripper_part::none);
  CHECK(between(0.0, 0.0, -0.03));
  CHECK(!between(0.03125, 0.0, -0.03));
  CHECK(!between(0.0, 0.0, 0.0));
  CHECK(!between(0.0, 0.0, -0.0625));
  CHECK(!between(0.0, 0.015625, -0.03));
  CHECK(between(0.03124, 0.0, -0.0001));

  parallel_jaw_gripper nc = g;
  nc.corridor_length_m = 0.0;
  CHECK(nc.part_at(Eigen::Vector3d(0.0, 0.0, -0.0703125), w) == gripper_part::none);
  CHECK(nc.part_at(Eigen::Vector3d(0.0, 0.0, -0.07), w) == gripper_part::palm);

  // Zero opening: no closing region; the fingers touch at x = 0 but x = 0 is in neither.
  CHECK(g.part_at(Eigen::Vector3d(0.0, 0.0, -0.03), 0.0) == gripper_part::none);
  CHECK(g.part_at(Eigen::Vector3d(0.001, 0.0, -0.03), 0.0) == gripper_part::finger);
  CHECK(!g.between_fingers(Eigen::Vector3d(0.0, 0.0, -0.03), 0.0));
}

TEST_CASE("part_at agrees with the boxes away from faces (random points)") {
  const parallel_jaw_gripper g;
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> ux(-0.06, 0.06), uy(-0.015, 0.015), uz(-0.12, 0.01), uw(0.0, 0.08);
  int inside = 0;
  for (int k = 0; k < 20000; ++k) {
    const double w = uw(rng);
    const Eigen::Vector3d q(ux(rng), uy(rng), uz(rng));
    gripper_part expect = gripper_part::none;
    for (const gripper_box& b : g.boxes(w))
      if (((q - b.centre_grasp).cwiseAbs().array() < b.half_extents_m.array()).all()) expect = b.part;
    CHECK(g.part_at(q, w) == expect);
    const gripper_box r = g.closing_region(w);
    CHECK(g.between_fingers(q, w) == ((q - r.centre_grasp).cwiseAbs().array() < r.half_extents_m.array()).all());
    inside += expect != gripper_part::none;
  }
  CHECK(inside > 1000);
}

TEST_CASE("parallel_jaw_gripper::validate: the message names the field") {
  using gvla::test::check_setting_error;
  constexpr auto bad = grasp_errc::invalid_gripper;
  const std::pair<const char*, double parallel_jaw_gripper::*> fields[] = {
      {"parallel_jaw_gripper::max_opening_m", &parallel_jaw_gripper::max_opening_m},
      {"parallel_jaw_gripper::finger_width_m", &parallel_jaw_gripper::finger_width_m},
      {"parallel_jaw_gripper::finger_length_m", &parallel_jaw_gripper::finger_length_m},
      {"parallel_jaw_gripper::finger_height_m", &parallel_jaw_gripper::finger_height_m},
      {"parallel_jaw_gripper::palm_thickness_m", &parallel_jaw_gripper::palm_thickness_m},
      {"parallel_jaw_gripper::palm_height_m", &parallel_jaw_gripper::palm_height_m},
      {"parallel_jaw_gripper::corridor_length_m", &parallel_jaw_gripper::corridor_length_m},
      {"parallel_jaw_gripper::corridor_height_m", &parallel_jaw_gripper::corridor_height_m},
      {"parallel_jaw_gripper::tcp_from_hand_base_m", &parallel_jaw_gripper::tcp_from_hand_base_m}};
  for (const auto& [name, member] : fields) {
    parallel_jaw_gripper g;
    g.*member = -1.0;
    check_setting_error(g.validate(), bad, name);
  }
}
