// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Robust pixel lookup: a continuous pixel position to a camera-frame point using
/// the median of the valid depths around it (the "lift" of the ASM's 2D points).
///
/// For a query `(u, v)` (continuous pixel-centre coordinates, see camera.hpp) the window
/// is the `(2r + 1) x (2r + 1)` square of pixels centred on the containing pixel
/// `(floor(u + 0.5), floor(v + 0.5))`, clipped at the image border. A depth is valid when
/// finite, > 0 and within `[min_depth, max_depth]` (metres). The depth used is the
/// **median** of the valid depths: the middle value for an odd count, and for an even
/// count the **mean of the two middle values** (computed in double). The returned point
/// is `K.unproject((u, v), median)`: the ray of the given continuous `(u, v)`, not of the
/// pixel centre.
///
/// Threading: pure functions; concurrent calls are safe (outputs must not be shared).

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/geometry/backproject.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <utility>

namespace gvla {

/// @brief Settings of the robust lookup.
struct lookup_options {
  int radius{2};     ///< window half size, pixels, in [0, max_lookup_radius]: the window is (2r+1)^2
  int min_valid{3};  ///< fewest valid depths for a result, in [1, (2r+1)^2]
  float min_depth{0.0f};  ///< metres
  float max_depth{std::numeric_limits<float>::infinity()};  ///< metres
};

/// @brief Largest accepted `lookup_options::radius`.
inline constexpr int max_lookup_radius = 32;

namespace detail {

struct lookup_plan {
  depth_range range{};
  int radius{2};
  int min_valid{3};
  float scale{1.0f};
};

template <class DepthT>
[[nodiscard]] inline result<lookup_plan> make_lookup_plan(const depth_view<DepthT>& depth, const pinhole& K,
                                                          const lookup_options& opt) {
  if (auto ok = check_depth_and_intrinsics(depth, K); !ok) return forward_error(ok.error());
  if (opt.radius < 0 || opt.radius > max_lookup_radius)
    return make_error(core_errc::invalid_argument,
                      "radius must be in [0, " + std::to_string(max_lookup_radius) + "], got " +
                          std::to_string(opt.radius));
  const int window = (2 * opt.radius + 1) * (2 * opt.radius + 1);
  if (opt.min_valid < 1 || opt.min_valid > window)
    return make_error(core_errc::invalid_argument, "min_valid must be in [1, " + std::to_string(window) +
                                                       "], got " + std::to_string(opt.min_valid));
  auto range = depth_range::create(opt.min_depth, opt.max_depth);
  if (!range) return forward_error(range.error());
  return lookup_plan{*range, opt.radius, opt.min_valid, depth.depth_scale()};
}

/// @brief Median of `v[0..n)` (reorders `v`): middle value, or the mean of the two middle
/// values for an even count. @pre n >= 1.
[[nodiscard]] inline double median_inplace(float* v, std::size_t n) noexcept {
  const std::size_t h = n / 2;
  std::nth_element(v, v + h, v + n);
  const float hi = v[h];
  if (n % 2 == 1) return static_cast<double>(hi);
  const float lo = *std::max_element(v, v + h);
  return 0.5 * (static_cast<double>(lo) + static_cast<double>(hi));
}

/// @brief One query: the median depth, or an error (out_of_range / no_valid_depth).
/// `scratch` must hold (2r+1)^2 floats.
template <class DepthT>
[[nodiscard]] inline result<double> window_median(const depth_view<DepthT>& depth, const lookup_plan& p,
                                                  const Eigen::Vector2d& uv, float* scratch) {
  auto px = containing_pixel(uv, depth.width(), depth.height());
  if (!px) return forward_error(px.error());
  const int x0 = std::max(0, px->x - p.radius), x1 = std::min(depth.width() - 1, px->x + p.radius);
  const int y0 = std::max(0, px->y - p.radius), y1 = std::min(depth.height() - 1, px->y + p.radius);
  std::size_t n = 0;
  for (int y = y0; y <= y1; ++y) {
    const DepthT* row = depth.pixels().row(y);
    for (int x = x0; x <= x1; ++x) {
      const float z = static_cast<float>(row[x]) / p.scale;
      if (p.range(z)) scratch[n++] = z;
    }
  }
  if (n < static_cast<std::size_t>(p.min_valid))
    return make_error(core_errc::no_valid_depth, std::to_string(n) + " valid depths in the window, " +
                                                     std::to_string(p.min_valid) + " needed");
  return median_inplace(scratch, n);
}

}  // namespace detail

/// @brief Lifts one pixel position to a camera-frame point with a robust (median) depth.
///
/// @param[in] depth depth image (size of `K`).
/// @param[in] K intrinsics.
/// @param[in] uv continuous pixel-centre coordinates (see camera.hpp).
/// @param[in] opt window radius, minimum valid count, depth range (metres).
/// @return `p_camera` (metres, optical frame), or `core_errc::out_of_range` (off the image
///         or not finite), `no_valid_depth` (fewer than `min_valid` valid depths; the
///         message says how many), `shape_mismatch` / `invalid_argument` for bad inputs.
/// Example: `auto p = gvla::lookup_point(s.depth_view_m(), s.cam.intrinsics, {320.3, 241.8});`
template <class DepthT>
[[nodiscard]] result<Eigen::Vector3d> lookup_point(const depth_view<DepthT>& depth, const pinhole& K,
                                                   const Eigen::Vector2d& uv, const lookup_options& opt = {}) {
  auto plan = detail::make_lookup_plan(depth, K, opt);
  if (!plan) return forward_error(plan.error());
  const std::size_t window = static_cast<std::size_t>(2 * opt.radius + 1) * static_cast<std::size_t>(2 * opt.radius + 1);
  std::array<float, 81> small{};
  std::vector<float> big;
  float* scratch = small.data();
  if (window > small.size()) {
    big.resize(window);
    scratch = big.data();
  }
  auto z = detail::window_median(depth, *plan, uv, scratch);
  if (!z) return forward_error(z.error());
  return K.unproject(uv, *z);
}

/// @brief Batch lookup: `out[i]` is the lifted point of `uv[i]` (float, metres, optical
/// frame) or NaN when that query fails.
///
/// @param[out] out same size as `uv` (else `core_errc::shape_mismatch`).
/// @param[out] status empty, or the size of `uv`: 0 for success, else the failing
///             `core_errc` value (`out_of_range`, `no_valid_depth`).
/// @return the number of successful queries, or an error for bad inputs (as `lookup_point`).
template <class DepthT>
[[nodiscard]] result<std::size_t> lookup_points(const depth_view<DepthT>& depth, const pinhole& K,
                                                std::span<const Eigen::Vector2d> uv, std::span<Eigen::Vector3f> out,
                                                const lookup_options& opt = {},
                                                std::span<std::uint8_t> status = {}) {
  auto plan = detail::make_lookup_plan(depth, K, opt);
  if (!plan) return forward_error(plan.error());
  if (out.size() != uv.size())
    return make_error(core_errc::shape_mismatch, "out has " + std::to_string(out.size()) + " entries for " +
                                                     std::to_string(uv.size()) + " queries");
  if (!status.empty() && status.size() != uv.size())
    return make_error(core_errc::shape_mismatch, "status has " + std::to_string(status.size()) +
                                                     " entries for " + std::to_string(uv.size()) + " queries");
  const std::size_t window = static_cast<std::size_t>(2 * opt.radius + 1) * static_cast<std::size_t>(2 * opt.radius + 1);
  std::vector<float> scratch(window);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::size_t ok = 0;
  for (std::size_t i = 0; i < uv.size(); ++i) {
    auto z = detail::window_median(depth, *plan, uv[i], scratch.data());
    if (!z) {
      out[i] = Eigen::Vector3f(nan, nan, nan);
      if (!status.empty()) status[i] = static_cast<std::uint8_t>(z.error().code.value());
      continue;
    }
    out[i] = K.unproject(uv[i], *z).template cast<float>();
    if (!status.empty()) status[i] = 0;
    ++ok;
  }
  return ok;
}

}  // namespace gvla
