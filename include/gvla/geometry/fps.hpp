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
#include "gvla/geometry/backproject.hpp"  // detail::cpu_has_avx2, <immintrin.h>

#include <Eigen/Core>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace gvla {

namespace detail {

/// @brief The points of an FPS run as structure-of-arrays, with the running distances.
struct fps_state {
  std::vector<float> x, y, z, dist;
};

/// @brief One pick: squared distances from every point to point `q`, min-merged into
/// `dist` (picked points hold -1 and keep it); returns the first index of the largest
/// merged value. `d = (dx*dx + dy*dy) + dz*dz` in float, the same in every build.
[[nodiscard]] inline std::size_t fps_pass_default(fps_state& s, std::size_t q) noexcept {
  const std::size_t n = s.x.size();
  const float qx = s.x[q], qy = s.y[q], qz = s.z[q];
  const float *x = s.x.data(), *y = s.y.data(), *z = s.z.data();
  float* dist = s.dist.data();
  float best = -1.0f;
  std::size_t arg = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const float dx = x[i] - qx, dy = y[i] - qy, dz = z[i] - qz;
    const float d = (dx * dx + dy * dy) + dz * dz;
    const float m = d < dist[i] ? d : dist[i];
    dist[i] = m;
    if (m > best) {
      best = m;
      arg = i;
    }
  }
  return arg;
}

#if GVLA_DETAIL_X86_DISPATCH
[[nodiscard, gnu::target("avx2")]] inline std::size_t fps_pass_avx2(fps_state& s, std::size_t q) noexcept {
  const std::size_t n = s.x.size();
  const float *x = s.x.data(), *y = s.y.data(), *z = s.z.data();
  float* dist = s.dist.data();
  const __m256 qx = _mm256_set1_ps(x[q]), qy = _mm256_set1_ps(y[q]), qz = _mm256_set1_ps(z[q]);
  __m256 vbest = _mm256_set1_ps(-1.0f);
  __m256i vidx = _mm256_setzero_si256(), idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i eight = _mm256_set1_epi32(8);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 dx = _mm256_sub_ps(_mm256_loadu_ps(x + i), qx);
    const __m256 dy = _mm256_sub_ps(_mm256_loadu_ps(y + i), qy);
    const __m256 dz = _mm256_sub_ps(_mm256_loadu_ps(z + i), qz);
    const __m256 d = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
    const __m256 m = _mm256_min_ps(d, _mm256_loadu_ps(dist + i));  // d < dist ? d : dist (no NaN here)
    _mm256_storeu_ps(dist + i, m);
    const __m256 gt = _mm256_cmp_ps(m, vbest, _CMP_GT_OQ);  // strict: each lane keeps its first maximum
    vbest = _mm256_blendv_ps(vbest, m, gt);
    vidx = _mm256_blendv_epi8(vidx, idx, _mm256_castps_si256(gt));
    idx = _mm256_add_epi32(idx, eight);
  }
  alignas(32) float bv[8];
  alignas(32) std::int32_t bi[8];
  _mm256_store_ps(bv, vbest);
  _mm256_store_si256(reinterpret_cast<__m256i*>(bi), vidx);
  float best = -1.0f;
  std::size_t arg = 0;
  for (int l = 0; l < 8; ++l) {
    const auto li = static_cast<std::size_t>(bi[l]);
    if (bv[l] > best || (bv[l] == best && li < arg)) {
      best = bv[l];
      arg = li;
    }
  }
  for (; i < n; ++i) {
    const float dx = x[i] - x[q], dy = y[i] - y[q], dz = z[i] - z[q];
    const float d = (dx * dx + dy * dy) + dz * dz;
    const float m = d < dist[i] ? d : dist[i];
    dist[i] = m;
    if (m > best) {
      best = m;
      arg = i;
    }
  }
  return arg;
}
#endif

[[nodiscard]] inline std::size_t fps_pass(fps_state& s, std::size_t q, [[maybe_unused]] bool avx2) noexcept {
#if GVLA_DETAIL_X86_DISPATCH
  if (avx2) return fps_pass_avx2(s, q);
#endif
  return fps_pass_default(s, q);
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

  // One copy into structure-of-arrays (checking finiteness), then one pass per pick.
  detail::fps_state st;
  st.x.resize(n);
  st.y.resize(n);
  st.z.resize(n);
  auto put = [&](std::size_t i, float px, float py, float pz) noexcept {
    st.x[i] = px;
    st.y[i] = py;
    st.z[i] = pz;
  };
  if constexpr (traits::has_packed_xyz<C>) {
    const float* xyz = traits::data(cloud);
    for (std::size_t i = 0; i < n; ++i) put(i, xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
  } else {
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f p = traits::point(cloud, i);
      put(i, p.x(), p.y(), p.z());
    }
  }
  for (std::size_t i = 0; i < n; ++i)
    if (!(std::isfinite(st.x[i]) && std::isfinite(st.y[i]) && std::isfinite(st.z[i])))
      return make_error(core_errc::invalid_argument, "cloud has a non-finite point", std::nullopt, i);
  st.dist.assign(n, std::numeric_limits<float>::infinity());
#if GVLA_DETAIL_X86_DISPATCH
  const bool avx2 = detail::cpu_has_avx2();
#else
  const bool avx2 = false;
#endif
  std::vector<std::uint32_t> picked;
  picked.reserve(k);
  std::size_t cur = start;
  for (std::size_t s = 0; s < k; ++s) {
    picked.push_back(static_cast<std::uint32_t>(cur));
    if (s + 1 == k) break;
    st.dist[cur] = -1.0f;  // never picked again (every other distance is >= 0)
    cur = detail::fps_pass(st, cur, avx2);
  }
  return picked;
}

}  // namespace gvla
