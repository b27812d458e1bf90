// SPDX-License-Identifier: Apache-2.0
#include "gvla/grasp/conventions.hpp"
#include "gvla/grasp/gripper.hpp"

#include <doctest/doctest.h>

#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

using namespace gvla;

namespace {

void check_vec(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double tol = 1e-12) {
  INFO("got (" << a.x() << ", " << a.y() << ", " << a.z() << ") want (" << b.x() << ", " << b.y() << ", " << b.z()
               << ")");
  CHECK((a - b).cwiseAbs().maxCoeff() <= tol);
}

// GraspNet row: score, width, height, depth, R row-major, t, object id.
std::array<double, 17> row_of(double score, double width, double height, double depth, const Eigen::Matrix3d& R,
                              const Eigen::Vector3d& t, double id) {
  return {score,   width,   height,  depth,   R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1),
          R(1, 2), R(2, 0), R(2, 1), R(2, 2), t.x(),   t.y(),   t.z(),   id};
}

}  // namespace

TEST_CASE("GraspNet identity rotation: TCP depth along world x, fingertips along world y") {
  // GraspNet frame = world: approach +x, closing +y, height +z.
  const auto row = row_of(0.7, 0.06, 0.02, 0.02, Eigen::Matrix3d::Identity(), {0.1, 0.2, 0.3}, 4);
  auto c = from_graspnet_row(std::span<const double>(row));
  REQUIRE(c);
  check_vec(c->tcp_world(), {0.12, 0.2, 0.3});
  check_vec(c->approach_world(), {1, 0, 0});
  check_vec(c->closing_world(), {0, 1, 0});
  check_vec(c->T_world_grasp.linear().col(1), {0, 0, 1});  // y = z x x = height
  CHECK(c->T_world_grasp.linear().determinant() == doctest::Approx(1.0));
  const auto [f0, f1] = fingertips_world(*c);
  check_vec(f0, {0.12, 0.17, 0.3});
  check_vec(f1, {0.12, 0.23, 0.3});
  CHECK(c->width_m == 0.06);
  CHECK(c->score == 0.7);
  CHECK(c->depth_m == 0.0);
}

TEST_CASE("GraspNet top-down grasp from a float row: hand-computed fingertips and back-conversion") {
  // approach = -z world, closing = +x world, height = approach x closing = -y world.
  Eigen::Matrix3d R;
  R.col(0) = Eigen::Vector3d(0, 0, -1);
  R.col(1) = Eigen::Vector3d(1, 0, 0);
  R.col(2) = Eigen::Vector3d(0, -1, 0);
  const auto rowd = row_of(0.5, 0.04, 0.02, 0.03, R, {0.5, 0.0, 0.2}, 1);
  std::array<float, 17> rowf{};
  for (std::size_t i = 0; i < 17; ++i) rowf[i] = static_cast<float>(rowd[i]);
  auto c = from_graspnet_row(std::span<const float>(rowf));
  REQUIRE(c);
  check_vec(c->tcp_world(), {0.5, 0.0, 0.17}, 1e-7);
  const auto [f0, f1] = fingertips_world(*c);
  check_vec(f0, {0.48, 0.0, 0.17}, 1e-7);
  check_vec(f1, {0.52, 0.0, 0.17}, 1e-7);
  check_vec(c->approach_world(), {0, 0, -1});

  auto cd = from_graspnet_row(std::span<const double>(rowd));
  REQUIRE(cd);
  const auto back = to_graspnet_row(*cd, 0.03, 0.02, 1);
  for (std::size_t i = 0; i < 17; ++i) CHECK(back[i] == doctest::Approx(rowd[i]).epsilon(1e-12));
}

TEST_CASE("GraspNet random rows round-trip") {
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 200; ++k) {
    const Eigen::Matrix3d R = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
    const Eigen::Vector3d t(u(rng), u(rng), u(rng));
    const double depth = 0.01 + 0.03 * (u(rng) + 1.0) / 2.0;
    const auto row = row_of(0.3, 0.05, 0.02, depth, R, t, 2);
    auto c = from_graspnet_row(std::span<const double>(row));
    REQUIRE(c);
    // Fingertip oracle in GraspNet's own terms: t + depth * approach -+ w/2 * closing.
    const auto [f0, f1] = fingertips_world(*c);
    check_vec(f0, t + depth * R.col(0) - 0.025 * R.col(1), 1e-12);
    check_vec(f1, t + depth * R.col(0) + 0.025 * R.col(1), 1e-12);
    const auto back = to_graspnet_row(*c, depth, 0.02, 2);
    for (std::size_t i = 0; i < 17; ++i) CHECK(back[i] == doctest::Approx(row[i]).epsilon(1e-12));
  }
}

TEST_CASE("GraspNet arrays and bad rows") {
  std::vector<double> arr;
  const auto good = row_of(0.5, 0.04, 0.02, 0.02, Eigen::Matrix3d::Identity(), {0, 0, 0}, 0);
  arr.insert(arr.end(), good.begin(), good.end());
  auto bad = good;
  bad[5] = std::numeric_limits<double>::quiet_NaN();
  arr.insert(arr.end(), bad.begin(), bad.end());
  auto all = from_graspnet_array(std::span<const double>(arr));
  REQUIRE(!all);
  CHECK(all.error().code == grasp_errc::non_finite_pose);
  CHECK(all.error().index == std::optional<std::size_t>(1));
  auto one = from_graspnet_array(std::span<const double>(arr.data(), 17));
  REQUIRE(one);
  CHECK(one->size() == 1);
  CHECK(from_graspnet_array(std::span<const double>(arr.data(), 20)).error().code == grasp_errc::bad_row);
  CHECK(from_graspnet_row(std::span<const double>(arr.data(), 16)).error().code == grasp_errc::bad_row);

  auto scaled = good;
  scaled[4] = 1.1;  // R00: not orthonormal
  CHECK(from_graspnet_row(std::span<const double>(scaled)).error().code == grasp_errc::not_orthonormal);
  auto reflected = good;
  reflected[12] = -1.0;  // R22 = -1: det = -1
  CHECK(from_graspnet_row(std::span<const double>(reflected)).error().code == grasp_errc::not_orthonormal);
  auto negw = good;
  negw[1] = -0.01;
  CHECK(from_graspnet_row(std::span<const double>(negw)).error().code == grasp_errc::negative_width);
  auto nanw = good;
  nanw[1] = std::numeric_limits<double>::quiet_NaN();
  CHECK(from_graspnet_row(std::span<const double>(nanw)).error().code == grasp_errc::negative_width);
  auto negd = good;
  negd[3] = -0.01;
  CHECK(from_graspnet_row(std::span<const double>(negd)).error().code == grasp_errc::bad_row);
  auto nans = good;
  nans[0] = std::numeric_limits<double>::infinity();
  CHECK(from_graspnet_row(std::span<const double>(nans)).error().code == grasp_errc::non_finite_score);
  auto nant = good;
  nant[14] = std::numeric_limits<double>::quiet_NaN();
  CHECK(from_graspnet_row(std::span<const double>(nant)).error().code == grasp_errc::non_finite_pose);
}

TEST_CASE("Contact-GraspNet / M2T2 hand pose: TCP 0.1034 m ahead of the hand base") {
  // Top-down: x closing = +x world, z approach = -z world, y = z x x = -y world.
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 1>(0, 0) = Eigen::Vector3d(1, 0, 0);
  T.block<3, 1>(0, 1) = Eigen::Vector3d(0, -1, 0);
  T.block<3, 1>(0, 2) = Eigen::Vector3d(0, 0, -1);
  T.block<3, 1>(0, 3) = Eigen::Vector3d(0.3, 0.1, 0.4);
  auto c = from_contact_graspnet(T, 0.08, 0.9, Eigen::Vector3d(0.26, 0.1, 0.29));
  REQUIRE(c);
  check_vec(c->tcp_world(), {0.3, 0.1, 0.4 - 0.1034});
  const auto [f0, f1] = fingertips_world(*c);
  check_vec(f0, {0.26, 0.1, 0.2966});
  check_vec(f1, {0.34, 0.1, 0.2966});
  REQUIRE(c->contact_world);
  check_vec(*c->contact_world, {0.26, 0.1, 0.29});
  const Eigen::Matrix4d back = to_contact_graspnet(*c);
  CHECK((back - T).cwiseAbs().maxCoeff() < 1e-15);
  // The gripper's hand-base pose is the same transform.
  CHECK((parallel_jaw_gripper{}.T_world_hand(*c).matrix() - T).cwiseAbs().maxCoeff() < 1e-15);

  // A custom offset.
  auto c2 = from_contact_graspnet(T, 0.04, 0.1, std::nullopt, 0.05);
  REQUIRE(c2);
  check_vec(c2->tcp_world(), {0.3, 0.1, 0.35});
}

TEST_CASE("Contact-GraspNet bad poses") {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  CHECK(from_contact_graspnet(T, 0.04, 0.5));
  Eigen::Matrix4d nan = T;
  nan(0, 3) = std::numeric_limits<double>::quiet_NaN();
  CHECK(from_contact_graspnet(nan, 0.04, 0.5).error().code == grasp_errc::non_finite_pose);
  Eigen::Matrix4d last = T;
  last(3, 0) = 1.0;
  CHECK(from_contact_graspnet(last, 0.04, 0.5).error().code == grasp_errc::non_finite_pose);
  Eigen::Matrix4d skew = T;
  skew(0, 1) = 0.2;
  CHECK(from_contact_graspnet(skew, 0.04, 0.5).error().code == grasp_errc::not_orthonormal);
  CHECK(from_contact_graspnet(T, -0.001, 0.5).error().code == grasp_errc::negative_width);
  CHECK(from_contact_graspnet(T, 0.04, std::nan("")).error().code == grasp_errc::non_finite_score);
  CHECK(from_contact_graspnet(T, 0.04, 0.5, std::nullopt, -1.0).error().code == grasp_errc::invalid_settings);
  CHECK(from_contact_graspnet(T, 0.04, 0.5, Eigen::Vector3d(std::nan(""), 0, 0)).error().code ==
        grasp_errc::non_finite_pose);
}

TEST_CASE("to_canonical dispatches on the declared convention") {
  grasp_candidate g;  // GraspNet convention: identity, depth 0.02
  g.T_world_grasp.translation() = Eigen::Vector3d(1, 2, 3);
  g.width_m = 0.05;
  g.score = 0.4;
  g.depth_m = 0.02;
  auto a = to_canonical(g, grasp_convention::graspnet);
  REQUIRE(a);
  check_vec(a->tcp_world(), {1.02, 2, 3});
  check_vec(a->approach_world(), {1, 0, 0});
  CHECK(a->depth_m == 0.0);

  auto b = to_canonical(g, grasp_convention::contact_graspnet);
  REQUIRE(b);
  check_vec(b->tcp_world(), {1, 2, 3.1034});

  auto c = to_canonical(g, grasp_convention::canonical);
  REQUIRE(c);
  check_vec(c->tcp_world(), {1, 2, 3});
  CHECK(c->depth_m == 0.0);

  std::vector<grasp_candidate> list{g, g};
  list[1].T_world_grasp.linear()(0, 0) = 2.0;
  auto l = to_canonical(std::span<const grasp_candidate>(list), grasp_convention::canonical);
  REQUIRE(!l);
  CHECK(l.error().code == grasp_errc::not_orthonormal);
  CHECK(l.error().index == std::optional<std::size_t>(1));
  auto l1 = to_canonical(std::span<const grasp_candidate>(list.data(), 1), grasp_convention::graspnet);
  REQUIRE(l1);
  CHECK(l1->size() == 1);
}

TEST_CASE("validate_candidate: every bad field has its code") {
  grasp_candidate c;
  c.width_m = 0.04;
  CHECK(validate_candidate(c, 0.08));
  c.width_m = 0.08;
  CHECK(validate_candidate(c, 0.08));  // the maximum itself is allowed
  c.width_m = 0.0800001;
  CHECK(validate_candidate(c, 0.08).error().code == grasp_errc::width_too_large);
  c.width_m = -0.001;
  CHECK(validate_candidate(c, 0.08).error().code == grasp_errc::negative_width);
  c.width_m = std::nan("");
  CHECK(validate_candidate(c, 0.08).error().code == grasp_errc::negative_width);
  c.width_m = 0.04;
  c.score = std::nan("");
  CHECK(validate_candidate(c, 0.08).error().code == grasp_errc::non_finite_score);
  c.score = 0.0;
  c.T_world_grasp.translation().x() = std::numeric_limits<double>::infinity();
  CHECK(validate_candidate(c, 0.08).error().code == grasp_errc::non_finite_pose);
  c.T_world_grasp.translation().x() = 0.0;
  c.T_world_grasp.matrix()(3, 2) = 0.5;
  CHECK(validate_candidate(c, 0.08).error().code == grasp_errc::non_finite_pose);
  c.T_world_grasp.matrix()(3, 2) = 0.0;
  c.T_world_grasp.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix() * 1.001;
  CHECK(validate_candidate(c, 0.08).error().code == grasp_errc::not_orthonormal);
  c.T_world_grasp.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix();
  CHECK(validate_candidate(c, 0.08));
  c.contact_world = Eigen::Vector3d(0, std::nan(""), 0);
  CHECK(validate_candidate(c, 0.08).error().code == grasp_errc::non_finite_pose);
  const error e = validate_candidate(c, 0.08).error();
  CHECK(std::string(e.code.category().name()) == "gvla.grasp");
  CHECK(e.code.message() == "non-finite grasp pose");
}
