// SPDX-License-Identifier: Apache-2.0
#include "gvla/collision/swept.hpp"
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

std::optional<std::size_t> capsule(const gvla::obstacle_set& s, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                   double r) {
  auto h = s.first_capsule_hit(a, b, r);
  REQUIRE(h.has_value());
  return *h;
}

// Exact distance from a segment to an axis-aligned box centred at the origin: the point-box
// distance is convex along the segment, so a ternary search converges to the minimum.
double segment_box_distance(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& h) {
  auto f = [&](double t) { return ((a + t * (b - a)).cwiseAbs() - h).cwiseMax(0.0).norm(); };
  double lo = 0.0, hi = 1.0;
  for (int i = 0; i < 200; ++i) {
    const double m1 = lo + (hi - lo) / 3.0, m2 = hi - (hi - lo) / 3.0;
    if (f(m1) < f(m2))
      hi = m2;
    else
      lo = m1;
  }
  return std::min({f(0.5 * (lo + hi)), f(0.0), f(1.0)});
}

}  // namespace

TEST_CASE("capsule vs box: hit, miss, grazing, end caps") {
  gvla::obstacle_set s;
  REQUIRE(s.add_box(at(0, 0, 0), {0.1, 0.1, 0.1}).has_value());
  const Eigen::Vector3d a(-1, 0.15, 0), b(1, 0.15, 0);  // passes 5 cm above the +y face
  CHECK(capsule(s, a, b, 0.06).has_value());
  CHECK(!capsule(s, a, b, 0.04).has_value());
  // Grazing: 0.1 mm either side of touching.
  CHECK(capsule(s, a, b, 0.0501).has_value());
  CHECK(!capsule(s, a, b, 0.0499).has_value());
  // The segment stops short: only its rounded end can reach the -x face.
  CHECK(!capsule(s, {-1, 0, 0}, {-0.16, 0, 0}, 0.05).has_value());  // 6 cm from the face
  CHECK(capsule(s, {-1, 0, 0}, {-0.14, 0, 0}, 0.05).has_value());   // 4 cm from the face
  // Diagonal past a vertical edge at (0.1, 0.1): distance a * sqrt(2) for an offset a.
  const double off = 0.03;  // distance 0.0424
  CHECK(capsule(s, {0.1 + off, 0.1 + off, -1}, {0.1 + off, 0.1 + off, 1}, 0.045).has_value());
  CHECK(!capsule(s, {0.1 + off, 0.1 + off, -1}, {0.1 + off, 0.1 + off, 1}, 0.040).has_value());
  // Straight through the box.
  CHECK(capsule(s, {-1, 0, 0}, {1, 0, 0}, 0.01).has_value());
  // Reversed end points give the same answers.
  CHECK(capsule(s, b, a, 0.06).has_value());
  CHECK(!capsule(s, b, a, 0.04).has_value());
}

TEST_CASE("zero-length segment is a sphere") {
  gvla::obstacle_set s;
  REQUIRE(s.add_box(at(0, 0, 0), {0.1, 0.1, 0.1}).has_value());
  CHECK(capsule(s, {0.13, 0, 0}, {0.13, 0, 0}, 0.05).has_value());
  CHECK(!capsule(s, {0.16, 0, 0}, {0.16, 0, 0}, 0.05).has_value());
  // Near the corner (0.1, 0.1, 0.1): distance sqrt(3) * 0.03 = 0.052.
  CHECK(!capsule(s, {0.13, 0.13, 0.13}, {0.13, 0.13, 0.13}, 0.05).has_value());
  CHECK(capsule(s, {0.13, 0.13, 0.13}, {0.13, 0.13, 0.13}, 0.054).has_value());
}

TEST_CASE("capsule vs cylinder and mesh") {
  gvla::obstacle_set s;
  REQUIRE(s.add_cylinder(at(0, 0, 0), 0.05, 0.1).has_value());
  CHECK(capsule(s, {-1, 0.09, 0}, {1, 0.09, 0}, 0.045).has_value());    // axis gap 0.04
  CHECK(!capsule(s, {-1, 0.09, 0}, {1, 0.09, 0}, 0.035).has_value());
  CHECK(!capsule(s, {0, 0, 0.2}, {0, 0, 0.5}, 0.09).has_value());       // above the cap by 0.1
  CHECK(capsule(s, {0, 0, 0.18}, {0, 0, 0.5}, 0.09).has_value());       // 0.08 above the cap

  gvla::obstacle_set m;
  const std::vector<Eigen::Vector3d> v{{-0.2, -0.2, 0}, {0.2, -0.2, 0}, {0.2, 0.2, 0}, {-0.2, 0.2, 0}};
  const std::vector<std::array<std::uint32_t, 3>> t{{0, 1, 2}, {0, 2, 3}};  // a 40 cm square at z = 0
  REQUIRE(m.add_mesh(at(0, 0, 0.5), v, t, "plate").has_value());
  CHECK(!capsule(m, {-0.1, 0, 0.6}, {0.1, 0, 0.6}, 0.05).has_value());  // 10 cm above
  CHECK(capsule(m, {-0.1, 0, 0.54}, {0.1, 0, 0.54}, 0.05).has_value());  // 4 cm above
  CHECK(capsule(m, {0, 0, 0.4}, {0, 0, 0.6}, 0.01).has_value());         // pierces it
  CHECK(!capsule(m, {0.3, 0, 0.4}, {0.3, 0, 0.6}, 0.05).has_value());    // beside it
}

TEST_CASE("capsule vs box agrees with an exact segment-distance oracle") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int hits = 0, misses = 0;
  for (int trial = 0; trial < 1000; ++trial) {
    const Eigen::Vector3d h(0.05 + 0.1 * std::abs(u(rng)), 0.05 + 0.1 * std::abs(u(rng)),
                            0.05 + 0.1 * std::abs(u(rng)));
    const Eigen::Vector3d a = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.4;
    const Eigen::Vector3d b = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 0.4;
    const double r = 0.01 + 0.05 * std::abs(u(rng));
    const double d = segment_box_distance(a, b, h);
    if (std::abs(d - r) < 1e-4) continue;
    gvla::obstacle_set s;
    REQUIRE(s.add_box(at(0, 0, 0), h).has_value());
    const bool truth = d < r;
    (truth ? hits : misses)++;
    CHECK(capsule(s, a, b, r).has_value() == truth);
  }
  CHECK(hits > 100);
  CHECK(misses > 100);
}

TEST_CASE("check_path reports every colliding segment; swept_checker; results reset") {
  gvla::obstacle_set s;
  REQUIRE(s.add_box(at(0.5, 0, 0.1), {0.05, 0.05, 0.1}, "block").has_value());
  REQUIRE(s.add_box(at(1.0, 0, 0.1), {0.05, 0.05, 0.1}, "block 2").has_value());
  // Over the first block with 10 cm clearance, down into the second, then out of it.
  const std::vector<Eigen::Vector3d> path{{0, 0, 0.3}, {0.6, 0, 0.3}, {1.0, 0, 0.1}, {1.0, 0.5, 0.1}};
  auto c = gvla::check_path(s, path, 0.04);
  REQUIRE(c.has_value());
  CHECK(c->segments_checked == 3);
  REQUIRE(c->hits.size() == 2);
  CHECK(c->hits[0] == gvla::segment_hit{1, 1});
  CHECK(c->hits[1] == gvla::segment_hit{2, 1});
  CHECK(!c->collision_free());
  // A larger radius also clips the first block (segment 0 passes 10 cm above it).
  auto wide = gvla::check_path(s, path, 0.12);
  REQUIRE(wide.has_value());
  REQUIRE(wide->hits.size() == 3);
  CHECK(wide->hits[0] == gvla::segment_hit{0, 0});
  // A free path, checked twice, right after a colliding one.
  const std::vector<Eigen::Vector3d> high{{0, 0, 0.5}, {1.2, 0, 0.5}};
  for (int i = 0; i < 2; ++i) {
    auto f = gvla::check_path(s, high, 0.04);
    REQUIRE(f.has_value());
    CHECK(f->collision_free());
    CHECK(f->segments_checked == 1);
  }
  // One waypoint: a sphere.
  const std::vector<Eigen::Vector3d> one{{0.5, 0, 0.23}};  // 3 cm above block 1
  CHECK(gvla::check_path(s, one, 0.04).value().hits.size() == 1);
  CHECK(gvla::check_path(s, one, 0.04).value().hits.front() == gvla::segment_hit{0, 0});
  // Repeated waypoints are zero-length segments, not errors.
  const std::vector<Eigen::Vector3d> repeated{{0, 0, 0.5}, {0, 0, 0.5}, {0.2, 0, 0.5}};
  CHECK(gvla::check_path(s, repeated, 0.04).value().collision_free());

  const gvla::swept_checker checker{&s, 0.04};
  CHECK(checker({0.6, 0, 0.3}, {1.0, 0, 0.1}).value() == false);
  CHECK(checker({0, 0, 0.5}, {1.2, 0, 0.5}).value() == true);
  CHECK(checker({0.6, 0, 0.3}, {1.0, 0, 0.1}).value() == false);
  const gvla::swept_checker unbound{};
  const auto u = unbound({0, 0, 0}, {1, 0, 0});
  REQUIRE_FALSE(u.has_value());
  CHECK(u.error().code == gvla::collision_errc::invalid_query);
}

TEST_CASE("bad swept queries are errors with specific codes") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  gvla::obstacle_set s;
  REQUIRE(s.add_box(at(0, 0, 0), {0.1, 0.1, 0.1}).has_value());
  CHECK(s.first_capsule_hit({nan, 0, 0}, {1, 0, 0}, 0.1).error().code == gvla::collision_errc::invalid_query);
  CHECK(s.first_capsule_hit({0, 0, 0}, {1, 0, std::numeric_limits<double>::infinity()}, 0.1).error().code ==
        gvla::collision_errc::invalid_query);
  CHECK(s.first_capsule_hit({0, 0, 0}, {1, 0, 0}, 0.0).error().code == gvla::collision_errc::invalid_shape);
  CHECK(s.first_capsule_hit({0, 0, 0}, {1, 0, 0}, -0.1).error().code == gvla::collision_errc::invalid_shape);
  CHECK(s.first_capsule_hit({0, 0, 0}, {1, 0, 0}, nan).error().code == gvla::collision_errc::invalid_shape);
  CHECK(gvla::check_path(s, std::span<const Eigen::Vector3d>{}, 0.1).error().code ==
        gvla::collision_errc::invalid_query);
  const std::vector<Eigen::Vector3d> bad{{0, 0, 1}, {1, 0, 1}, {nan, 0, 1}};
  auto e = gvla::check_path(s, bad, 0.1);
  CHECK(e.error().code == gvla::collision_errc::invalid_query);
  CHECK(e.error().index == std::optional<std::size_t>{2});
  const std::vector<Eigen::Vector3d> ok{{0, 0, 1}, {1, 0, 1}};
  CHECK(gvla::check_path(s, ok, 0.0).error().code == gvla::collision_errc::invalid_shape);
  const gvla::swept_checker checker{&s, nan};
  CHECK(checker({0, 0, 0}, {1, 0, 0}).error().code == gvla::collision_errc::invalid_shape);
}
