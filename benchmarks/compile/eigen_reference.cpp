// SPDX-License-Identifier: Apache-2.0
// C1 reference: a file that includes <Eigen/Geometry> and uses a transform.
#include <Eigen/Geometry>

int main() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.rotate(Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()));
  return (T * Eigen::Vector3d::UnitX()).x() > 0.0 ? 0 : 1;
}
