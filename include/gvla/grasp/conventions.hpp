// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Adapters between the common grasp-proposer conventions and gvla's canonical
/// grasp frame (z approach, x closing, y = z × x, origin at the TCP between the
/// fingertips; see `gvla/grasp/grasp.hpp`).
///
/// **GraspNet / graspnetAPI** (`GraspGroup` rows of 17 values):
/// `[score, width, height, depth, R00 R01 R02 R10 R11 R12 R20 R21 R22, tx ty tz, object_id]`,
/// the rotation row-major. Its grasp frame has x = approach, y = closing, z = x × y
/// (height); `t` is the grasp point, and the fingertips reach `depth` further along
/// the approach. Hence, with `R = [a c h]` (columns approach, closing, height):
///   - canonical rotation `R_c = [c h a]` (x_c = closing, y_c = height, z_c = approach;
///     a cyclic permutation, so it stays right-handed),
///   - TCP `= t + depth * a`.
///
/// **Contact-GraspNet and M2T2** (4 × 4 poses): z = approach, x = closing, the same axes
/// as canonical, but the origin is the hand base, `offset` (0.1034 m for the Franka Panda
/// hand) behind the fingertip centre: TCP `= t + offset * z`.
///
/// All conversions are exact inverses of each other up to floating-point rounding.
/// Thread-safe (pure functions).

#include "gvla/core/config.hpp"
#include "gvla/grasp/grasp.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

namespace gvla {

/// @brief Number of values in a GraspNet grasp row.
inline constexpr std::size_t graspnet_row_size = 17;

/// @brief A GraspNet rotation (columns approach, closing, height) to the canonical one
/// (columns closing, height, approach).
template <class D>
[[nodiscard]] Eigen::Matrix3d graspnet_to_canonical_rotation(const Eigen::MatrixBase<D>& R_world_graspnet) {
  Eigen::Matrix3d R;
  R.col(0) = R_world_graspnet.col(1).template cast<double>();
  R.col(1) = R_world_graspnet.col(2).template cast<double>();
  R.col(2) = R_world_graspnet.col(0).template cast<double>();
  return R;
}

/// @brief The inverse of `graspnet_to_canonical_rotation`.
template <class D>
[[nodiscard]] Eigen::Matrix3d canonical_to_graspnet_rotation(const Eigen::MatrixBase<D>& R_world_grasp) {
  Eigen::Matrix3d R;
  R.col(0) = R_world_grasp.col(2).template cast<double>();
  R.col(1) = R_world_grasp.col(0).template cast<double>();
  R.col(2) = R_world_grasp.col(1).template cast<double>();
  return R;
}

/// @brief A GraspNet grasp (rotation, grasp point, depth) to a canonical candidate.
///
/// @param R_world_graspnet rotation with columns (approach, closing, height), world frame
/// @param t_world          GraspNet's grasp point, world frame, metres
/// @param width_m          opening width, metres
/// @param depth_m          how far the fingertips reach beyond `t_world` along the approach, metres
/// @param score            the proposer's score
/// @return the canonical candidate, or `non_finite_pose` / `not_orthonormal` /
///   `negative_width` / `non_finite_score` / `bad_row` (negative or NaN depth).
///   The width is not checked against a gripper here (the filter does that).
/// Example: `auto c = gvla::from_graspnet(R, t, 0.05, 0.02, 0.9);`
template <class DR, class DT>
[[nodiscard]] result<grasp_candidate> from_graspnet(const Eigen::MatrixBase<DR>& R_world_graspnet,
                                                    const Eigen::MatrixBase<DT>& t_world, double width_m,
                                                    double depth_m, double score) {
  if (auto ok = check_rotation(R_world_graspnet); !ok) return forward_error(ok.error());
  const Eigen::Vector3d t = t_world.template cast<double>();
  if (!t.allFinite()) return make_error(grasp_errc::non_finite_pose, "GraspNet translation is not finite");
  if (!(depth_m >= 0.0) || !std::isfinite(depth_m))
    return make_error(grasp_errc::bad_row, "GraspNet depth must be finite and >= 0");
  if (!(width_m >= 0.0) || !std::isfinite(width_m))
    return make_error(grasp_errc::negative_width, "GraspNet width must be finite and >= 0");
  if (!std::isfinite(score)) return make_error(grasp_errc::non_finite_score, "GraspNet score is not finite");
  grasp_candidate c;
  const Eigen::Matrix3d R = graspnet_to_canonical_rotation(R_world_graspnet);
  c.T_world_grasp.linear() = R;
  c.T_world_grasp.translation() = t + depth_m * R.col(2);
  c.width_m = width_m;
  c.score = score;
  return c;
}

/// @brief One GraspNet row of 17 values (float or double) to a canonical candidate.
/// @return as `from_graspnet`, plus `bad_row` when the row does not hold 17 values.
/// The height and object id are not kept (the gripper model carries the finger height).
template <class T>
  requires std::is_floating_point_v<T>
[[nodiscard]] result<grasp_candidate> from_graspnet_row(std::span<const T> row) {
  if (row.size() != graspnet_row_size)
    return make_error(grasp_errc::bad_row,
                      "a GraspNet row has 17 values, got " + std::to_string(row.size()));
  Eigen::Matrix3d R;
  R << row[4], row[5], row[6], row[7], row[8], row[9], row[10], row[11], row[12];
  const Eigen::Vector3d t(row[13], row[14], row[15]);
  return from_graspnet(R, t, static_cast<double>(row[1]), static_cast<double>(row[3]), static_cast<double>(row[0]));
}

/// @brief Rows of a `N x 17` row-major GraspNet array (`GraspGroup.grasp_group_array`)
/// to canonical candidates. A bad row is an error whose `index` is the row.
template <class T>
  requires std::is_floating_point_v<T>
[[nodiscard]] result<std::vector<grasp_candidate>> from_graspnet_array(std::span<const T> values) {
  if (values.size() % graspnet_row_size != 0)
    return make_error(grasp_errc::bad_row, "a GraspNet array holds a multiple of 17 values, got " +
                                               std::to_string(values.size()));
  std::vector<grasp_candidate> out;
  out.reserve(values.size() / graspnet_row_size);
  for (std::size_t i = 0; i * graspnet_row_size < values.size(); ++i) {
    auto c = from_graspnet_row(values.subspan(i * graspnet_row_size, graspnet_row_size));
    if (!c) {
      error e = c.error();
      e.index = i;
      return forward_error(std::move(e));
    }
    out.push_back(*c);
  }
  return out;
}

/// @brief A canonical candidate back to a GraspNet row.
/// @param depth_m  the GraspNet depth to use (the grasp point is `TCP - depth * approach`)
/// @param height_m the finger height to write
/// @param object_id the object id to write (-1 when unknown)
/// @pre `c` is canonical and valid (see `validate_candidate`).
[[nodiscard]] inline std::array<double, graspnet_row_size> to_graspnet_row(const grasp_candidate& c, double depth_m,
                                                                           double height_m,
                                                                           double object_id = -1.0) {
  const Eigen::Matrix3d R = canonical_to_graspnet_rotation(c.T_world_grasp.linear());
  const Eigen::Vector3d t = c.tcp_world() - depth_m * c.approach_world();
  return {c.score,  c.width_m, height_m, depth_m, R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1),
          R(1, 2),  R(2, 0),   R(2, 1),  R(2, 2), t.x(),   t.y(),   t.z(),   object_id};
}

/// @brief A Contact-GraspNet / M2T2 hand pose (4 × 4, world frame) to a canonical candidate.
///
/// @param T_world_hand the hand-base pose: z approach, x closing, origin at the hand base
/// @param width_m      opening width, metres
/// @param score        the proposer's score
/// @param contact_world optional contact point (world, metres)
/// @param tcp_offset_m hand base to TCP along the approach, metres (Panda: 0.1034)
/// @return the canonical candidate (TCP = origin + offset * z), or `non_finite_pose` (also
///   for a last row other than (0,0,0,1)), `not_orthonormal`, `negative_width`,
///   `non_finite_score`, `invalid_settings` (negative or NaN offset).
template <class D>
[[nodiscard]] result<grasp_candidate> from_contact_graspnet(const Eigen::MatrixBase<D>& T_world_hand, double width_m,
                                                            double score,
                                                            std::optional<Eigen::Vector3d> contact_world = {},
                                                            double tcp_offset_m = contact_graspnet_tcp_offset_m) {
  static_assert(D::RowsAtCompileTime == 4 && D::ColsAtCompileTime == 4, "from_contact_graspnet takes a 4x4 pose");
  const Eigen::Matrix4d T = T_world_hand.template cast<double>();
  if (!T.allFinite()) return make_error(grasp_errc::non_finite_pose, "hand pose has a non-finite entry");
  if (T(3, 0) != 0.0 || T(3, 1) != 0.0 || T(3, 2) != 0.0 || T(3, 3) != 1.0)
    return make_error(grasp_errc::non_finite_pose, "hand pose's last row is not (0, 0, 0, 1)");
  if (auto ok = check_rotation(T.topLeftCorner<3, 3>()); !ok) return forward_error(ok.error());
  if (!(tcp_offset_m >= 0.0) || !std::isfinite(tcp_offset_m))
    return make_error(grasp_errc::invalid_settings, "TCP offset must be finite and >= 0");
  if (!(width_m >= 0.0) || !std::isfinite(width_m))
    return make_error(grasp_errc::negative_width, "width must be finite and >= 0");
  if (!std::isfinite(score)) return make_error(grasp_errc::non_finite_score, "score is not finite");
  if (contact_world && !contact_world->allFinite())
    return make_error(grasp_errc::non_finite_pose, "contact point is not finite");
  grasp_candidate c;
  c.T_world_grasp.linear() = T.topLeftCorner<3, 3>();
  c.T_world_grasp.translation() = T.topRightCorner<3, 1>() + tcp_offset_m * T.block<3, 1>(0, 2);
  c.width_m = width_m;
  c.score = score;
  c.contact_world = contact_world;
  return c;
}

/// @brief A canonical candidate back to a Contact-GraspNet / M2T2 hand pose.
/// @pre `c` is canonical and valid.
[[nodiscard]] inline Eigen::Matrix4d to_contact_graspnet(const grasp_candidate& c,
                                                         double tcp_offset_m = contact_graspnet_tcp_offset_m) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = c.T_world_grasp.linear();
  T.topRightCorner<3, 1>() = c.tcp_world() - tcp_offset_m * c.approach_world();
  return T;
}

/// @brief A candidate in a declared convention to the canonical frame.
///
/// `graspnet` uses `c.depth_m`; `contact_graspnet` uses `tcp_offset_m`. The result has
/// `depth_m = 0`. Width, score and contact are kept.
/// @return the errors of `from_graspnet` / `from_contact_graspnet`; the canonical
///   convention is validated the same way (pose, rotation, width sign, score).
[[nodiscard]] GVLA_INLINE result<grasp_candidate> to_canonical(const grasp_candidate& c, grasp_convention convention,
                                                          double tcp_offset_m = contact_graspnet_tcp_offset_m)
#if GVLA_HEADER_BODIES
{
  switch (convention) {
    case grasp_convention::graspnet: {
      if (c.T_world_grasp.matrix().row(3) != Eigen::RowVector4d(0, 0, 0, 1) || !c.T_world_grasp.matrix().allFinite())
        return make_error(grasp_errc::non_finite_pose, "grasp pose is not finite or its last row is not (0,0,0,1)");
      auto out = from_graspnet(c.T_world_grasp.linear(), c.T_world_grasp.translation(), c.width_m, c.depth_m, c.score);
      if (!out) return out;
      if (c.contact_world && !c.contact_world->allFinite())
        return make_error(grasp_errc::non_finite_pose, "contact point is not finite");
      out->contact_world = c.contact_world;
      return out;
    }
    case grasp_convention::contact_graspnet:
      return from_contact_graspnet(c.T_world_grasp.matrix(), c.width_m, c.score, c.contact_world, tcp_offset_m);
    case grasp_convention::canonical: {
      if (auto ok = validate_candidate(c, std::numeric_limits<double>::infinity()); !ok) return forward_error(ok.error());
      grasp_candidate out = c;
      out.depth_m = 0.0;
      return out;
    }
  }
  return make_error(grasp_errc::invalid_settings, "unknown grasp convention");
}
#else
;
#endif

/// @brief `to_canonical` over a list; the first bad candidate is an error whose `index` is its position.
[[nodiscard]] GVLA_INLINE result<std::vector<grasp_candidate>> to_canonical(std::span<const grasp_candidate> cs,
                                                                       grasp_convention convention,
                                                                       double tcp_offset_m =
                                                                           contact_graspnet_tcp_offset_m)
#if GVLA_HEADER_BODIES
{
  std::vector<grasp_candidate> out;
  out.reserve(cs.size());
  for (std::size_t i = 0; i < cs.size(); ++i) {
    auto c = to_canonical(cs[i], convention, tcp_offset_m);
    if (!c) {
      error e = c.error();
      e.index = i;
      return forward_error(std::move(e));
    }
    out.push_back(*c);
  }
  return out;
}
#else
;
#endif

}  // namespace gvla
