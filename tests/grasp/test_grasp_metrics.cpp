// SPDX-License-Identifier: Apache-2.0
#include "gvla/grasp/grasp_metrics.hpp"

#include "grasp_test_util.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

using namespace gvla;

namespace {

Eigen::Matrix3d random_rotation_m(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return q.toRotationMatrix();
}

/// Oracle: the angle from the trace, acos((tr(Ra^T Rb) - 1) / 2).
double trace_angle(const Eigen::Matrix3d& Ra, const Eigen::Matrix3d& Rb) {
  const double c = std::clamp(((Ra.transpose() * Rb).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c);
}

/// Oracle: inside one of the gripper's boxes (axis-aligned in the grasp frame, open faces).
bool in_some_box(const parallel_jaw_gripper& g, double width, const Eigen::Vector3d& q) {
  for (const gripper_box& b : g.boxes(width)) {
    const Eigen::Vector3d d = (q - b.centre_grasp).cwiseAbs();
    if ((d.array() < b.half_extents_m.array()).all()) return true;
  }
  return false;
}

}  // namespace

TEST_CASE("grasp_metrics: rotation distance against the trace formula, and the jaw symmetry") {
  std::mt19937 rng(7);
  for (int k = 0; k < 200; ++k) {
    const Eigen::Matrix3d Ra = random_rotation_m(rng), Rb = random_rotation_m(rng);
    CHECK(rotation_angle(Ra, Rb) == doctest::Approx(trace_angle(Ra, Rb)).epsilon(1e-6));
    const auto a = test::make_candidate(Ra, Eigen::Vector3d(0.1, 0.2, 0.3), 0.05);
    const auto b = test::make_candidate(Rb, Eigen::Vector3d(0.1, 0.2, 0.4), 0.05);
    const Eigen::Matrix3d flip = Eigen::Vector3d(-1, -1, 1).asDiagonal();
    const auto d = grasp_distance(a, b);
    CHECK(d.translation_m == doctest::Approx(0.1));
    CHECK(d.rotation_rad == doctest::Approx(std::min(trace_angle(Ra, Rb), trace_angle(Ra, Rb * flip))).epsilon(1e-6));
    CHECK(grasp_distance(a, b, false).rotation_rad == doctest::Approx(trace_angle(Ra, Rb)).epsilon(1e-6));
    // The same grasp with its fingers swapped is at distance 0 (symmetric), pi (not).
    const auto swapped = test::make_candidate(Ra * flip, a.tcp_world(), 0.05);
    CHECK(grasp_distance(a, swapped).rotation_rad < 1e-7);
    CHECK(grasp_distance(a, swapped, false).rotation_rad == doctest::Approx(EIGEN_PI));
    CHECK(grasp_distance(a, a).rotation_rad < 1e-7);
  }
  // A known angle: 30 degrees about the approach axis.
  const Eigen::Matrix3d R30 = Eigen::AngleAxisd(EIGEN_PI / 6, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const auto a = test::make_candidate(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 0.05);
  const auto b = test::make_candidate(R30, Eigen::Vector3d(0.003, 0.004, 0.0), 0.05);
  CHECK(grasp_distance(a, b).rotation_rad == doctest::Approx(EIGEN_PI / 6));
  CHECK(grasp_distance(a, b).translation_m == doctest::Approx(0.005));
}

TEST_CASE("grasp_metrics: the nearest ground-truth grasp against a brute-force scan") {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  std::vector<grasp_candidate> truth;
  for (int i = 0; i < 50; ++i)
    truth.push_back(test::make_candidate(random_rotation_m(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)), 0.04));
  CHECK(!nearest_grasp_of(truth[0], std::span<const grasp_candidate>()).has_value());
  for (int k = 0; k < 50; ++k) {
    const auto g = test::make_candidate(random_rotation_m(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)), 0.04);
    const auto n = nearest_grasp_of(g, truth);
    REQUIRE(n.has_value());
    std::size_t best = 0;
    for (std::size_t i = 1; i < truth.size(); ++i)
      if ((truth[i].tcp_world() - g.tcp_world()).norm() < (truth[best].tcp_world() - g.tcp_world()).norm()) best = i;
    CHECK(n->index == best);
    CHECK(n->distance.translation_m == doctest::Approx((truth[best].tcp_world() - g.tcp_world()).norm()));
    CHECK(n->distance.rotation_rad == doctest::Approx(grasp_distance(g, truth[best]).rotation_rad));
  }
  // A member of the set is its own nearest, at distance 0; ties go by rotation.
  const auto self = nearest_grasp_of(truth[17], truth);
  CHECK(self->index == 17);
  CHECK(self->distance.translation_m == 0.0);
  std::vector<grasp_candidate> tie{test::make_candidate(random_rotation_m(rng), Eigen::Vector3d::Zero(), 0.04),
                                   test::make_candidate(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 0.04)};
  const auto g0 = test::make_candidate(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 0.01), 0.04);
  CHECK(nearest_grasp_of(g0, tie)->index == 1);
  // A non-finite reference is skipped.
  std::vector<grasp_candidate> bad{test::make_candidate(Eigen::Matrix3d::Identity(),
                                                        Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()), 0.04),
                                   tie[1]};
  CHECK(nearest_grasp_of(g0, bad)->index == 1);
}

TEST_CASE("grasp_metrics: points inside the gripper against the box oracle") {
  const parallel_jaw_gripper g = test::dyadic_gripper();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.12, 0.12);
  for (int k = 0; k < 20; ++k) {
    const Eigen::Matrix3d R = random_rotation_m(rng);
    const Eigen::Vector3d tcp(u(rng), u(rng), u(rng));
    const double width = 0.03 + 0.002 * k;
    const auto c = test::make_candidate(R, tcp, width);
    std::vector<Eigen::Vector3f> pts;
    std::size_t expected = 0;
    for (int i = 0; i < 3000; ++i) {
      const Eigen::Vector3d q(u(rng) * 0.8, u(rng) * 0.3, u(rng) * 1.2 - 0.06);  // grasp frame, around the hand
      const Eigen::Vector3f p = (R * q + tcp).cast<float>();
      pts.push_back(p);
      // The oracle tests the float point as stored, taken back to the grasp frame.
      expected += in_some_box(g, width, R.transpose() * (p.cast<double>() - tcp)) ? 1 : 0;
    }
    pts.emplace_back(std::numeric_limits<float>::quiet_NaN(), 0.f, 0.f);
    CAPTURE(k);
    CHECK(points_in_gripper(c, g, pts) == expected);
    CHECK(expected > 0);
  }
  // Points between the fingers are not counted.
  const auto c = test::make_candidate(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 0.05);
  const std::vector<Eigen::Vector3f> between{{0.f, 0.f, -0.01f}, {0.01f, 0.f, -0.03f}};
  CHECK(points_in_gripper(c, g, between) == 0);
  const std::vector<Eigen::Vector3f> finger{{0.03f, 0.f, -0.01f}};
  CHECK(points_in_gripper(c, g, finger) == 1);
}

TEST_CASE("grasp_metrics: centroid of the finite points") {
  const std::vector<Eigen::Vector3f> none;
  CHECK(!centroid_of(std::span<const Eigen::Vector3f>(none)).has_value());
  const std::vector<Eigen::Vector3f> pts{{0.f, 0.f, 0.f}, {1.f, 2.f, 3.f}, {std::numeric_limits<float>::infinity(), 0.f, 0.f}};
  const auto c = centroid_of(std::span<const Eigen::Vector3f>(pts));
  REQUIRE(c.has_value());
  CHECK(c->isApprox(Eigen::Vector3d(0.5, 1.0, 1.5)));
  const std::vector<Eigen::Vector3d> dpts{{1, 1, 1}, {3, 3, 3}};
  CHECK(centroid_of(std::span<const Eigen::Vector3d>(dpts))->isApprox(Eigen::Vector3d(2, 2, 2)));
}
