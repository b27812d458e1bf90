// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The grasp area's plug-in concepts: `grasp_proposer` (M2T2, GraspNet,
/// Contact-GraspNet, or the reference antipodal proposer) with `grasp_query`, what a
/// proposer is given; and `grasp_obstacle_check`, the collision filter's extra
/// per-candidate check (e.g. FCL boxes against known obstacles), with its null model.

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/grasp/grasp.hpp"

#include <Eigen/Core>

#include <concepts>
#include <cstdint>
#include <span>
#include <string_view>
#include <type_traits>
#include <variant>
#include <vector>

namespace gvla {

/// @brief What a grasp proposer is given. **Does not own** anything it points at: the
/// caller keeps the clouds, points and depth pixels alive while `propose` runs.
///
/// Frames: every point is in the **world** frame, metres; `cam.T_world_camera` maps
/// camera (optical-frame) coordinates to the world.
struct grasp_query {
  /// The target object's cloud: the scene back-projected and cropped to the object's 3D
  /// range (world frame).
  std::span<const Eigen::Vector3f> object_cloud_world{};
  /// The whole scene cloud (world frame), for proposers that reason about clutter.
  std::span<const Eigen::Vector3f> scene_cloud_world{};
  /// The object's lifted 3D points from perception (world frame).
  std::span<const Eigen::Vector3d> object_points_world{};
  /// The object's centre: the centroid of its valid 3D points (see `object_centre`).
  Eigen::Vector3d object_centre_world{Eigen::Vector3d::Zero()};
  /// Intrinsics and camera pose of the capture.
  camera cam{};
  /// Optionally the depth image the clouds came from (float metres or uint16 with a scale).
  std::variant<std::monostate, depth_view<float>, depth_view<std::uint16_t>> depth{};
  /// The target as perception marked it, for proposers that take it (Contact-GraspNet's
  /// segmentation map, M2T2's object mask, GraspNet-baseline's object points):
  /// its label, its mask over the depth image (empty when the target came from points
  /// only), and the pixel indices (`y * width + x`) of `object_cloud_world`'s points
  /// (empty when the cloud is a crop rather than a mask cloud).
  std::string_view target_label{};
  image_view<std::uint8_t> target_mask{};
  std::span<const std::uint32_t> target_pixels{};

  [[nodiscard]] bool has_depth() const noexcept { return !std::holds_alternative<std::monostate>(depth); }
};

/// @brief A 6-DoF grasp proposer.
///
/// Requirements, for `const P& p` and `const grasp_query& q`:
///  1. `P::convention` is a constant expression convertible to `grasp_convention`: the
///     convention every candidate's pose is expressed in (`canonical`, `graspnet` with
///     `depth_m` filled, or `contact_graspnet`). The pipeline converts with `to_canonical`.
///  2. `p.propose(q)` returns `result<std::vector<grasp_candidate>>` (convertible).
///  3. Candidates are in the world frame (metres); `width_m` is the opening between the
///     finger pads; `score` is finite, higher is better; `contact_world`, when set, is a
///     point on the object's surface.
///  4. A proposer that finds nothing returns an empty vector (the selection turns that into
///     `grasp_errc::no_candidates`); a model / transport failure is an error, never an
///     exception.
///  5. Candidates may collide: the collision filter is the library's job, not the model's.
///
/// Semantics the syntax cannot state: `propose` is const and does not keep references
/// into `q` after returning. It is callable from one thread at a time unless the
/// proposer documents more (the pipeline calls it from its grasp branch only).
template <class P>
concept grasp_proposer = requires(const P& p, const grasp_query& q) {
  { P::convention } -> std::convertible_to<grasp_convention>;
  { p.propose(q) } -> std::convertible_to<result<std::vector<grasp_candidate>>>;
  typename std::integral_constant<grasp_convention, P::convention>;  // a constant expression
};

/// @brief An extra per-candidate collision check (the hook for FCL obstacle checks).
///
/// Requirements, for `const F& f` and a canonical `const grasp_candidate& c`:
///  1. `f(c)` is convertible to `bool`: `true` means "collides" (rejected as `obstacle`).
///  2. It is called only for candidates that passed every other rule, once each.
///  3. It must not throw for valid candidates.
template <class F>
concept grasp_obstacle_check = requires(const F& f, const grasp_candidate& c) {
  { f(c) } -> std::convertible_to<bool>;
};

/// @brief The null obstacle check: nothing is an obstacle.
struct no_obstacle_check {
  [[nodiscard]] constexpr bool operator()(const grasp_candidate&) const noexcept { return false; }
};
static_assert(grasp_obstacle_check<no_obstacle_check>, "no_obstacle_check must model grasp_obstacle_check");

}  // namespace gvla
