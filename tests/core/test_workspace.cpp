// SPDX-License-Identifier: Apache-2.0
#include "gvla/core/workspace.hpp"

#include <doctest/doctest.h>

#include <ostream>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

using namespace gvla;

TEST_CASE("workspace: to_unit and from_unit both ways") {
  auto ws = workspace::create({-0.5, -0.25, 0.0}, {0.5, 0.75, 0.5});
  REQUIRE(ws);
  CHECK(ws->extent() == Eigen::Vector3d(1.0, 1.0, 0.5));
  CHECK(ws->to_unit({-0.5, -0.25, 0.0}) == Eigen::Vector3d(0, 0, 0));
  CHECK(ws->to_unit({0.5, 0.75, 0.5}) == Eigen::Vector3d(1, 1, 1));
  CHECK(ws->to_unit({0.0, 0.25, 0.25}) == Eigen::Vector3d(0.5, 0.5, 0.5));
  CHECK(ws->from_unit({0.5, 0.5, 0.5}) == Eigen::Vector3d(0.0, 0.25, 0.25));
  CHECK(ws->from_unit({1, 1, 1}) == Eigen::Vector3d(0.5, 0.75, 0.5));
  // Outside the box maps outside [0, 1]: nothing clamps.
  CHECK(ws->to_unit({1.5, -1.25, -0.5}) == Eigen::Vector3d(2.0, -1.0, -1.0));
  CHECK(ws->contains({0.5, 0.75, 0.5}));
  CHECK(ws->contains({-0.5, -0.25, 0.0}));
  CHECK_FALSE(ws->contains({0.5, 0.75, 0.5000001}));
  CHECK(ws->world_distance({0, 0, 0}, {1, 0, 1}) == doctest::Approx(std::sqrt(1.25)).epsilon(1e-15));
  std::mt19937 rng{42};
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng), u(rng));
    CHECK((ws->from_unit(ws->to_unit(p)) - p).cwiseAbs().maxCoeff() < 1e-15);
  }
}

TEST_CASE("workspace: creation errors") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  CHECK(workspace::create({0, 0, 0}, {1, 1, 0}).error().code == core_errc::invalid_argument);  // zero extent
  CHECK(workspace::create({0, 0, 0}, {1, -1, 1}).error().code == core_errc::invalid_argument);
  CHECK(workspace::create({nan, 0, 0}, {1, 1, 1}).error().code == core_errc::invalid_argument);
  CHECK(workspace::create({0, 0, 0}, {1, inf, 1}).error().code == core_errc::invalid_argument);
  CHECK(workspace::create({-1e308, 0, 0}, {1e308, 1, 1}).error().code == core_errc::invalid_argument);  // extent overflows
  // Sides up to max_workspace_side_m; longer is a box in the wrong unit.
  CHECK(workspace::create({0, 0, 0}, {max_workspace_side_m, 1, 1}).has_value());
  CHECK(workspace::create({0, 0, 0}, {1, 1, std::nextafter(max_workspace_side_m, inf)}).error().code ==
        core_errc::invalid_argument);
  CHECK(workspace::create({0, 0, 0}, {1e308, 1e308, 1e308}).error().code == core_errc::invalid_argument);
  CHECK(workspace::bounding(std::vector<Eigen::Vector3d>{{0, 0, 0}, {0, 0, 1e38}}, 0.01).error().code ==
        core_errc::invalid_argument);
}

TEST_CASE("workspace::bounding grows by the margin and skips non-finite points") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<Eigen::Vector3d> pts = {{0, 0, 0}, {1, 2, 3}, {nan, 5, 5}, {0.5, -1, 1}};
  auto ws = workspace::bounding(pts, 0.1);
  REQUIRE(ws);
  CHECK(ws->min() == Eigen::Vector3d(-0.1, -1.1, -0.1));
  CHECK(ws->max() == Eigen::Vector3d(1.1, 2.1, 3.1));
  // A flat set (zero extent in z) still makes a valid box; margin 0 uses 0.5 mm.
  std::vector<Eigen::Vector3f> flat = {{0, 0, 0.2f}, {1, 1, 0.2f}};
  auto f = workspace::bounding(flat, 0.0);
  REQUIRE(f);
  CHECK(f->extent().z() == doctest::Approx(1e-3).epsilon(1e-6));
  CHECK(workspace::bounding(std::vector<Eigen::Vector3d>{}, 0.1).error().code == core_errc::empty_input);
  CHECK(workspace::bounding(std::vector<Eigen::Vector3d>{{nan, 0, 0}}, 0.1).error().code == core_errc::empty_input);
}
