// SPDX-License-Identifier: Apache-2.0
#include "gvla/collision/grasp_obstacles.hpp"
#include "collision/collision_test_util.hpp"

#include <doctest/doctest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <random>
#include <span>
#include <vector>

namespace {

using gvla::gripper_part;
using gvla::test::at;
using gvla::test::box_gap;

gvla::grasp_candidate candidate(const Eigen::Isometry3d& T, double width) {
  gvla::grasp_candidate c;
  c.T_world_grasp = T;
  c.width_m = width;
  c.score = 0.5;
  return c;
}

Eigen::Matrix3d random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
}

// A candidate at the origin approaching along world -z (grasp z = world -z, closing along world x).
Eigen::Isometry3d top_down(double x, double y, double z) {
  Eigen::Isometry3d T = at(x, y, z);
  T.linear() = Eigen::AngleAxisd(std::acos(-1.0), Eigen::Vector3d::UnitX()).toRotationMatrix();
  return T;
}

}  // namespace

TEST_CASE("gripper_boxes_world: the gripper's boxes moved by the candidate pose, grown by the margin") {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (const bool corridor : {true, false}) {
    gvla::parallel_jaw_gripper g = gvla::parallel_jaw_gripper::panda();
    if (!corridor) g.corridor_length_m = 0.0;
    REQUIRE(g.has_corridor() == corridor);
    for (int trial = 0; trial < 50; ++trial) {
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = random_rotation(rng);
      T.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
      const double width = 0.01 + 0.06 * (u(rng) + 0.5), margin = trial % 2 ? 0.004 : 0.0;
      const auto w = gvla::gripper_boxes_world(g, candidate(T, width), margin);
      const auto local = g.boxes(width);
      REQUIRE(w.count == local.size());
      CHECK(w.count == (corridor ? 4u : 3u));
      CHECK(w.span().size() == w.count);
      for (std::size_t i = 0; i < w.count; ++i) {
        CHECK(w.parts[i] == local[i].part);
        CHECK((w.boxes[i].half_extents - (local[i].half_extents_m.array() + margin).matrix()).norm() == 0.0);
        // Every corner of the grasp-frame box, moved by T, is a corner of the world box.
        for (int k = 0; k < 8; ++k) {
          const Eigen::Vector3d s((k & 1) ? 1 : -1, (k & 2) ? 1 : -1, (k & 4) ? 1 : -1);
          const Eigen::Vector3d h = local[i].half_extents_m.array() + margin;
          const Eigen::Vector3d want = T * (local[i].centre_grasp + local[i].R_grasp_box * s.cwiseProduct(h));
          const Eigen::Vector3d got = w.boxes[i].T_world_box * s.cwiseProduct(w.boxes[i].half_extents);
          CHECK((got - want).norm() < 1e-12);
        }
      }
      CHECK(w.parts[0] == gripper_part::finger);
      CHECK(w.parts[1] == gripper_part::finger);
      CHECK(w.parts[2] == gripper_part::palm);
    }
  }
}

TEST_CASE("gripper_hits_obstacle agrees with a separating-axis oracle on random boxes") {
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(-0.12, 0.12), size(0.005, 0.06);
  const gvla::parallel_jaw_gripper g = gvla::parallel_jaw_gripper::panda();
  int hits = 0, free = 0, skipped = 0;
  for (int trial = 0; trial < 400; ++trial) {
    Eigen::Isometry3d Tb = Eigen::Isometry3d::Identity();
    Tb.linear() = random_rotation(rng);
    Tb.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
    const gvla::world_box obstacle{Tb, Eigen::Vector3d(size(rng), size(rng), size(rng))};
    gvla::obstacle_set set;
    REQUIRE(set.add_box(obstacle.T_world_box, obstacle.half_extents, "box"));
    Eigen::Isometry3d Tg = Eigen::Isometry3d::Identity();
    Tg.linear() = random_rotation(rng);
    const auto c = candidate(Tg, 0.04);
    const double margin = trial % 3 == 0 ? 0.005 : 0.0;
    // The oracle: the first gripper box (fingers, palm, corridor) that overlaps.
    const auto w = gvla::gripper_boxes_world(g, c, margin);
    std::optional<gripper_part> want;
    bool near_contact = false;
    for (std::size_t i = 0; i < w.count; ++i) {
      const double gap = box_gap(w.boxes[i], obstacle);
      near_contact = near_contact || std::abs(gap) < 1e-6;
      if (!want && gap <= 0.0) want = w.parts[i];
    }
    if (near_contact) {
      ++skipped;
      continue;
    }
    auto r = gvla::gripper_hits_obstacle(set, g, c, margin);
    REQUIRE(r);
    REQUIRE(r->has_value() == want.has_value());
    if (want) {
      CHECK((*r)->obstacle == 0);
      CHECK((*r)->part == *want);
      ++hits;
    } else {
      ++free;
    }
    CHECK(gvla::fcl_obstacle_check{&set, g, margin}(c) == want.has_value());
  }
  CHECK(hits > 50);
  CHECK(free > 50);
  CHECK(skipped < 10);
}

TEST_CASE("gripper_hits_obstacle: parts, margin and the lowest obstacle index") {
  const gvla::parallel_jaw_gripper g = gvla::parallel_jaw_gripper::panda();
  // A top-down grasp at the origin, 4 cm open: the +x finger's outer face is at x = 0.03 m.
  const auto c = candidate(top_down(0, 0, 0), 0.04);
  const double outer = 0.02 + g.finger_width_m;
  gvla::obstacle_set set;
  // 0: a wall 4 mm beyond the +x finger; 1: a plate 2 cm above the palm's back; 2: a block far away.
  REQUIRE(set.add_box(at(outer + 0.004 + 0.01, 0, 0.03), {0.01, 0.05, 0.03}, "wall"));
  REQUIRE(set.add_box(at(0, 0, g.depth_extent_m() + 0.02 + 0.005), {0.05, 0.05, 0.005}, "plate"));
  REQUIRE(set.add_box(at(1, 1, 1), {0.05, 0.05, 0.05}, "far"));
  auto free0 = gvla::gripper_hits_obstacle(set, g, c, 0.0);
  REQUIRE(free0);
  CHECK_FALSE(free0->has_value());
  auto free3 = gvla::gripper_hits_obstacle(set, g, c, 0.003);
  REQUIRE(free3);
  CHECK_FALSE(free3->has_value());
  // A 5 mm margin reaches the wall (4 mm) with a finger, not yet the plate (2 cm).
  auto m5 = gvla::gripper_hits_obstacle(set, g, c, 0.005);
  REQUIRE(m5);
  REQUIRE(m5->has_value());
  CHECK((*m5)->obstacle == 0);
  CHECK((*m5)->part == gripper_part::finger);
  // A thin plate through the palm only (the fingers end at z = finger_length), then one
  // through the corridor only.
  gvla::obstacle_set plate_only;
  REQUIRE(plate_only.add_box(at(0, 0, g.finger_length_m + 0.5 * g.palm_thickness_m), {0.05, 0.05, 0.001}, "palm"));
  auto palm = gvla::gripper_hits_obstacle(plate_only, g, c);
  REQUIRE(palm);
  REQUIRE(palm->has_value());
  CHECK((*palm)->part == gripper_part::palm);
  gvla::obstacle_set above;
  REQUIRE(above.add_box(at(0, 0, g.finger_length_m + g.palm_thickness_m + 0.5 * g.corridor_length_m),
                        {0.05, 0.05, 0.001}, "wrist"));
  auto wrist = gvla::gripper_hits_obstacle(above, g, c);
  REQUIRE(wrist);
  REQUIRE(wrist->has_value());
  CHECK((*wrist)->part == gripper_part::corridor);
  // Two obstacles overlapping the same finger: the lower index is reported.
  gvla::obstacle_set two;
  REQUIRE(two.add_box(at(1, 1, 1), {0.01, 0.01, 0.01}, "far"));
  REQUIRE(two.add_box(at(0.025, 0, 0.03), {0.002, 0.002, 0.002}, "in the +x finger"));
  REQUIRE(two.add_box(at(0.025, 0, 0.03), {0.003, 0.003, 0.003}, "also there"));
  auto both = gvla::gripper_hits_obstacle(two, g, c);
  REQUIRE(both);
  REQUIRE(both->has_value());
  CHECK((*both)->obstacle == 1);
}

TEST_CASE("gripper_hits_obstacle and fcl_obstacle_check on bad input") {
  const gvla::parallel_jaw_gripper g = gvla::parallel_jaw_gripper::panda();
  gvla::obstacle_set set;
  REQUIRE(set.add_box(at(0, 0, 0.03), {0.1, 0.1, 0.01}, "table"));
  const auto ok = candidate(top_down(0, 0, 0.5), 0.04);
  for (const double m : {-0.001, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    auto r = gvla::gripper_hits_obstacle(set, g, ok, m);
    REQUIRE_FALSE(r);
    CHECK(r.error().code == gvla::collision_errc::invalid_shape);
    CHECK(gvla::fcl_obstacle_check{&set, g, m}(ok));  // an error counts as colliding
  }
  auto bad = ok;
  bad.T_world_grasp.translation().x() = std::numeric_limits<double>::quiet_NaN();
  auto r = gvla::gripper_hits_obstacle(set, g, bad);
  REQUIRE_FALSE(r);
  CHECK(r.error().code == gvla::collision_errc::invalid_pose);
  CHECK(r.error().index == 0);  // the first gripper box
  CHECK(gvla::fcl_obstacle_check{&set, g, 0.0}(bad));
  // No obstacles: nothing collides, whatever the pose.
  CHECK_FALSE(gvla::fcl_obstacle_check{}(bad));
  const gvla::obstacle_set none;
  CHECK_FALSE(gvla::fcl_obstacle_check{&none, g, 0.0}(bad));
  CHECK_FALSE(gvla::fcl_obstacle_check{&set, g, 0.0}(ok));
}

TEST_CASE("grasp_filter<fcl_obstacle_check> rejects candidates whose gripper meets an obstacle") {
  const gvla::parallel_jaw_gripper g = gvla::parallel_jaw_gripper::panda();
  // Two top-down candidates (fingers over world z in [0.02, 0.08]) around two small objects;
  // a shelf board dips 1 mm into the top of the second one's fingers.
  std::vector<gvla::grasp_candidate> cs{candidate(top_down(0.0, 0, 0.02), 0.04),
                                        candidate(top_down(0.3, 0, 0.02), 0.04)};
  std::vector<Eigen::Vector3f> object;
  for (const double x : {0.0, 0.3})
    for (int k = 0; k < 5; ++k) object.emplace_back(float(x + 0.002 * (k - 2)), 0.0f, 0.05f);
  gvla::obstacle_set shelf;
  REQUIRE(shelf.add_box(at(0.3, 0, 0.02 + g.finger_length_m + 0.001), {0.05, 0.05, 0.002}, "shelf"));
  gvla::grasp_filter<gvla::fcl_obstacle_check> f;
  f.obstacle = {&shelf, f.gripper, 0.0};
  auto r = f.filter(std::span<const gvla::grasp_candidate>(cs), object, object);
  REQUIRE(r);
  CHECK(r->reasons == std::vector<gvla::rejection_reason>{gvla::rejection_reason::none, gvla::rejection_reason::obstacle});
  CHECK(r->counts.obstacle == 1);
  CHECK(r->accepted == std::vector<std::uint32_t>{0});
}
