// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Internal: the depth validity rule and the depth / intrinsics checks shared by
/// the geometry kernels that read depth images (back-projection, mask sampling, pixel
/// lookup), so each applies the same rule and reports the same errors.

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"

#include <cmath>
#include <limits>
#include <string>

namespace gvla::detail {

/// @brief The validity test `lo < z && z < hi` equivalent to
/// "finite, z > 0, min_depth <= z <= max_depth" (exact for floats; NaN fails both).
struct depth_range {
  float lo{0.0f};
  float hi{std::numeric_limits<float>::infinity()};

  [[nodiscard]] static result<depth_range> create(float min_depth, float max_depth) {
    if (std::isnan(min_depth) || std::isnan(max_depth))
      return make_error(core_errc::invalid_argument, "min_depth / max_depth must not be NaN");
    if (min_depth > max_depth)
      return make_error(core_errc::invalid_argument, "min_depth (" + std::to_string(min_depth) +
                                                         ") is greater than max_depth (" +
                                                         std::to_string(max_depth) + ")");
    depth_range r;
    // z >= m  <=>  z > nextafter(m, -inf) for floats; z > 0 is always required.
    r.lo = min_depth > 0.0f ? std::nextafter(min_depth, -std::numeric_limits<float>::infinity()) : 0.0f;
    if (r.lo < 0.0f) r.lo = 0.0f;
    // z <= M  <=>  z < nextafter(M, +inf); M = +inf means "finite".
    r.hi = max_depth < std::numeric_limits<float>::infinity()
               ? std::nextafter(max_depth, std::numeric_limits<float>::infinity())
               : std::numeric_limits<float>::infinity();
    return r;
  }
  [[nodiscard]] bool operator()(float z) const noexcept { return z > lo && z < hi; }
};

/// @brief Depth value to metres as every lift kernel computes it: `value * (1 / scale)`
/// in float (exact for float depth with scale 1; within an ulp of `value / scale` else).
template <class DepthT>
[[nodiscard]] inline float to_metres(DepthT v, float inv_scale) noexcept {
  return static_cast<float>(v) * inv_scale;
}

/// @brief `core_errc` unless the intrinsics are usable and match the depth image.
template <class DepthT>
[[nodiscard]] inline result<void> check_depth_and_intrinsics(const depth_view<DepthT>& depth, const pinhole& K) {
  if (depth.width() > max_image_side || depth.height() > max_image_side)
    return make_error(core_errc::too_large, "depth image side larger than gvla::max_image_side");
  if (K.width > max_image_side || K.height > max_image_side)
    return make_error(core_errc::too_large, "intrinsics image side larger than gvla::max_image_side");
  if (!(std::isfinite(K.fx) && K.fx > 0.0 && std::isfinite(K.fy) && K.fy > 0.0 && std::isfinite(K.cx) &&
        std::isfinite(K.cy)))
    return make_error(core_errc::invalid_argument, "intrinsics must be finite with fx, fy > 0");
  if (depth.width() != K.width || depth.height() != K.height)
    return make_error(core_errc::shape_mismatch,
                      "depth is " + std::to_string(depth.width()) + "x" + std::to_string(depth.height()) +
                          " but the intrinsics say " + std::to_string(K.width) + "x" + std::to_string(K.height));
  if (depth.width() <= 0 || depth.height() <= 0) return make_error(core_errc::empty_input, "depth image is empty");
  if (!(std::isfinite(depth.depth_scale()) && depth.depth_scale() > 0.0f &&
        std::isfinite(1.0f / depth.depth_scale())))
    return make_error(core_errc::invalid_argument, "depth_scale must be finite, > 0 and have a finite inverse");
  return {};
}

}  // namespace gvla::detail
