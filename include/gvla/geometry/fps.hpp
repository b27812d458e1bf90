// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Farthest point sampling (FPS) over any `point_cloud_like` cloud.
///
/// FPS picks `start` first, then repeatedly the point whose (squared, float) Euclidean
/// distance to the nearest already-picked point is largest; ties go to the **lowest
/// index**. Deterministic; a pure function (thread-safe on shared inputs).

#include "gvla/core/cloud.hpp"
#include "gvla/core/result.hpp"

#include <Eigen/Core>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace gvla {

namespace detail {

/// @brief Squared distances from every point to `q`, min-merged into `dist`; returns the
/// first index of the largest merged value. Points are packed xyz triples; picked points
/// hold -1 in `dist` and keep it.
[[nodiscard]] inline std::size_t fps_update_packed(const float* xyz, std::size_t n, const float* q,
                                                   float* dist) noexcept {
  const float qx = q[0], qy = q[1], qz = q[2];
  float best = -1.0f;
  for (std::size_t i = 0; i < n; ++i) {
    const float dx = xyz[3 * i] - qx, dy = xyz[3 * i + 1] - qy, dz = xyz[3 * i + 2] - qz;
    const float d = dx * dx + dy * dy + dz * dz;
    const float m = d < dist[i] ? d : dist[i];
    dist[i] = m;
    best = m > best ? m : best;
  }
  std::size_t i = 0;
  while (i < n && dist[i] != best) ++i;
  return i;
}

}  // namespace detail

/// @brief Farthest point sampling.
///
/// @tparam C any `point_cloud_like` cloud (points in metres, any one frame).
/// @param[in] cloud the points; every point must be finite.
/// @param[in] k how many indices to pick; 0 gives an empty list.
/// @param[in] start the first index.
/// @return `k` distinct indices in pick order, or `core_errc::too_few_points` (k > size),
///         `out_of_range` (start >= size), `invalid_argument` (a non-finite point; `index`
///         names it).
/// Example: `auto idx = gvla::farthest_point_sampling(cloud, 8);`
template <point_cloud_like C>
[[nodiscard]] result<std::vector<std::uint32_t>> farthest_point_sampling(const C& cloud, std::size_t k,
                                                                         std::size_t start = 0) {
  const std::size_t n = traits::size(cloud);
  if (k > n)
    return make_error(core_errc::too_few_points,
                      "asked for " + std::to_string(k) + " points from a cloud of " + std::to_string(n));
  if (k == 0) return std::vector<std::uint32_t>{};
  if (start >= n)
    return make_error(core_errc::out_of_range,
                      "start index " + std::to_string(start) + " is outside a cloud of " + std::to_string(n));
  if (n > std::size_t{std::numeric_limits<std::uint32_t>::max()})
    return make_error(core_errc::too_large, "cloud has more than 2^32 - 1 points");

  // Packed float xyz is read in place; anything else is copied once.
  std::vector<float> copy;
  const float* xyz = nullptr;
  if constexpr (traits::has_packed_xyz<C>) {
    xyz = traits::data(cloud);
  } else {
    copy.resize(3 * n);
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f p = traits::point(cloud, i);
      copy[3 * i] = p.x();
      copy[3 * i + 1] = p.y();
      copy[3 * i + 2] = p.z();
    }
    xyz = copy.data();
  }
  for (std::size_t i = 0; i < 3 * n; ++i)
    if (!std::isfinite(xyz[i]))
      return make_error(core_errc::invalid_argument, "cloud has a non-finite point", std::nullopt, i / 3);

  std::vector<float> dist(n, std::numeric_limits<float>::infinity());
  std::vector<std::uint32_t> picked;
  picked.reserve(k);
  std::size_t cur = start;
  for (std::size_t s = 0; s < k; ++s) {
    picked.push_back(static_cast<std::uint32_t>(cur));
    if (s + 1 == k) break;
    dist[cur] = -1.0f;  // never picked again (every other distance is >= 0)
    cur = detail::fps_update_packed(xyz, n, xyz + 3 * cur, dist.data());
  }
  return picked;
}

}  // namespace gvla
