// SPDX-License-Identifier: Apache-2.0
#include "gvla/collision/obstacles.hpp"
#include "collision/collision_test_util.hpp"

#include <doctest/doctest.h>

#include <Eigen/Geometry>

#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

namespace {

using gvla::test::at;
using gvla::test::boxes_overlap;

std::optional<std::size_t> hit(const gvla::obstacle_set& s, const Eigen::Isometry3d& T, const Eigen::Vector3d& h) {
  auto r = s.first_hit(gvla::world_box{T, h});
  REQUIRE(r.has_value());
  return *r;
}

// A closed axis-aligned cube mesh of half size `h` centred at the mesh origin (12 triangles).
void cube_mesh(double h, std::vector<Eigen::Vector3d>& v, std::vector<std::array<std::uint32_t, 3>>& t) {
  v.clear();
  for (int i = 0; i < 8; ++i) v.emplace_back((i & 1) ? h : -h, (i & 2) ? h : -h, (i & 4) ? h : -h);
  t = {{0, 1, 3}, {0, 3, 2}, {4, 6, 7}, {4, 7, 5}, {0, 4, 5}, {0, 5, 1},
       {2, 3, 7}, {2, 7, 6}, {0, 2, 6}, {0, 6, 4}, {1, 5, 7}, {1, 7, 3}};
}

}  // namespace

TEST_CASE("collision_errc is a registered error-code enum") {
  const std::error_code ec = gvla::collision_errc::invalid_mesh;
  CHECK(std::string(ec.category().name()) == "gvla.collision");
  CHECK(ec.message() == "invalid mesh");
  CHECK(ec == gvla::collision_errc::invalid_mesh);
  CHECK(ec != gvla::core_errc::invalid_argument);
}

TEST_CASE("box obstacle vs gripper-sized boxes: hand-computed cases") {
  gvla::obstacle_set s;
  REQUIRE(s.add_box(at(0, 0, 0), {0.1, 0.1, 0.1}, "crate").value() == 0);
  CHECK(s.size() == 1);
  CHECK(s.at(0).kind == gvla::obstacle_kind::box);
  CHECK(s.at(0).name == "crate");
  CHECK(s.at(0).aabb_world.min().isApprox(Eigen::Vector3d(-0.1, -0.1, -0.1)));
  const Eigen::Vector3d h(0.05, 0.05, 0.05);
  CHECK(hit(s, at(0.14, 0, 0), h) == std::optional<std::size_t>{0});  // overlaps by 1 cm
  CHECK(hit(s, at(0.16, 0, 0), h) == std::nullopt);                   // 1 cm gap
  CHECK(hit(s, at(0, 0, 0), h) == std::optional<std::size_t>{0});     // fully inside a solid box
  // Rotated 45 degrees about z: its edge reaches 0.05 * sqrt(2) = 0.0707 along x.
  const double reach = 0.1 + 0.05 * std::numbers::sqrt2;
  CHECK(hit(s, at(reach - 0.002, 0, 0, std::numbers::pi / 4), h) == std::optional<std::size_t>{0});
  CHECK(hit(s, at(reach + 0.002, 0, 0, std::numbers::pi / 4), h) == std::nullopt);
  // The same box unrotated at that position is free by 2 cm.
  CHECK(hit(s, at(reach - 0.002, 0, 0), h) == std::nullopt);
  // A thin finger box (1 cm x 1 cm x 6 cm) beside the crate's top edge.
  CHECK(hit(s, at(0.0, 0.106, 0.12), {0.005, 0.005, 0.03}) == std::nullopt);   // y gap 1 mm
  CHECK(hit(s, at(0.0, 0.095, 0.12), {0.005, 0.005, 0.03}) == std::optional<std::size_t>{0});
  CHECK(hit(s, at(0.0, 0.095, 0.135), {0.005, 0.005, 0.03}) == std::nullopt);  // z gap 5 mm
}

TEST_CASE("box vs rotated box agrees with a separating-axis oracle") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int hits = 0, misses = 0;
  for (int trial = 0; trial < 400; ++trial) {
    auto random_box = [&] {
      gvla::world_box b;
      b.T_world_box.linear() = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
      b.T_world_box.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.2;
      b.half_extents = Eigen::Vector3d(0.02 + 0.08 * std::abs(u(rng)), 0.02 + 0.08 * std::abs(u(rng)),
                                       0.02 + 0.08 * std::abs(u(rng)));
      return b;
    };
    const gvla::world_box a = random_box(), b = random_box();
    // Skip near-touching pairs (within 1 mm on the face axes) where the answer is tolerance-bound.
    if (std::abs(gvla::test::box_gap(a, b)) < 1e-3) continue;
    gvla::obstacle_set s;
    REQUIRE(s.add_box(a.T_world_box, a.half_extents).has_value());
    const bool truth = boxes_overlap(a, b);
    (truth ? hits : misses)++;
    CHECK(hit(s, b.T_world_box, b.half_extents).has_value() == truth);
  }
  CHECK(hits > 50);
  CHECK(misses > 50);
}

TEST_CASE("cylinder obstacle vs boxes: hand-computed cases") {
  gvla::obstacle_set s;
  REQUIRE(s.add_cylinder(at(0, 0, 0), 0.05, 0.1, "can").value() == 0);
  CHECK(s.at(0).kind == gvla::obstacle_kind::cylinder);
  const Eigen::Vector3d h(0.02, 0.02, 0.02);
  CHECK(hit(s, at(0.065, 0, 0), h).has_value());   // inner face at 0.045 < r
  CHECK(!hit(s, at(0.075, 0, 0), h).has_value());  // inner face at 0.055 > r
  // Diagonal: the nearest corner is at sqrt(2) * (d / sqrt(2) - 0.02) = d - 0.0283 from the axis.
  const double c = std::numbers::sqrt2 / 2.0;
  CHECK(hit(s, at(0.075 * c, 0.075 * c, 0), h).has_value());    // corner at 0.0467
  CHECK(!hit(s, at(0.082 * c, 0.082 * c, 0), h).has_value());   // corner at 0.0537
  // Above the top cap (z = 0.1).
  CHECK(!hit(s, at(0, 0, 0.125), h).has_value());  // bottom face at 0.105
  CHECK(hit(s, at(0, 0, 0.115), h).has_value());   // bottom face at 0.095
  // A lying cylinder (axis along world x) 1 m away.
  Eigen::Isometry3d T = at(1.0, 0, 0);
  T.linear() = Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  REQUIRE(s.add_cylinder(T, 0.03, 0.2).value() == 1);
  CHECK(hit(s, at(1.18, 0, 0.04), h) == std::optional<std::size_t>{1});  // bottom face 0.02 < r
  CHECK(!hit(s, at(1.18, 0, 0.06), h).has_value());                     // bottom face 0.04 > r
  CHECK(!hit(s, at(1.23, 0, 0), h).has_value());                        // beyond the end cap (x = 1.2)
}

TEST_CASE("mesh obstacle: a cube surface, moved, vs boxes") {
  std::vector<Eigen::Vector3d> v;
  std::vector<std::array<std::uint32_t, 3>> t;
  cube_mesh(0.1, v, t);
  gvla::obstacle_set s;
  REQUIRE(s.add_mesh(at(1.0, 0, 0), v, t, "mesh crate").value() == 0);
  CHECK(s.at(0).kind == gvla::obstacle_kind::mesh);
  const Eigen::Vector3d h(0.05, 0.05, 0.05);
  CHECK(hit(s, at(1.14, 0, 0), h).has_value());   // crosses the +x face
  CHECK(!hit(s, at(1.16, 0, 0), h).has_value());  // 1 cm gap
  CHECK(!hit(s, at(0.14, 0, 0), h).has_value());  // where the cube would be without its pose
  // A surface: a box strictly inside touches no triangle (documented).
  CHECK(!hit(s, at(1.0, 0, 0), {0.02, 0.02, 0.02}).has_value());
  // Rotated by 45 degrees about z: the vertical edge reaches 0.1 * sqrt(2) = 0.1414 along x.
  gvla::obstacle_set r;
  REQUIRE(r.add_mesh(at(0, 0, 0, std::numbers::pi / 4), v, t).has_value());
  CHECK(hit(r, at(0.1414 + 0.05 - 0.003, 0, 0), h).has_value());
  CHECK(!hit(r, at(0.1414 + 0.05 + 0.003, 0, 0), h).has_value());
}

TEST_CASE("several obstacles: the first in insertion order is reported; a span of boxes") {
  gvla::obstacle_set s;
  REQUIRE(s.add_box(at(0, 0, 0), {0.1, 0.1, 0.1}).value() == 0);
  REQUIRE(s.add_cylinder(at(0.25, 0, 0), 0.05, 0.1).value() == 1);
  CHECK(hit(s, at(0.17, 0, 0), {0.05, 0.05, 0.05}) == std::optional<std::size_t>{1});  // only the cylinder
  CHECK(hit(s, at(0.15, 0, 0), {0.07, 0.01, 0.01}) == std::optional<std::size_t>{0});  // both: lowest index
  // Three "gripper" boxes: only the last one touches the cylinder.
  const std::array<gvla::world_box, 3> boxes{{{at(0, 0.5, 0), {0.01, 0.01, 0.01}},
                                                 {at(0, -0.5, 0), {0.01, 0.01, 0.01}},
                                                 {at(0.25, 0, 0.105), {0.01, 0.01, 0.01}}}};
  auto r = s.first_hit(boxes);
  REQUIRE(r.has_value());
  CHECK(*r == std::optional<std::size_t>{1});
  const std::array<gvla::world_box, 2> free_boxes{{{at(0, 0.5, 0), {0.01, 0.01, 0.01}},
                                                      {at(0, -0.5, 0), {0.01, 0.01, 0.01}}}};
  CHECK(s.first_hit(free_boxes).value() == std::nullopt);
  CHECK(s.first_hit(std::span<const gvla::world_box>{}).value() == std::nullopt);
  gvla::obstacle_set none;
  CHECK(none.empty());
  CHECK(none.first_hit(gvla::world_box{at(0, 0, 0), {1, 1, 1}}).value() == std::nullopt);
}

TEST_CASE("FCL results are reset between queries") {
  gvla::obstacle_set s;
  REQUIRE(s.add_box(at(0, 0, 0), {0.1, 0.1, 0.1}).has_value());
  REQUIRE(s.add_box(at(1, 0, 0), {0.1, 0.1, 0.1}).has_value());
  const Eigen::Vector3d h(0.05, 0.05, 0.05);
  // The same query twice gives the same answer.
  CHECK(hit(s, at(0.14, 0, 0), h) == std::optional<std::size_t>{0});
  CHECK(hit(s, at(0.14, 0, 0), h) == std::optional<std::size_t>{0});
  // A colliding query followed by a free one reports free.
  CHECK(!hit(s, at(0.5, 0, 0), h).has_value());
  CHECK(!hit(s, at(0.5, 0, 0), h).has_value());
  // Within one query, a near-miss with obstacle 0 (AABBs overlap, shapes do not) followed by a hit on 1
  // reports 1, and a query that passes 0's broad phase but misses both reports free.
  CHECK(hit(s, at(0.122, 0.122, 0, std::numbers::pi / 4), {0.02, 0.02, 0.02}) == std::nullopt);
  CHECK(hit(s, at(0.86, 0, 0), h) == std::optional<std::size_t>{1});
  CHECK(!hit(s, at(0.122, 0.122, 0, std::numbers::pi / 4), {0.02, 0.02, 0.02}).has_value());
  // Alternating many times.
  for (int i = 0; i < 20; ++i) {
    CHECK(hit(s, at(0.14, 0, 0), h).has_value());
    CHECK(!hit(s, at(0.5, 0, 0), h).has_value());
  }
}

TEST_CASE("copies share geometry and answer the same") {
  gvla::obstacle_set s;
  REQUIRE(s.add_box(at(0, 0, 0), {0.1, 0.1, 0.1}).has_value());
  const gvla::obstacle_set c = s;
  REQUIRE(s.add_box(at(1, 0, 0), {0.1, 0.1, 0.1}).has_value());
  CHECK(c.size() == 1);
  CHECK(hit(c, at(0.14, 0, 0), {0.05, 0.05, 0.05}).has_value());
  CHECK(!hit(c, at(0.86, 0, 0), {0.05, 0.05, 0.05}).has_value());
  CHECK(hit(s, at(0.86, 0, 0), {0.05, 0.05, 0.05}) == std::optional<std::size_t>{1});
}

TEST_CASE("bad obstacles and bad queries are errors with specific codes") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  gvla::obstacle_set s;
  CHECK(s.add_box(at(0, 0, 0), {0.1, 0.0, 0.1}).error().code == gvla::collision_errc::invalid_shape);
  CHECK(s.add_box(at(0, 0, 0), {0.1, -0.1, 0.1}).error().code == gvla::collision_errc::invalid_shape);
  CHECK(s.add_box(at(0, 0, 0), {0.1, nan, 0.1}).error().code == gvla::collision_errc::invalid_shape);
  CHECK(s.add_box(at(0, 0, 0), {0.1, inf, 0.1}).error().code == gvla::collision_errc::invalid_shape);
  CHECK(s.add_box(at(nan, 0, 0), {0.1, 0.1, 0.1}).error().code == gvla::collision_errc::invalid_pose);
  CHECK(s.add_box(at(1e9, 0, 0), {0.1, 0.1, 0.1}).error().code == gvla::collision_errc::invalid_pose);
  Eigen::Isometry3d scaled = at(0, 0, 0);
  scaled.linear() *= 2.0;
  CHECK(s.add_box(scaled, {0.1, 0.1, 0.1}).error().code == gvla::collision_errc::invalid_pose);
  Eigen::Isometry3d mirrored = at(0, 0, 0);
  mirrored.linear()(0, 0) = -1.0;
  CHECK(s.add_cylinder(mirrored, 0.1, 0.1).error().code == gvla::collision_errc::invalid_pose);
  CHECK(s.add_cylinder(at(0, 0, 0), 0.0, 0.1).error().code == gvla::collision_errc::invalid_shape);
  CHECK(s.add_cylinder(at(0, 0, 0), 0.1, nan).error().code == gvla::collision_errc::invalid_shape);

  std::vector<Eigen::Vector3d> v;
  std::vector<std::array<std::uint32_t, 3>> t;
  cube_mesh(0.1, v, t);
  CHECK(s.add_mesh(at(0, 0, 0), v, {}).error().code == gvla::collision_errc::invalid_mesh);
  auto bad_index = t;
  bad_index[5][2] = 8;
  auto e = s.add_mesh(at(0, 0, 0), v, bad_index);
  CHECK(e.error().code == gvla::collision_errc::invalid_mesh);
  CHECK(e.error().index == std::optional<std::size_t>{5});
  auto bad_vertex = v;
  bad_vertex[3].y() = nan;
  e = s.add_mesh(at(0, 0, 0), bad_vertex, t);
  CHECK(e.error().code == gvla::collision_errc::invalid_mesh);
  CHECK(e.error().index == std::optional<std::size_t>{3});
  auto degenerate = t;
  degenerate[7] = {1, 1, 2};
  e = s.add_mesh(at(0, 0, 0), v, degenerate);
  CHECK(e.error().code == gvla::collision_errc::invalid_mesh);
  CHECK(e.error().index == std::optional<std::size_t>{7});
  const std::vector<Eigen::Vector3d> collinear{{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  const std::vector<std::array<std::uint32_t, 3>> one{{0, 1, 2}};
  CHECK(s.add_mesh(at(0, 0, 0), collinear, one).error().code == gvla::collision_errc::invalid_mesh);
  CHECK(s.add_mesh(at(0, 0, nan), v, t).error().code == gvla::collision_errc::invalid_pose);
  CHECK(s.empty());  // nothing was added by the failures

  REQUIRE(s.add_box(at(0, 0, 0), {0.1, 0.1, 0.1}).has_value());
  CHECK(s.first_hit(gvla::world_box{at(nan, 0, 0), {0.1, 0.1, 0.1}}).error().code ==
        gvla::collision_errc::invalid_pose);
  CHECK(s.first_hit(gvla::world_box{at(0, 0, 0), {0.1, 0.0, 0.1}}).error().code ==
        gvla::collision_errc::invalid_shape);
  const std::array<gvla::world_box, 2> boxes{{{at(5, 0, 0), {0.1, 0.1, 0.1}}, {at(0, 0, 0), {nan, 0.1, 0.1}}}};
  auto r = s.first_hit(boxes);
  CHECK(r.error().code == gvla::collision_errc::invalid_shape);
  CHECK(r.error().index == std::optional<std::size_t>{1});
}
