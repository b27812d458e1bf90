// SPDX-License-Identifier: Apache-2.0
#pragma once
// Shared helpers of the collision tests.

#include "gvla/collision/obstacles.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>

namespace gvla::test {

/// @brief The pose at (x, y, z) turned by `yaw` about world z.
inline Eigen::Isometry3d at(double x, double y, double z, double yaw = 0.0) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T;
}

/// @brief Signed separating-axis gap of two oriented boxes over all 15 axes (the 6 face
/// normals and the 9 edge cross products): > 0 separated (a lower bound of the distance),
/// <= 0 overlapping. Exact up to rounding, so an oracle away from |gap| ~ 0.
inline double box_gap(const gvla::world_box& a, const gvla::world_box& b) {
  const Eigen::Matrix3d Ra = a.T_world_box.linear(), Rb = b.T_world_box.linear();
  const Eigen::Vector3d d = b.T_world_box.translation() - a.T_world_box.translation();
  double gap = -std::numeric_limits<double>::infinity();
  const auto axis = [&](const Eigen::Vector3d& n) {
    const double ra = (Ra.transpose() * n).cwiseAbs().dot(a.half_extents);
    const double rb = (Rb.transpose() * n).cwiseAbs().dot(b.half_extents);
    gap = std::max(gap, std::abs(d.dot(n)) - ra - rb);
  };
  for (int i = 0; i < 3; ++i) {
    axis(Ra.col(i));
    axis(Rb.col(i));
    for (int j = 0; j < 3; ++j) {
      const Eigen::Vector3d c = Ra.col(i).cross(Rb.col(j));
      if (c.norm() > 1e-9) axis(c.normalized());
    }
  }
  return gap;
}

/// @brief Whether two oriented boxes overlap (separating-axis oracle).
inline bool boxes_overlap(const gvla::world_box& a, const gvla::world_box& b) { return box_gap(a, b) <= 0.0; }

}  // namespace gvla::test
