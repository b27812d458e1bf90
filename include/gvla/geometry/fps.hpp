// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Farthest point sampling (FPS) over any `point_cloud_like` cloud.
///
/// FPS picks `start` first, then repeatedly the point whose (squared, float) Euclidean
/// distance to the nearest already-picked point is largest; ties go to the **lowest
/// index**. Deterministic; a pure function (thread-safe on shared inputs).

#include "gvla/core/config.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/cpu_features.hpp"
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

/// @brief The points of an FPS run as structure-of-arrays, with the running distances.
struct fps_state {
  std::vector<float> x, y, z, dist;
};

/// @brief One pick: squared distances from every point to point `q`, min-merged into
/// `dist` (picked points hold -1 and keep it); returns the first index of the largest
/// merged value. `d = (dx*dx + dy*dy) + dz*dz` in float, the same in every build.
[[nodiscard]] GVLA_INLINE std::size_t fps_pass_default(fps_state& s, std::size_t q) noexcept
#if GVLA_HEADER_BODIES
{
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
#else
;
#endif

#if GVLA_DETAIL_X86_DISPATCH
/// @brief The largest of eight lanes' maxima and its index, the lowest index on a tie (so
/// the vector passes pick the point the scalar pass picks).
struct fps_lane_max {
  float best;
  std::size_t arg;
};
[[nodiscard, gnu::target("avx2")]] inline fps_lane_max fps_lanes_max(__m256 vbest, __m256i vidx) noexcept {
  alignas(32) float bv[8];
  alignas(32) std::int32_t bi[8];
  _mm256_store_ps(bv, vbest);
  _mm256_store_si256(reinterpret_cast<__m256i*>(bi), vidx);
  fps_lane_max m{-1.0f, 0};
  for (int l = 0; l < 8; ++l) {
    const auto li = static_cast<std::size_t>(bi[l]);
    if (bv[l] > m.best || (bv[l] == m.best && li < m.arg)) m = {bv[l], li};
  }
  return m;
}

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
  auto [best, arg] = fps_lanes_max(vbest, vidx);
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

/// @brief Outcome of the first pass: the next pick, or the first non-finite point.
struct fps_first_outcome {
  std::size_t arg{0};  ///< the second pick (meaningful when `bad == n` and n >= 2)
  std::size_t bad{0};  ///< index of the first non-finite point, n when every point is finite
};

/// @brief The index of the first non-finite point of packed xyz, n when none.
[[nodiscard]] inline std::size_t fps_first_non_finite(const float* xyz, std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i)
    if (!(std::isfinite(xyz[3 * i]) && std::isfinite(xyz[3 * i + 1]) && std::isfinite(xyz[3 * i + 2]))) return i;
  return n;
}

/// @brief Fixes the first pick's arg max up for the excluded start point. The fused first
/// pass sees the start point with distance 0 (not -1); every distance is >= 0, so when the
/// maximum is positive the start point was not chosen, and when it is 0 every point
/// coincides with the start and the answer is the lowest other index.
[[nodiscard]] inline std::size_t fps_first_fixup(float best, std::size_t arg, std::size_t q) noexcept {
  if (best > 0.0f) return arg;
  return q == 0 ? 1 : 0;
}

/// @brief The copy into `s` (x, y, z, dist sized n), the finiteness check and the first pick
/// in one pass over packed xyz: afterwards `s` is exactly what the copy, `dist = inf`,
/// `dist[q] = -1` and `fps_pass(s, q)` give, and `arg` is that pass's result.
[[nodiscard]] GVLA_INLINE fps_first_outcome fps_first_pass_default(const float* xyz, std::size_t n, std::size_t q,
                                                              fps_state& s) noexcept
#if GVLA_HEADER_BODIES
{
  const float qx = xyz[3 * q], qy = xyz[3 * q + 1], qz = xyz[3 * q + 2];
  float *x = s.x.data(), *y = s.y.data(), *z = s.z.data(), *dist = s.dist.data();
  float best = -1.0f;
  std::size_t arg = 0;
  bool finite = true;
  for (std::size_t i = 0; i < n; ++i) {
    const float px = xyz[3 * i], py = xyz[3 * i + 1], pz = xyz[3 * i + 2];
    x[i] = px;
    y[i] = py;
    z[i] = pz;
    finite &= ((px - px) + (py - py) + (pz - pz)) == 0.0f;  // v - v is NaN for NaN and +-inf
    const float dx = px - qx, dy = py - qy, dz = pz - qz;
    const float d = (dx * dx + dy * dy) + dz * dz;
    dist[i] = d;
    if (d > best) {
      best = d;
      arg = i;
    }
  }
  if (!finite) return {0, fps_first_non_finite(xyz, n)};
  dist[q] = -1.0f;
  return {fps_first_fixup(best, arg, q), n};
}
#else
;
#endif

#if GVLA_DETAIL_X86_DISPATCH
/// @brief `fps_first_pass_default` with 8 points per step (same result).
[[nodiscard, gnu::target("avx2")]] inline fps_first_outcome fps_first_pass_avx2(const float* xyz, std::size_t n,
                                                                               std::size_t q,
                                                                               fps_state& s) noexcept {
  const float qxs = xyz[3 * q], qys = xyz[3 * q + 1], qzs = xyz[3 * q + 2];
  float *x = s.x.data(), *y = s.y.data(), *z = s.z.data(), *dist = s.dist.data();
  const __m256 qx = _mm256_set1_ps(qxs), qy = _mm256_set1_ps(qys), qz = _mm256_set1_ps(qzs);
  // AoS -> SoA: two blends gather each coordinate, one permute puts it in order.
  const __m256i px_idx = _mm256_setr_epi32(0, 3, 6, 1, 4, 7, 2, 5);
  const __m256i py_idx = _mm256_setr_epi32(1, 4, 7, 2, 5, 0, 3, 6);
  const __m256i pz_idx = _mm256_setr_epi32(2, 5, 0, 3, 6, 1, 4, 7);
  __m256 bad = _mm256_setzero_ps();
  __m256 vbest = _mm256_set1_ps(-1.0f);
  __m256i vidx = _mm256_setzero_si256(), idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i eight = _mm256_set1_epi32(8);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const float* p = xyz + 3 * i;
    const __m256 a0 = _mm256_loadu_ps(p), a1 = _mm256_loadu_ps(p + 8), a2 = _mm256_loadu_ps(p + 16);
    bad = _mm256_or_ps(bad, _mm256_or_ps(_mm256_or_ps(_mm256_sub_ps(a0, a0), _mm256_sub_ps(a1, a1)),
                                         _mm256_sub_ps(a2, a2)));  // +0 when finite
    const __m256 X = _mm256_permutevar8x32_ps(_mm256_blend_ps(_mm256_blend_ps(a0, a1, 0x92), a2, 0x24), px_idx);
    const __m256 Y = _mm256_permutevar8x32_ps(_mm256_blend_ps(_mm256_blend_ps(a0, a1, 0x24), a2, 0x49), py_idx);
    const __m256 Z = _mm256_permutevar8x32_ps(_mm256_blend_ps(_mm256_blend_ps(a0, a1, 0x49), a2, 0x92), pz_idx);
    _mm256_storeu_ps(x + i, X);
    _mm256_storeu_ps(y + i, Y);
    _mm256_storeu_ps(z + i, Z);
    const __m256 dx = _mm256_sub_ps(X, qx), dy = _mm256_sub_ps(Y, qy), dz = _mm256_sub_ps(Z, qz);
    const __m256 d = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)), _mm256_mul_ps(dz, dz));
    _mm256_storeu_ps(dist + i, d);
    const __m256 gt = _mm256_cmp_ps(d, vbest, _CMP_GT_OQ);  // strict: each lane keeps its first maximum
    vbest = _mm256_blendv_ps(vbest, d, gt);
    vidx = _mm256_blendv_epi8(vidx, idx, _mm256_castps_si256(gt));
    idx = _mm256_add_epi32(idx, eight);
  }
  bool finite = _mm256_testz_si256(_mm256_castps_si256(bad), _mm256_castps_si256(bad)) != 0;
  auto [best, arg] = fps_lanes_max(vbest, vidx);
  for (; i < n; ++i) {
    const float px = xyz[3 * i], py = xyz[3 * i + 1], pz = xyz[3 * i + 2];
    x[i] = px;
    y[i] = py;
    z[i] = pz;
    finite &= ((px - px) + (py - py) + (pz - pz)) == 0.0f;
    const float dx = px - qxs, dy = py - qys, dz = pz - qzs;
    const float d = (dx * dx + dy * dy) + dz * dz;
    dist[i] = d;
    if (d > best) {
      best = d;
      arg = i;
    }
  }
  if (!finite) return {0, fps_first_non_finite(xyz, n)};
  dist[q] = -1.0f;
  return {fps_first_fixup(best, arg, q), n};
}
#endif

[[nodiscard]] inline fps_first_outcome fps_first_pass(const float* xyz, std::size_t n, std::size_t q, fps_state& s,
                                                      [[maybe_unused]] bool avx2) noexcept {
#if GVLA_DETAIL_X86_DISPATCH
  if (avx2) return fps_first_pass_avx2(xyz, n, q, s);
#endif
  return fps_first_pass_default(xyz, n, q, s);
}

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

#if GVLA_DETAIL_X86_DISPATCH
  const bool avx2 = detail::cpu_has_avx2();
#else
  const bool avx2 = false;
#endif
  detail::fps_state st;
  st.x.resize(n);
  st.y.resize(n);
  st.z.resize(n);
  std::vector<std::uint32_t> picked;
  picked.reserve(k);
  picked.push_back(static_cast<std::uint32_t>(start));
  std::size_t cur = start;
  if constexpr (traits::has_packed_xyz<C>) {
    // The copy into structure-of-arrays, the finiteness check and the first pick in one pass.
    st.dist.resize(n);
    const detail::fps_first_outcome first = detail::fps_first_pass(traits::data(cloud), n, start, st, avx2);
    if (first.bad < n)
      return make_error(core_errc::invalid_argument, "cloud has a non-finite point", std::nullopt, first.bad);
    if (k == 1) return picked;
    cur = first.arg;
    picked.push_back(static_cast<std::uint32_t>(cur));
  } else {
    // One copy into structure-of-arrays (checking finiteness), then one pass per pick.
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f p = traits::point(cloud, i);
      st.x[i] = p.x();
      st.y[i] = p.y();
      st.z[i] = p.z();
    }
    for (std::size_t i = 0; i < n; ++i)
      if (!(std::isfinite(st.x[i]) && std::isfinite(st.y[i]) && std::isfinite(st.z[i])))
        return make_error(core_errc::invalid_argument, "cloud has a non-finite point", std::nullopt, i);
    st.dist.assign(n, std::numeric_limits<float>::infinity());
  }
  while (picked.size() < k) {
    st.dist[cur] = -1.0f;  // never picked again (every other distance is >= 0)
    cur = detail::fps_pass(st, cur, avx2);
    picked.push_back(static_cast<std::uint32_t>(cur));
  }
  return picked;
}

}  // namespace gvla
