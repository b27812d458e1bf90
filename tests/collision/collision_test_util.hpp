// SPDX-License-Identifier: Apache-2.0
#pragma once
// Shared helpers of the collision tests.

#include <Eigen/Geometry>

namespace gvla::test {

/// @brief The pose at (x, y, z) turned by `yaw` about world z.
inline Eigen::Isometry3d at(double x, double y, double z, double yaw = 0.0) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T;
}

}  // namespace gvla::test
