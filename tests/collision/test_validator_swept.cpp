// SPDX-License-Identifier: Apache-2.0
// The path validator with a swept (capsule) check against FCL obstacles.
#include "gvla/collision/swept.hpp"
#include "gvla/planning/validator.hpp"

#include <doctest/doctest.h>

using namespace gvla;

TEST_CASE("path validator flags the segment that sweeps through a known obstacle") {
  obstacle_set obstacles;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.0, 0.0, 0.1);
  REQUIRE(obstacles.add_box(T, {0.05, 0.05, 0.1}, "wall").has_value());
  const workspace ws = workspace::create({-0.5, -0.5, 0.0}, {0.5, 0.5, 0.5}).value();
  const std::vector<Eigen::Vector3f> no_points;
  const path_validator<std::vector<Eigen::Vector3f>> v(ws, no_points);
  const swept_checker check{&obstacles, 0.02};
  auto unit = [&](double x, double y, double z) { return path_step::point(ws.to_unit({x, y, z})); };

  // Through the wall at z = 0.1: step 1's segment hits, the detour over it does not.
  const unit_path through{unit(-0.2, 0.0, 0.1), unit(0.2, 0.0, 0.1)};
  const auto a = v.validate(through, check);
  REQUIRE(a.findings.size() == 1);
  CHECK(a.findings[0].code == planning_errc::segment_hits_obstacle);
  CHECK(a.findings[0].step == 1);
  const unit_path over{unit(-0.2, 0.0, 0.1), unit(-0.2, 0.0, 0.35), unit(0.2, 0.0, 0.35), unit(0.2, 0.0, 0.1)};
  CHECK(v.validate(over, check).ok());
  // Grazing: 1 cm above the top face with a 2 cm radius hits, 3 cm above does not.
  const unit_path graze{unit(-0.2, 0.0, 0.21), unit(0.2, 0.0, 0.21)};
  CHECK_FALSE(v.validate(graze, check).ok());
  const unit_path clear{unit(-0.2, 0.0, 0.23), unit(0.2, 0.0, 0.23)};
  CHECK(v.validate(clear, check).ok());
  // A failing checker is a finding with its own code, not a crash.
  auto broken = [](const Eigen::Vector3d&, const Eigen::Vector3d&) -> result<bool> {
    return make_error(core_errc::invalid_argument, "bad radius");
  };
  const auto b = v.validate(through, broken);
  REQUIRE(b.findings.size() == 1);
  CHECK(b.findings[0].code == planning_errc::obstacle_check_failed);
  // A checker with no obstacle set bound fails every segment; it never passes a path unchecked.
  const auto u = v.validate(over, swept_checker{});
  REQUIRE(u.findings.size() == 3);
  for (const auto& f : u.findings) CHECK(f.code == planning_errc::obstacle_check_failed);
}
