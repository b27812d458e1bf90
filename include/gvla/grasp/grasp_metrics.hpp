// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Evaluation metrics of a chosen grasp: its pose distance to a reference grasp
/// (translation of the TCP, rotation angle, parallel-jaw symmetric), the nearest of a set
/// of ground-truth grasps, the points inside the gripper's collision parts, and the
/// centroid of a cloud. `gvla eval` prints them; they are plain functions for any host.
///
/// Conventions: candidates are canonical (grasp/grasp.hpp: z approach, x closing, origin
/// at the TCP), world frame, metres and radians. A parallel-jaw grasp turned by 180 degrees
/// about its approach axis is the same grasp (the fingers swap), so the rotation distance
/// is by default the smaller of the angle to the reference and to the reference turned so.
/// Thread-safety: pure functions.

#include "gvla/grasp/grasp.hpp"
#include "gvla/grasp/gripper.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <optional>
#include <span>

namespace gvla {

/// @brief The distance between two grasp poses.
struct grasp_pose_distance {
  double translation_m{0.0};  ///< |tcp_a - tcp_b|, metres
  double rotation_rad{0.0};   ///< the angle of R_a^T R_b, in [0, pi] (radians)
};

/// @brief The angle of the rotation `R_a^T R_b`, in [0, pi] (via quaternions: exact near 0 and pi).
/// @pre both matrices are rotations (orthonormal, det +1)
[[nodiscard]] inline double rotation_angle(const Eigen::Matrix3d& R_a, const Eigen::Matrix3d& R_b) {
  const Eigen::Quaterniond qa(R_a), qb(R_b);
  return std::min(qa.angularDistance(qb), static_cast<double>(EIGEN_PI));
}

/// @brief The pose distance from `a` to `b` (see the file doc).
/// @param jaw_symmetric take `b` turned by 180 degrees about its approach axis as the same grasp
[[nodiscard]] inline grasp_pose_distance grasp_distance(const grasp_candidate& a, const grasp_candidate& b,
                                                        bool jaw_symmetric = true) {
  grasp_pose_distance d;
  d.translation_m = (a.tcp_world() - b.tcp_world()).norm();
  const Eigen::Matrix3d Ra = a.T_world_grasp.linear();
  const Eigen::Matrix3d Rb = b.T_world_grasp.linear();
  d.rotation_rad = rotation_angle(Ra, Rb);
  if (jaw_symmetric) {
    const Eigen::Matrix3d flip = Eigen::Vector3d(-1.0, -1.0, 1.0).asDiagonal();
    d.rotation_rad = std::min(d.rotation_rad, rotation_angle(Ra, Rb * flip));
  }
  return d;
}

/// @brief The nearest grasp of a set and its distance.
struct nearest_grasp {
  std::size_t index{0};           ///< index in the set
  grasp_pose_distance distance{};
};

/// @brief The grasp of `truth` nearest `g`: least TCP distance, ties by the smaller
/// rotation, then the lower index. Nothing when `truth` is empty.
[[nodiscard]] inline std::optional<nearest_grasp> nearest_grasp_of(const grasp_candidate& g,
                                                                   std::span<const grasp_candidate> truth,
                                                                   bool jaw_symmetric = true) {
  std::optional<nearest_grasp> best;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const grasp_pose_distance d = grasp_distance(g, truth[i], jaw_symmetric);
    if (!(std::isfinite(d.translation_m) && std::isfinite(d.rotation_rad))) continue;
    if (!best || d.translation_m < best->distance.translation_m ||
        (d.translation_m == best->distance.translation_m && d.rotation_rad < best->distance.rotation_rad))
      best = nearest_grasp{i, d};
  }
  return best;
}

/// @brief The points of `points` inside the gripper's collision parts (fingers, palm and
/// corridor: `parallel_jaw_gripper::part_at` is not `none`) for the candidate `c`, by the
/// inside rules of grasp/gripper.hpp. The points between the fingers are not counted.
/// Non-finite points are skipped. For an accepted grasp of the collision filter this is
/// below its `min_points` on the filter's scene; on the full scene it is the visible
/// points the hand would go through.
[[nodiscard]] inline std::size_t points_in_gripper(const grasp_candidate& c, const parallel_jaw_gripper& gripper,
                                                   std::span<const Eigen::Vector3f> points) {
  const Eigen::Matrix3d Rt = c.T_world_grasp.linear().transpose();
  const Eigen::Vector3d t = c.T_world_grasp.translation();
  std::size_t n = 0;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    const Eigen::Vector3d q = Rt * (p.cast<double>() - t);
    n += gripper.part_at(q, c.width_m) != gripper_part::none ? 1 : 0;
  }
  return n;
}

/// @brief The centroid of the finite points of `points`, or nothing when there is none.
template <class Scalar>
[[nodiscard]] std::optional<Eigen::Vector3d> centroid_of(std::span<const Eigen::Matrix<Scalar, 3, 1>> points) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    sum += p.template cast<double>();
    ++n;
  }
  if (n == 0) return std::nullopt;
  return sum / static_cast<double>(n);
}

}  // namespace gvla
