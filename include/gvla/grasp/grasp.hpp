// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The grasp area's vocabulary: the canonical grasp frame, `grasp_candidate`,
/// the declared conventions of proposers, candidate validation and `grasp_errc`.
///
/// **Canonical grasp frame** (the one every gvla grasp function speaks unless it says
/// otherwise), right-handed:
///  - **z = approach direction**: the unit vector along which the hand moves towards
///    the object (from the palm towards the fingertips);
///  - **x = closing direction**: from one finger to the other (the fingers close along
///    +-x, symmetric about the origin);
///  - **y = z x x** (the finger "height" axis);
///  - **origin = the TCP**, the point midway between the two fingertips (the fingertip
///    centres lie at `+-(width / 2) * x` from it, the finger pads extend back along -z).
///
/// "Grasp centre" means the TCP. A candidate's pose is `T_world_grasp`: it maps
/// grasp-frame coordinates to the world, so the TCP in the world is
/// `T_world_grasp.translation()` and the approach direction is
/// `T_world_grasp.linear().col(2)`.
///
/// The adapters from the common proposer conventions (GraspNet, Contact-GraspNet /
/// M2T2) are in `gvla/grasp/conventions.hpp`.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <utility>

namespace gvla {

/// @brief Codes of the grasp area.
enum class grasp_errc : std::uint8_t {
  non_finite_pose = 1,   ///< a candidate's pose has a NaN / inf entry
  not_orthonormal,       ///< a candidate's rotation is not orthonormal and right-handed
  negative_width,        ///< a candidate's opening width is negative or NaN
  width_too_large,       ///< a candidate's opening width exceeds the gripper's maximum opening
  non_finite_score,      ///< a candidate's score is NaN / inf
  invalid_gripper,       ///< a gripper dimension is non-finite, negative or zero where it must be > 0
  invalid_settings,      ///< a filter / selection / occlusion setting is outside its domain
  bad_row,               ///< a foreign grasp row (GraspNet 17 values) has the wrong size or bad values
  empty_scene,           ///< the scene cloud has no finite point
  empty_object,          ///< the object has no finite point (no centre, nothing to grasp)
  no_candidates,         ///< the candidate list is empty
  no_feasible_grasp,     ///< every candidate was rejected (the message holds the counts per reason)
  size_mismatch,         ///< per-candidate arrays that must agree in size do not
  convention_mismatch,   ///< candidates that cannot be in the declared convention (e.g. canonical poses declared as GraspNet)
};

[[nodiscard]] constexpr const char* category_name(grasp_errc) noexcept { return "gvla.grasp"; }

[[nodiscard]] constexpr std::string_view describe(grasp_errc e) noexcept {
  switch (e) {
    case grasp_errc::non_finite_pose: return "non-finite grasp pose";
    case grasp_errc::not_orthonormal: return "grasp rotation not orthonormal";
    case grasp_errc::negative_width: return "negative grasp width";
    case grasp_errc::width_too_large: return "grasp width above the maximum opening";
    case grasp_errc::non_finite_score: return "non-finite grasp score";
    case grasp_errc::invalid_gripper: return "invalid gripper model";
    case grasp_errc::invalid_settings: return "invalid settings";
    case grasp_errc::bad_row: return "bad grasp row";
    case grasp_errc::empty_scene: return "empty scene cloud";
    case grasp_errc::empty_object: return "empty object";
    case grasp_errc::no_candidates: return "no grasp candidates";
    case grasp_errc::no_feasible_grasp: return "no feasible grasp";
    case grasp_errc::size_mismatch: return "size mismatch";
    case grasp_errc::convention_mismatch: return "grasp convention mismatch";
  }
  return "unknown grasp error";
}

[[nodiscard]] inline std::error_code make_error_code(grasp_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<grasp_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::grasp_errc> : std::true_type {};

namespace gvla {

/// @brief The pose convention a proposer's candidates are expressed in.
enum class grasp_convention : std::uint8_t {
  /// gvla's canonical frame (see the file doc): z approach, x closing, origin at the TCP.
  canonical,
  /// GraspNet / graspnetAPI: x approach, y closing, z = x × y (height); the origin is the
  /// grasp point, and the fingertips reach `depth_m` further along the approach (+x).
  graspnet,
  /// Contact-GraspNet and M2T2: z approach, x closing; the origin is the hand base,
  /// `contact_graspnet_tcp_offset_m` (0.1034 m, Franka Panda) behind the fingertip centre.
  contact_graspnet,
};

[[nodiscard]] constexpr std::string_view to_string(grasp_convention c) noexcept {
  switch (c) {
    case grasp_convention::canonical: return "canonical";
    case grasp_convention::graspnet: return "graspnet";
    case grasp_convention::contact_graspnet: return "contact_graspnet";
  }
  return "canonical";
}

/// @brief The Franka Panda hand: distance from the hand base (flange side) to the TCP
/// between the fingertips, metres. Contact-GraspNet and M2T2 poses sit at the hand base.
inline constexpr double contact_graspnet_tcp_offset_m = 0.1034;

/// @brief One 6-DoF parallel-jaw grasp.
///
/// What a proposer returns, in the convention it declares (see `grasp_proposer`), and
/// after `to_canonical` (conventions.hpp) what the filter and selection consume.
struct grasp_candidate {
  /// Pose in the world frame. In the canonical convention: z approach, x closing,
  /// origin at the TCP (see the file doc); otherwise as the declared convention says.
  Eigen::Isometry3d T_world_grasp{Eigen::Isometry3d::Identity()};
  double width_m{0.0};  ///< opening width between the finger pads, metres (>= 0)
  double score{0.0};    ///< the proposer's confidence; higher is better; finite
  /// Optional contact point on the object surface (world frame, metres).
  std::optional<Eigen::Vector3d> contact_world{};
  /// GraspNet convention only: how far beyond the origin the fingertips reach along
  /// the approach, metres. Ignored (and set to 0 by `to_canonical`) otherwise.
  double depth_m{0.0};

  /// @brief The TCP (grasp centre) in the world, metres. Canonical convention only.
  [[nodiscard]] Eigen::Vector3d tcp_world() const { return T_world_grasp.translation(); }
  /// @brief The approach direction (unit, world frame). Canonical convention only.
  [[nodiscard]] Eigen::Vector3d approach_world() const { return T_world_grasp.linear().col(2); }
  /// @brief The closing direction (unit, world frame). Canonical convention only.
  [[nodiscard]] Eigen::Vector3d closing_world() const { return T_world_grasp.linear().col(0); }
};

/// @brief Default tolerance of the rotation check: `max |R^T R - I| <= 1e-4`
/// (float32 rotations from networks are orthonormal to ~1e-7).
inline constexpr double rotation_tolerance = 1e-4;

/// @brief Checks a rotation matrix: finite, orthonormal to `tol` and right-handed.
/// @return `grasp_errc::non_finite_pose` or `grasp_errc::not_orthonormal`.
template <class D>
[[nodiscard]] result<void> check_rotation(const Eigen::MatrixBase<D>& R, double tol = rotation_tolerance) {
  static_assert(D::RowsAtCompileTime == 3 && D::ColsAtCompileTime == 3, "check_rotation takes a 3x3 matrix");
  const Eigen::Matrix3d Rd = R.template cast<double>();
  if (!Rd.allFinite()) return make_error(grasp_errc::non_finite_pose, "rotation has a non-finite entry");
  const double err = (Rd.transpose() * Rd - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (!(err <= tol))
    return make_error(grasp_errc::not_orthonormal,
                      "rotation is not orthonormal (max |R^T R - I| = " + std::to_string(err) + ")");
  if (!(Rd.determinant() > 0.0))
    return make_error(grasp_errc::not_orthonormal, "rotation is a reflection (det < 0)");
  return {};
}

/// @brief Checks a candidate against a maximum opening.
///
/// @param c          the candidate (any convention)
/// @param max_opening_m the gripper's maximum opening, metres
/// @param tol        rotation tolerance (see `rotation_tolerance`)
/// @return in this order: `non_finite_pose` (NaN / inf in the pose or the last row not
///   (0,0,0,1)), `not_orthonormal`, `negative_width` (negative or NaN), `width_too_large`
///   (width > max_opening_m), `non_finite_score`; or success.
[[nodiscard]] GVLA_INLINE result<void> validate_candidate(const grasp_candidate& c, double max_opening_m,
                                                     double tol = rotation_tolerance)
#if GVLA_HEADER_BODIES
{
  const Eigen::Matrix4d& T = c.T_world_grasp.matrix();
  if (!T.allFinite()) return make_error(grasp_errc::non_finite_pose, "grasp pose has a non-finite entry");
  if (T(3, 0) != 0.0 || T(3, 1) != 0.0 || T(3, 2) != 0.0 || T(3, 3) != 1.0)
    return make_error(grasp_errc::non_finite_pose, "grasp pose's last row is not (0, 0, 0, 1)");
  if (auto ok = check_rotation(T.topLeftCorner<3, 3>(), tol); !ok) return ok;
  if (!(c.width_m >= 0.0))
    return make_error(grasp_errc::negative_width, "grasp width is negative or NaN: " + std::to_string(c.width_m));
  if (c.width_m > max_opening_m)
    return make_error(grasp_errc::width_too_large, "grasp width " + std::to_string(c.width_m) +
                                                       " m exceeds the maximum opening " +
                                                       std::to_string(max_opening_m) + " m");
  if (!std::isfinite(c.score)) return make_error(grasp_errc::non_finite_score, "grasp score is not finite");
  if (!std::isfinite(c.depth_m)) return make_error(grasp_errc::non_finite_pose, "grasp depth_m is not finite");
  if (c.contact_world && !c.contact_world->allFinite())
    return make_error(grasp_errc::non_finite_pose, "grasp contact point is not finite");
  return {};
}
#else
;
#endif

/// @brief The two fingertip centres (world frame, metres) of a canonical candidate:
/// `TCP -+ (width / 2) * closing`. `first` is on the -x side, `second` on the +x side.
[[nodiscard]] inline std::pair<Eigen::Vector3d, Eigen::Vector3d> fingertips_world(const grasp_candidate& c) {
  const Eigen::Vector3d half = 0.5 * c.width_m * c.closing_world();
  return {c.tcp_world() - half, c.tcp_world() + half};
}

}  // namespace gvla
