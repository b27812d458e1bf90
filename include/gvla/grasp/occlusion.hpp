// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The occluded-space test: a single-view cloud has nothing behind the visible
/// surfaces, so a finger that passes under the table or behind an object looks free in
/// the cloud. This test samples the gripper volume, projects every sample into the depth
/// image and counts the samples that lie **behind the observed surface** by more than a
/// margin: space the camera could not see, occupied as far as we know.
///
/// Per sample `s` (camera frame `p_camera`, pixel `px` containing its projection, observed
/// depth `d = depth.metres(px)`), exactly one of:
///  - **outside**: `p_camera.z <= 0` or the projection falls off the image (not judged);
///  - **unobserved**: the pixel has no valid depth (not judged; counted apart);
///  - **occluded**: `p_camera.z > d + margin_m`;
///  - free otherwise (in front of, or within the margin of, the observed surface).
/// `fraction = occluded / samples`, over all samples.
///
/// Samples: each gripper box (fingers, palm, corridor when present; see gripper.hpp) is
/// split into `ceil(extent / sample_spacing_m)` equal cells per axis (at least 1) and
/// sampled at the cell centres. Thread-safe (pure functions).

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/grasp/gripper.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

namespace gvla {

/// @brief What the filter does with the occluded-space count.
enum class occlusion_policy : std::uint8_t {
  off,                    ///< not evaluated (no depth image needed)
  count_only,             ///< evaluated and reported per candidate, never rejects
  reject_above_fraction,  ///< rejects when `fraction > max_fraction`
};

/// @brief Settings of the occluded-space test.
struct occlusion_settings {
  occlusion_policy policy{occlusion_policy::off};  ///< one of the three policies
  double margin_m{0.01};          ///< a sample is occluded when more than this behind the observed surface, metres (finite, >= 0)
  double max_fraction{0.05};      ///< reject above this fraction of occluded samples (in [0, 1])
  double sample_spacing_m{0.005}; ///< lattice spacing of the gripper-volume samples, metres (finite, > 0)
  std::size_t max_samples_per_axis{64};  ///< cap per box axis (bounds the work for tiny spacings), >= 1

  /// @brief `grasp_errc::invalid_settings` unless the policy is known, margin >= 0,
  /// max_fraction in [0, 1], spacing > 0 (all finite) and `max_samples_per_axis >= 1`;
  /// the message names the field.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = grasp_errc::invalid_settings;
    if (policy != occlusion_policy::off && policy != occlusion_policy::count_only &&
        policy != occlusion_policy::reject_above_fraction)
      return setting_error(code, "occlusion_settings::policy", "must be off, count_only or reject_above_fraction",
                           policy);
    if (!(std::isfinite(margin_m) && margin_m >= 0.0))
      return setting_error(code, "occlusion_settings::margin_m", "must be finite and >= 0", margin_m);
    if (!(max_fraction >= 0.0 && max_fraction <= 1.0))
      return setting_error(code, "occlusion_settings::max_fraction", "must be in [0, 1]", max_fraction);
    if (!(std::isfinite(sample_spacing_m) && sample_spacing_m > 0.0))
      return setting_error(code, "occlusion_settings::sample_spacing_m", "must be finite and > 0", sample_spacing_m);
    if (max_samples_per_axis < 1)
      return setting_error(code, "occlusion_settings::max_samples_per_axis", "must be >= 1", max_samples_per_axis);
    return {};
  }
};

/// @brief The per-candidate counts of the occluded-space test.
struct occlusion_count {
  std::size_t samples{0};     ///< all samples of the gripper volume
  std::size_t occluded{0};    ///< behind the observed surface by more than the margin
  std::size_t unobserved{0};  ///< projected onto a pixel without valid depth
  std::size_t outside{0};     ///< behind the camera or off the image
  /// @brief `occluded / samples` (0 when there are no samples).
  [[nodiscard]] double fraction() const noexcept {
    return samples == 0 ? 0.0 : static_cast<double>(occluded) / static_cast<double>(samples);
  }
};

/// @brief Counts the gripper-volume samples of a canonical candidate that lie behind the
/// observed surface of `depth`.
///
/// @param c        canonical candidate (world frame)
/// @param gripper  the gripper model
/// @param depth    the depth image the scene came from
/// @param cam      its intrinsics and `T_world_camera`
/// @param s        settings (spacing, margin)
/// @pre `c` valid for `gripper`, `s.validate()` succeeded, `depth` has the size of
///   `cam.intrinsics` (the filter checks all three).
/// Example: `auto n = gvla::count_occluded(c, gripper, scene.depth_view_m(), scene.cam, {});`
template <class DepthT>
[[nodiscard]] occlusion_count count_occluded(const grasp_candidate& c, const parallel_jaw_gripper& gripper,
                                             const depth_view<DepthT>& depth, const camera& cam,
                                             const occlusion_settings& s) {
  occlusion_count n;
  const Eigen::Isometry3d T_camera_grasp = cam.T_world_camera.inverse() * c.T_world_grasp;
  const Eigen::Matrix3d R = T_camera_grasp.linear();
  const Eigen::Vector3d t = T_camera_grasp.translation();
  const pinhole& K = cam.intrinsics;
  const double cap = static_cast<double>(s.max_samples_per_axis);
  const double width = static_cast<double>(depth.width()), height = static_cast<double>(depth.height());
  for (const gripper_box& b : gripper.boxes(c.width_m)) {
    int cells[3];
    for (int a = 0; a < 3; ++a) {
      const double k = std::ceil(2.0 * b.half_extents_m[a] / s.sample_spacing_m);
      cells[a] = static_cast<int>(std::clamp(k, 1.0, cap));
    }
    const Eigen::Vector3d lo = b.centre_grasp - b.half_extents_m;
    const Eigen::Vector3d step(2.0 * b.half_extents_m.x() / cells[0], 2.0 * b.half_extents_m.y() / cells[1],
                               2.0 * b.half_extents_m.z() / cells[2]);
    n.samples += static_cast<std::size_t>(cells[0]) * static_cast<std::size_t>(cells[1]) * static_cast<std::size_t>(cells[2]);
    // Sample (i, j, k) at the cell centre q = lo + ((i, j, k) + 0.5) * step, in the camera
    // frame p = R q + t = p0 + i dI + j dJ + k dK: a row of samples costs additions only.
    const Eigen::Vector3d p0 = R * (lo + 0.5 * step) + t;
    const Eigen::Vector3d dI = R.col(0) * step.x(), dJ = R.col(1) * step.y(), dK = R.col(2) * step.z();
    // Branch-free counts (the classes of the file doc): a sample's pixel is read only when
    // it is in front of the camera and on the image.
    std::size_t outside = 0, unobserved = 0, occluded = 0;
    for (int i = 0; i < cells[0]; ++i)
      for (int j = 0; j < cells[1]; ++j) {
        const Eigen::Vector3d pij = p0 + static_cast<double>(i) * dI + static_cast<double>(j) * dJ;
        for (int k = 0; k < cells[2]; ++k) {
          const Eigen::Vector3d p = pij + static_cast<double>(k) * dK;
          const bool front = p.z() > 0.0;
          const double inv_z = 1.0 / (front ? p.z() : 1.0);  // no division by zero or by a negative depth
          // The containing pixel (camera.hpp's convention), without allocating on misses.
          const double u = round_half_up(K.fx * p.x() * inv_z + K.cx);
          const double v = round_half_up(K.fy * p.y() * inv_z + K.cy);
          const bool on_image = front & (u >= 0.0) & (v >= 0.0) & (u < width) & (v < height);
          float d = 0.0f;
          if (on_image) d = depth.metres(static_cast<int>(u), static_cast<int>(v));
          const bool observed = d > 0.0f;
          outside += !on_image;
          unobserved += on_image & !observed;
          occluded += on_image & observed & (p.z() > static_cast<double>(d) + s.margin_m);
        }
      }
    n.outside += outside;
    n.unobserved += unobserved;
    n.occluded += occluded;
  }
  return n;
}

}  // namespace gvla
