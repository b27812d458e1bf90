// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief An object's 3D range (axis-aligned or oriented box around its points) and the
/// crop of a cloud by such a box: the "crop by the target's 3D range" step of the grasp
/// branch.
///
/// Frames: every box is in the frame of the points it was fitted to (camera or world);
/// crop a cloud only with a box expressed in the cloud's frame. Units: metres.
///
/// Box semantics are **closed**: a point `p` is inside an `Eigen::AlignedBox3f` when
/// `min <= p <= max` in every coordinate, and inside an `oriented_box` when
/// `|R^T (p - t)| <= half_extents` in every coordinate (computed in float, `R`, `t` the
/// rotation and translation of `T_frame_box`). A point with a NaN coordinate is never
/// inside; an empty box (some `min > max`, as in a default-constructed `AlignedBox3f`) or a
/// box with a NaN bound contains nothing.
///
/// Crops keep the original order of the points and return indices into the cloud.
///
/// Speed: the AVX2 and AVX-512 kernels test 8 or 16 points per step and skip the store of
/// a step that keeps none. A crop keeps a compact part of the scene, and a back-projected
/// cloud is in pixel order, so most steps keep nothing and the branch is predictable: on
/// 292k points keeping 7.6 % (benchmark W4, Zen 5) the AVX-512 kernel went from 1.3-1.6x
/// to 1.0-1.05x a streaming read of the cloud. On a shuffled cloud the branch is not predictable,
/// and in a test program the skip was no slower there (AVX2: 4 % slower keeping 90 %).
/// The owning axis-aligned calls (`crop_indices`, `crop`) run the same kernel into scratch
/// of one index per cloud point (4 bytes a point, left unwritten, so only the pages of the
/// kept indices are touched; freed on return), then copy or gather the result into
/// storage of its exact size.
///
/// Example:
/// @code
///   auto range = gvla::object_range(target_points_world, 0.02f);   // 2 cm margin
///   if (!range) return gvla::forward_error(range.error());
///   gvla::point_cloud object = gvla::crop(scene_cloud_world, *range);
/// @endcode

#include "gvla/core/config.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/cpu_features.hpp"
#include "gvla/core/result.hpp"

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <limits>
#include <ranges>
#include <span>
#include <stdexcept>
#include <type_traits>
#include <utility>
#include <vector>

#if GVLA_DETAIL_X86_QUERIES
#define GVLA_CROP_HAS_AVX2_PATH 1
#elif defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace gvla {

/// @brief A box centred at the origin of its frame: `T_frame_box` maps box coordinates to
/// the cloud's frame (rotation + translation only), `half_extents` are metres along the
/// box's own x, y, z axes.
struct oriented_box {
  Eigen::Isometry3f T_frame_box{Eigen::Isometry3f::Identity()};
  Eigen::Vector3f half_extents{Eigen::Vector3f::Zero()};
};

namespace detail {

/// @brief A range whose elements are `Eigen::Vector3f` or `Eigen::Vector3d`.
template <class P>
concept range_of_vector3 =
    std::ranges::input_range<const P> &&
    (std::same_as<std::remove_cvref_t<std::ranges::range_reference_t<const P>>, Eigen::Vector3f> ||
     std::same_as<std::remove_cvref_t<std::ranges::range_reference_t<const P>>, Eigen::Vector3d>);

/// @brief What the object-range functions accept.
template <class P>
concept range_point_source = point_cloud_like<P> || range_of_vector3<P>;

/// @brief Calls `f(Eigen::Vector3f)` for every point of `p` (cast to float).
template <class P, class F>
void range_for_each_point(const P& p, F&& f) {
  if constexpr (point_cloud_like<P>) {
    const std::size_t n = traits::size(p);
    for (std::size_t i = 0; i < n; ++i) f(traits::point(p, i));
  } else {
    for (const auto& v : p) f(Eigen::Vector3f(v.template cast<float>()));
  }
}

[[nodiscard]] inline result<void> range_check_margin(float margin) {
  if (!(std::isfinite(margin) && margin >= 0.0f))
    return make_error(core_errc::invalid_argument, "margin must be finite and >= 0 metres");
  return {};
}

/// @brief 1 when (x, y, z) is inside the closed box [lo, hi], else 0 (NaN: 0); no branches.
[[nodiscard]] inline unsigned crop_inside(float x, float y, float z, const float* lo, const float* hi) noexcept {
  return static_cast<unsigned>(x >= lo[0]) & static_cast<unsigned>(x <= hi[0]) & static_cast<unsigned>(y >= lo[1]) &
         static_cast<unsigned>(y <= hi[1]) & static_cast<unsigned>(z >= lo[2]) & static_cast<unsigned>(z <= hi[2]);
}

/// @brief Branch-free closed-box crop over packed xyz (portable path).
[[nodiscard]] GVLA_INLINE std::size_t crop_packed_scalar(const float* xyz, std::size_t begin, std::size_t end,
                                                    const float* lo, const float* hi, std::uint32_t* out,
                                                    std::size_t n) noexcept
#if GVLA_HEADER_BODIES
{
  for (std::size_t i = begin; i < end; ++i) {
    const float* p = xyz + 3 * i;
    out[n] = static_cast<std::uint32_t>(i);
    n += crop_inside(p[0], p[1], p[2], lo, hi);
  }
  return n;
}
#else
;
#endif

#if defined(__SSE2__)
/// @brief SSE2 closed-box crop (the x86-64 baseline): 4 points (12 floats, three registers)
/// per step, one bit per point from the comparison masks, branch-free scalar emission.
[[nodiscard]] GVLA_INLINE std::size_t crop_packed_sse2(const float* xyz, std::size_t end, const float* lo,
                                                  const float* hi, std::uint32_t* out) noexcept
#if GVLA_HEADER_BODIES
{
  const __m128 lo0 = _mm_setr_ps(lo[0], lo[1], lo[2], lo[0]), hi0 = _mm_setr_ps(hi[0], hi[1], hi[2], hi[0]);
  const __m128 lo1 = _mm_setr_ps(lo[1], lo[2], lo[0], lo[1]), hi1 = _mm_setr_ps(hi[1], hi[2], hi[0], hi[1]);
  const __m128 lo2 = _mm_setr_ps(lo[2], lo[0], lo[1], lo[2]), hi2 = _mm_setr_ps(hi[2], hi[0], hi[1], hi[2]);
  std::size_t n = 0, i = 0;
  for (; i + 4 <= end; i += 4) {
    const float* p = xyz + 3 * i;
    const __m128 a = _mm_loadu_ps(p), b = _mm_loadu_ps(p + 4), c = _mm_loadu_ps(p + 8);
    // cmpge/cmple are false for NaN, so NaN coordinates are outside.
    const unsigned m = static_cast<unsigned>(_mm_movemask_ps(_mm_and_ps(_mm_cmpge_ps(a, lo0), _mm_cmple_ps(a, hi0)))) |
                       (static_cast<unsigned>(_mm_movemask_ps(_mm_and_ps(_mm_cmpge_ps(b, lo1), _mm_cmple_ps(b, hi1)))) << 4) |
                       (static_cast<unsigned>(_mm_movemask_ps(_mm_and_ps(_mm_cmpge_ps(c, lo2), _mm_cmple_ps(c, hi2)))) << 8);
    const unsigned k = m & (m >> 1) & (m >> 2);  // bit 3j: point j inside
    const auto idx = static_cast<std::uint32_t>(i);
    out[n] = idx;
    n += k & 1u;
    out[n] = idx + 1;
    n += (k >> 3) & 1u;
    out[n] = idx + 2;
    n += (k >> 6) & 1u;
    out[n] = idx + 3;
    n += (k >> 9) & 1u;
  }
  return crop_packed_scalar(xyz, i, end, lo, hi, out, n);
}
#else
;
#endif
#endif

#ifdef GVLA_CROP_HAS_AVX2_PATH
/// @brief For each 8-bit mask, the lane numbers of its set bits, one per byte (lowest set
/// bit first), for the AVX2 compaction (2 KiB, read-only).
[[nodiscard]] consteval std::array<std::uint64_t, 256> make_crop_lane_table() {
  std::array<std::uint64_t, 256> t{};
  for (unsigned m = 0; m < 256; ++m) {
    std::uint64_t packed = 0;
    unsigned k = 0;
    for (unsigned b = 0; b < 8; ++b)
      if (m & (1u << b)) packed |= std::uint64_t{b} << (8 * k++);
    t[m] = packed;
  }
  return t;
}
inline constexpr std::array<std::uint64_t, 256> crop_lane_table = make_crop_lane_table();

/// @brief Gathers bits 0, 3, 6, ..., 21 of `m` into bits 0..7 (3-D Morton compaction).
[[nodiscard]] constexpr std::uint32_t crop_every_third_bit(std::uint32_t m) noexcept {
  m &= 0x249249u;
  m = (m ^ (m >> 2)) & 0x0C30C3u;
  m = (m ^ (m >> 4)) & 0x00F00Fu;
  m = (m ^ (m >> 8)) & 0x0000FFu;
  return m;
}

/// @brief AVX2 closed-box crop: 8 points (24 floats, three registers) per step. The 24
/// comparison bits are reduced to one bit per point (BMI2 `pext` when `Pext`, else a
/// shift-and-mask compaction), and the inside lanes are compacted with one permute and
/// written with one unaligned 8-lane store; a step with no point inside stores nothing.
/// @pre `out` holds `end` entries (the store writes 8 lanes at `out + n`, `n <= i`).
template <bool Pext>
__attribute__((target("avx2,bmi2,popcnt"))) std::size_t crop_packed_avx2(const float* xyz, std::size_t end,
                                                                         const float* lo, const float* hi,
                                                                         std::uint32_t* out) noexcept {
  const __m256 lo0 = _mm256_setr_ps(lo[0], lo[1], lo[2], lo[0], lo[1], lo[2], lo[0], lo[1]);
  const __m256 lo1 = _mm256_setr_ps(lo[2], lo[0], lo[1], lo[2], lo[0], lo[1], lo[2], lo[0]);
  const __m256 lo2 = _mm256_setr_ps(lo[1], lo[2], lo[0], lo[1], lo[2], lo[0], lo[1], lo[2]);
  const __m256 hi0 = _mm256_setr_ps(hi[0], hi[1], hi[2], hi[0], hi[1], hi[2], hi[0], hi[1]);
  const __m256 hi1 = _mm256_setr_ps(hi[2], hi[0], hi[1], hi[2], hi[0], hi[1], hi[2], hi[0]);
  const __m256 hi2 = _mm256_setr_ps(hi[1], hi[2], hi[0], hi[1], hi[2], hi[0], hi[1], hi[2]);
  const __m256i eight = _mm256_set1_epi32(8);
  __m256i base = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  std::size_t n = 0, i = 0;
  for (; i + 8 <= end; i += 8) {
    const float* p = xyz + 3 * i;
    const __m256 a = _mm256_loadu_ps(p), b = _mm256_loadu_ps(p + 8), c = _mm256_loadu_ps(p + 16);
    const __m256 ia = _mm256_and_ps(_mm256_cmp_ps(a, lo0, _CMP_GE_OQ), _mm256_cmp_ps(a, hi0, _CMP_LE_OQ));
    const __m256 ib = _mm256_and_ps(_mm256_cmp_ps(b, lo1, _CMP_GE_OQ), _mm256_cmp_ps(b, hi1, _CMP_LE_OQ));
    const __m256 ic = _mm256_and_ps(_mm256_cmp_ps(c, lo2, _CMP_GE_OQ), _mm256_cmp_ps(c, hi2, _CMP_LE_OQ));
    const std::uint32_t m = static_cast<std::uint32_t>(_mm256_movemask_ps(ia)) |
                            (static_cast<std::uint32_t>(_mm256_movemask_ps(ib)) << 8) |
                            (static_cast<std::uint32_t>(_mm256_movemask_ps(ic)) << 16);
    const std::uint32_t all3 = m & (m >> 1) & (m >> 2);  // bit 3j: point j inside on x, y and z
    std::uint32_t k;
    if constexpr (Pext)
      k = _pext_u32(all3, 0x249249u);
    else
      k = crop_every_third_bit(all3);
    if (k != 0) {  // see the file's note on skipping empty steps
      const __m256i lanes = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(static_cast<long long>(crop_lane_table[k])));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + n), _mm256_permutevar8x32_epi32(base, lanes));
      n += static_cast<std::size_t>(_mm_popcnt_u32(k));
    }
    base = _mm256_add_epi32(base, eight);
  }
  return crop_packed_scalar(xyz, i, end, lo, hi, out, n);
}

#if GVLA_DETAIL_AVX512
/// @brief AVX-512 closed-box crop: 16 points (48 floats, three registers) per step. The 48
/// comparison bits (each upper-bound test masked by its lower-bound test) are reduced to one
/// bit per point with one 64-bit `pext`, and the inside lanes are left-packed with one
/// `vpcompressd` and written with one unaligned 16-lane store; a step with no point inside
/// stores nothing.
/// @pre `out` holds `end` entries (the store writes 16 lanes at `out + n`, `n <= i`).
[[nodiscard]] __attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,avx2,bmi2,popcnt"))) GVLA_INLINE std::size_t
crop_packed_avx512(const float* xyz, std::size_t end, const float* lo, const float* hi, std::uint32_t* out) noexcept
#if GVLA_HEADER_BODIES
{
  // Lane j of register r holds float 16 r + j, coordinate (16 r + j) mod 3 = (j + r) mod 3:
  // each bound register is the xyz triple repeated from coordinate r (one permute each).
  // The maskz forms: GCC 12's plain forms trip -Wuninitialized on their undefined source.
  const __m512 lo3 = _mm512_maskz_loadu_ps(0x7, lo), hi3 = _mm512_maskz_loadu_ps(0x7, hi);
  const __m512i r0 = _mm512_setr_epi32(0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0);
  const __m512i r1 = _mm512_setr_epi32(1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1);
  const __m512i r2 = _mm512_setr_epi32(2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2);
  const __m512 lov[3] = {_mm512_maskz_permutexvar_ps(0xFFFF, r0, lo3), _mm512_maskz_permutexvar_ps(0xFFFF, r1, lo3),
                         _mm512_maskz_permutexvar_ps(0xFFFF, r2, lo3)};
  const __m512 hiv[3] = {_mm512_maskz_permutexvar_ps(0xFFFF, r0, hi3), _mm512_maskz_permutexvar_ps(0xFFFF, r1, hi3),
                         _mm512_maskz_permutexvar_ps(0xFFFF, r2, hi3)};
  const __m512i sixteen = _mm512_set1_epi32(16);
  __m512i base = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  std::size_t n = 0, i = 0;
  for (; i + 16 <= end; i += 16) {
    const float* p = xyz + 3 * i;
    const __m512 a = _mm512_loadu_ps(p), b = _mm512_loadu_ps(p + 16), c = _mm512_loadu_ps(p + 32);
    // GE/LE ordered: false for NaN, so NaN coordinates are outside.
    const __mmask16 ka = _mm512_mask_cmp_ps_mask(_mm512_cmp_ps_mask(a, lov[0], _CMP_GE_OQ), a, hiv[0], _CMP_LE_OQ);
    const __mmask16 kb = _mm512_mask_cmp_ps_mask(_mm512_cmp_ps_mask(b, lov[1], _CMP_GE_OQ), b, hiv[1], _CMP_LE_OQ);
    const __mmask16 kc = _mm512_mask_cmp_ps_mask(_mm512_cmp_ps_mask(c, lov[2], _CMP_GE_OQ), c, hiv[2], _CMP_LE_OQ);
    const std::uint64_t m = std::uint64_t{ka} | (std::uint64_t{kb} << 16) | (std::uint64_t{kc} << 32);
    const std::uint64_t all3 = m & (m >> 1) & (m >> 2);  // bit 3j: point j inside on x, y and z
    const std::uint64_t k = _pext_u64(all3, 0x249249249249ull);
    if (k != 0) {  // see the file's note on skipping empty steps
      _mm512_storeu_si512(out + n, _mm512_maskz_compress_epi32(static_cast<__mmask16>(k), base));
      n += static_cast<std::size_t>(_mm_popcnt_u64(k));
    }
    base = _mm512_add_epi32(base, sixteen);
  }
  return crop_packed_scalar(xyz, i, end, lo, hi, out, n);
}
#else
;
#endif
#endif

/// @brief 0: portable path, 1: AVX2 with shift compaction, 2: AVX2 with BMI2 `pext`
/// (not on AMD family 17h, Zen 1/2, whose `pext` is microcoded and slow), 3: AVX-512 with
/// `pext` (x86-64 GCC and Clang builds; Zen 1/2 have no AVX-512).
[[nodiscard]] inline int crop_cpu_path() noexcept {
  // Both AVX2 variants are compiled for avx2 + bmi2 + popcnt, so all three are required.
  if (!cpu_has_avx2_bmi2()) return 0;
  if (cpu_is_amd_family_17h()) return 1;
#if GVLA_DETAIL_AVX512
  if (cpu_has_avx512()) return 3;
#endif
  return 2;
}
#endif

/// @brief Crop over packed xyz; picks the widest path the CPU runs well (AVX2 chosen at run
/// time, else SSE2 on x86, else the portable loop).
[[nodiscard]] GVLA_INLINE std::size_t crop_packed(const float* xyz, std::size_t n, const float* lo, const float* hi,
                                             std::uint32_t* out) noexcept
#if GVLA_HEADER_BODIES
{
#ifdef GVLA_CROP_HAS_AVX2_PATH
  switch (crop_cpu_path()) {
#if GVLA_DETAIL_AVX512
    case 3: return crop_packed_avx512(xyz, n, lo, hi, out);
#endif
    case 2: return crop_packed_avx2<true>(xyz, n, lo, hi, out);
    case 1: return crop_packed_avx2<false>(xyz, n, lo, hi, out);
    default: break;
  }
#endif
#if defined(__SSE2__)
  return crop_packed_sse2(xyz, n, lo, hi, out);
#else
  return crop_packed_scalar(xyz, 0, n, lo, hi, out, 0);
#endif
}
#else
;
#endif

}  // namespace detail

/// @brief The object's 3D range: the axis-aligned bounding box of its finite points,
/// grown by `margin` metres on every side.
/// @tparam Points a `point_cloud_like` cloud or a range of `Eigen::Vector3f` / `Eigen::Vector3d`
/// (double points are rounded to float first).
/// @param p the object's points, metres, in some frame; the box is in that frame.
/// @param margin metres added on every side.
/// @return the box; `core_errc::empty_input` when no point is finite (after the cast to
/// float), `core_errc::invalid_argument` for a negative or non-finite margin.
template <class Points>
  requires detail::range_point_source<Points>
[[nodiscard]] result<Eigen::AlignedBox3f> object_range(const Points& p, float margin) {
  if (auto ok = detail::range_check_margin(margin); !ok) return forward_error(ok.error());
  Eigen::AlignedBox3f box;  // empty
  std::size_t finite = 0;
  detail::range_for_each_point(p, [&](const Eigen::Vector3f& v) {
    if (!v.allFinite()) return;
    box.extend(v);
    ++finite;
  });
  if (finite == 0) return make_error(core_errc::empty_input, "object_range: no finite point");
  box.min().array() -= margin;
  box.max().array() += margin;
  return box;
}

namespace detail {

/// @brief The tightest box along the orthonormal columns of `R` around `pts`, grown by
/// `margin` (plus a float-rounding pad, see below).
[[nodiscard]] GVLA_INLINE oriented_box range_fit_box_along(const std::vector<Eigen::Vector3d>& pts, const Eigen::Matrix3d& R,
                                                float margin)
#if GVLA_HEADER_BODIES
{
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Eigen::Vector3d& q : pts) {
    const Eigen::Vector3d c = R.transpose() * q;
    lo = lo.cwiseMin(c);
    hi = hi.cwiseMax(c);
  }
  oriented_box b;
  b.T_frame_box.linear() = R.cast<float>();
  b.T_frame_box.translation() = (R * ((lo + hi) * 0.5)).cast<float>();
  // Pad the half extents by a few float ulps of the coordinates' magnitude, so the float
  // containment test of the crop (R^T (p - t) in float) still accepts every fitted point.
  double scale = 0.0;
  for (const Eigen::Vector3d& q : pts) scale = std::max(scale, q.cwiseAbs().maxCoeff());
  const Eigen::Vector3d h = (hi - lo) * 0.5;
  const double pad = 16.0 * static_cast<double>(std::numeric_limits<float>::epsilon()) * (scale + h.maxCoeff());
  for (int d = 0; d < 3; ++d) b.half_extents[d] = static_cast<float>(h[d] + pad) + margin;
  return b;
}
#else
;
#endif

/// @brief Gives a rotation deterministic signs: the largest-magnitude entry of columns 0
/// and 1 positive, column 2 = column 0 x column 1 (right-handed).
GVLA_INLINE void range_canonical_signs(Eigen::Matrix3d& R)
#if GVLA_HEADER_BODIES
{
  for (int c = 0; c < 2; ++c) {
    Eigen::Index r = 0;
    R.col(c).cwiseAbs().maxCoeff(&r);
    if (R(r, c) < 0.0) R.col(c) = -R.col(c);
  }
  R.col(2) = R.col(0).cross(R.col(1)).normalized();
}
#else
;
#endif

template <class Points>
[[nodiscard]] result<std::vector<Eigen::Vector3d>> range_finite_points_d(const Points& p) {
  std::vector<Eigen::Vector3d> pts;
  if constexpr (point_cloud_like<Points>) pts.reserve(traits::size(p));
  range_for_each_point(p, [&](const Eigen::Vector3f& v) {
    if (v.allFinite()) pts.push_back(v.cast<double>());
  });
  if (pts.empty()) return make_error(core_errc::empty_input, "object_oriented_range: no finite point");
  return pts;
}

/// @brief 2-D convex hull (Andrew's monotone chain), counter-clockwise, no collinear points.
[[nodiscard]] GVLA_INLINE std::vector<Eigen::Vector2d> range_convex_hull_2d(std::vector<Eigen::Vector2d> p)
#if GVLA_HEADER_BODIES
{
  std::sort(p.begin(), p.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  p.erase(std::unique(p.begin(), p.end()), p.end());
  if (p.size() < 3) return p;
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
  };
  std::vector<Eigen::Vector2d> h(2 * p.size());
  std::size_t k = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(h[k - 2], h[k - 1], p[i]) <= 0.0) --k;
    h[k++] = p[i];
  }
  for (std::size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(h[k - 2], h[k - 1], p[i - 1]) <= 0.0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}
#else
;
#endif

/// @brief Direction (unit, 2-D) of the minimum-area enclosing rectangle of a CCW convex
/// polygon, by rotating calipers (O(h)). One of the rectangle's sides is collinear with a
/// hull edge.
[[nodiscard]] GVLA_INLINE Eigen::Vector2d range_min_area_direction(const std::vector<Eigen::Vector2d>& h)
#if GVLA_HEADER_BODIES
{
  const std::size_t n = h.size();
  if (n < 2) return Eigen::Vector2d::UnitX();
  if (n == 2) {
    const Eigen::Vector2d e = h[1] - h[0];
    return e.normalized();
  }
  auto next = [n](std::size_t i) { return i + 1 == n ? std::size_t{0} : i + 1; };
  double best_area = std::numeric_limits<double>::infinity();
  Eigen::Vector2d best_dir = Eigen::Vector2d::UnitX();
  std::size_t j = 0, k = 0, l = 0;  // max along e, max along normal, min along e
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d e = (h[next(i)] - h[i]).normalized();
    const Eigen::Vector2d nrm(-e.y(), e.x());  // inward for a CCW polygon
    if (i == 0) {
      for (std::size_t m = 1; m < n; ++m) {
        if (h[m].dot(e) > h[j].dot(e)) j = m;
        if (h[m].dot(nrm) > h[k].dot(nrm)) k = m;
        if (h[m].dot(e) < h[l].dot(e)) l = m;
      }
    } else {
      for (std::size_t s = 0; s < n && h[next(j)].dot(e) > h[j].dot(e); ++s) j = next(j);
      for (std::size_t s = 0; s < n && h[next(k)].dot(nrm) > h[k].dot(nrm); ++s) k = next(k);
      for (std::size_t s = 0; s < n && h[next(l)].dot(e) < h[l].dot(e); ++s) l = next(l);
    }
    const double width = h[j].dot(e) - h[l].dot(e);
    const double height = h[k].dot(nrm) - h[i].dot(nrm);
    const double area = width * height;
    if (area < best_area) {
      best_area = area;
      best_dir = e;
    }
  }
  return best_dir;
}
#else
;
#endif

}  // namespace detail

/// @brief The object's oriented 3D range by principal component analysis: the box axes are
/// the eigenvectors of the covariance of the finite points (x = largest variance, z =
/// smallest, right-handed, signs fixed so the largest entry of x and y is positive); the box
/// is the tightest box along those axes, grown by `margin` metres on every side (plus a pad
/// of a few float ulps of the coordinates' magnitude, so that `crop_indices(p, box)` with the
/// float test keeps every finite point of `p` even at a zero margin).
/// @param p the object's points (see `object_range`), metres; the box is in their frame.
/// @return the box; `core_errc::empty_input` when no point is finite,
/// `core_errc::invalid_argument` for a negative or non-finite margin. A single point gives
/// a cube of half extent `margin` (axes: the identity).
template <class Points>
  requires detail::range_point_source<Points>
[[nodiscard]] result<oriented_box> object_oriented_range(const Points& p, float margin) {
  if (auto ok = detail::range_check_margin(margin); !ok) return forward_error(ok.error());
  auto pts = detail::range_finite_points_d(p);
  if (!pts) return forward_error(pts.error());
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& q : *pts) mean += q;
  mean /= static_cast<double>(pts->size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& q : *pts) cov += (q - mean) * (q - mean).transpose();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  if (cov.allFinite() && cov.cwiseAbs().maxCoeff() > 0.0) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    if (es.info() == Eigen::Success) {
      const Eigen::Matrix3d V = es.eigenvectors();  // ascending eigenvalues
      R.col(0) = V.col(2);
      R.col(1) = V.col(1);
      detail::range_canonical_signs(R);
    }
  }
  return detail::range_fit_box_along(*pts, R, margin);
}

/// @brief The object's oriented 3D range about a known up axis (e.g. world z for objects
/// standing on a table): the box's z axis is `up`, its x and y axes span the minimum-area
/// rectangle enclosing the points projected on the plane normal to `up` (rotating calipers
/// over their convex hull), x along the longer side; grown by `margin` metres on every side
/// (plus the same rounding pad as the PCA overload).
/// @param up the up direction in the points' frame (any length > 0; normalised).
/// @return the box; `core_errc::empty_input` when no point is finite,
/// `core_errc::invalid_argument` for a bad margin or an `up` that is zero or not finite.
template <class Points>
  requires detail::range_point_source<Points>
[[nodiscard]] result<oriented_box> object_oriented_range(const Points& p, float margin, const Eigen::Vector3f& up) {
  if (auto ok = detail::range_check_margin(margin); !ok) return forward_error(ok.error());
  const Eigen::Vector3d z = up.cast<double>();
  if (!z.allFinite() || !(z.norm() > 0.0))
    return make_error(core_errc::invalid_argument, "up axis must be finite and non-zero");
  auto pts = detail::range_finite_points_d(p);
  if (!pts) return forward_error(pts.error());
  const Eigen::Vector3d zn = z.normalized();
  // Any orthonormal basis (u, v) of the plane normal to `up`.
  Eigen::Vector3d u = zn.unitOrthogonal();
  Eigen::Vector3d v = zn.cross(u);
  std::vector<Eigen::Vector2d> flat;
  flat.reserve(pts->size());
  for (const Eigen::Vector3d& q : *pts) flat.emplace_back(q.dot(u), q.dot(v));
  const Eigen::Vector2d d = detail::range_min_area_direction(detail::range_convex_hull_2d(std::move(flat)));
  Eigen::Vector3d x = (d.x() * u + d.y() * v).normalized();
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = zn.cross(x);
  R.col(2) = zn;
  oriented_box b = detail::range_fit_box_along(*pts, R, margin);
  if (b.half_extents.y() > b.half_extents.x()) {  // x along the longer side
    R.col(0) = R.col(1);
    R.col(1) = zn.cross(R.col(0));
    b = detail::range_fit_box_along(*pts, R, margin);
  }
  // Deterministic sign of x (its largest entry positive); y follows from z x x.
  Eigen::Index r = 0;
  R.col(0).cwiseAbs().maxCoeff(&r);
  if (R(r, 0) < 0.0) {
    R.col(0) = -R.col(0);
    R.col(1) = -R.col(1);
    b.T_frame_box.linear() = R.cast<float>();
  }
  return b;
}

/// @brief Indices (ascending, i.e. original order) of the points inside the closed box,
/// written into a caller buffer; no allocation.
/// @param cloud any cloud; packed-xyz clouds take a vectorised path (AVX2 when the CPU has it).
/// @param box in the cloud's frame, metres.
/// @param[out] out scratch of at least `size(cloud)` entries: the first (returned) count
/// entries are the result, the rest are overwritten with unspecified values.
/// @return the number of points inside.
/// @pre `out.size() >= size(cloud)` and `size(cloud) < 2^32`; otherwise `std::invalid_argument`.
template <point_cloud_like C>
[[nodiscard]] std::size_t crop_indices_into(const C& cloud, const Eigen::AlignedBox3f& box,
                                            std::span<std::uint32_t> out) {
  const std::size_t n = traits::size(cloud);
  if (out.size() < n) throw std::invalid_argument("gvla::crop_indices_into: out must hold size(cloud) entries");
  if (n > std::size_t{0xFFFFFFFFu}) throw std::invalid_argument("gvla::crop_indices_into: more than 2^32 points");
  if (n == 0) return 0;
  const float lo[3] = {box.min().x(), box.min().y(), box.min().z()};
  const float hi[3] = {box.max().x(), box.max().y(), box.max().z()};
  if constexpr (traits::has_packed_xyz<C>) {
    if (const float* xyz = traits::data(cloud)) return detail::crop_packed(xyz, n, lo, hi, out.data());
  }
  std::size_t count = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f p = traits::point(cloud, i);
    out[count] = static_cast<std::uint32_t>(i);
    count += detail::crop_inside(p.x(), p.y(), p.z(), lo, hi);
  }
  return count;
}

/// @brief Indices (original order) of the points inside the closed axis-aligned box.
/// The kernel of `crop_indices_into` writes into scratch of `size(cloud)` entries (left
/// unwritten, so only the pages of the kept indices are touched; freed on return), then
/// the result is copied to a vector of its exact size.
template <point_cloud_like C>
[[nodiscard]] std::vector<std::uint32_t> crop_indices(const C& cloud, const Eigen::AlignedBox3f& box) {
  const std::size_t n = traits::size(cloud);
  if (n > std::size_t{0xFFFFFFFFu}) throw std::invalid_argument("gvla::crop_indices: more than 2^32 points");
  index_vector scratch(n);  // index_vector does not zero
  const std::size_t k = crop_indices_into(cloud, box, std::span<std::uint32_t>(scratch));
  return std::vector<std::uint32_t>(scratch.begin(), scratch.begin() + static_cast<std::ptrdiff_t>(k));
}

/// @brief Indices (original order) of the points inside the closed oriented box (see file
/// doc for the exact test). @pre `box.T_frame_box.linear()` is a rotation.
template <point_cloud_like C>
[[nodiscard]] std::vector<std::uint32_t> crop_indices(const C& cloud, const oriented_box& box) {
  const std::size_t n = traits::size(cloud);
  if (n > std::size_t{0xFFFFFFFFu}) throw std::invalid_argument("gvla::crop_indices: more than 2^32 points");
  const Eigen::Matrix3f Rt = box.T_frame_box.linear().transpose();
  const Eigen::Vector3f t = box.T_frame_box.translation();
  const Eigen::Vector3f h = box.half_extents;
  std::vector<std::uint32_t> out(n);
  std::size_t count = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f q = Rt * (traits::point(cloud, i) - t);
    const unsigned in = static_cast<unsigned>(std::abs(q.x()) <= h.x()) & static_cast<unsigned>(std::abs(q.y()) <= h.y()) &
                        static_cast<unsigned>(std::abs(q.z()) <= h.z());
    out[count] = static_cast<std::uint32_t>(i);
    count += in;
  }
  out.resize(count);
  return out;
}

/// @brief A new cloud with the points inside the closed box, in original order, keeping
/// the `rgb` and `pixel_index` channels. @pre `cloud.consistent()` (else `std::invalid_argument`).
/// The kept indices first (the kernel of `crop_indices_into`, into scratch of `size(cloud)`
/// entries left unwritten and freed on return), then each channel allocated once at its
/// exact size and gathered (no growth, no reallocation copies).
[[nodiscard]] GVLA_INLINE point_cloud crop(const point_cloud& cloud, const Eigen::AlignedBox3f& box)
#if GVLA_HEADER_BODIES
{
  if (!cloud.consistent()) throw std::invalid_argument("gvla::crop: cloud channels differ in size");
  if (cloud.size() > std::size_t{0xFFFFFFFFu}) throw std::invalid_argument("gvla::crop: more than 2^32 points");
  index_vector idx(cloud.size());  // index_vector does not zero
  const std::size_t k = crop_indices_into(cloud, box, std::span<std::uint32_t>(idx));
  point_cloud out;
  out.xyz.resize(k);  // Eigen::Vector3f's default constructor writes nothing
  if (k != 0) {
    // 16-byte copies (one load, one store per point): the 4 bytes past point idx[j] are
    // in the cloud (idx[j] < idx[k - 1]), the 4 written past point j are point j + 1's
    // first coordinate, rewritten next; the last point is copied alone.
    const float* src = cloud.xyz.front().data();
    float* dst = out.xyz.front().data();
    for (std::size_t j = 0; j + 1 < k; ++j) std::memcpy(dst + 3 * j, src + 3 * std::size_t{idx[j]}, 16);
    out.xyz[k - 1] = cloud.xyz[idx[k - 1]];
  }
  if (cloud.has_rgb()) {
    out.rgb.resize(k);
    for (std::size_t j = 0; j < k; ++j) out.rgb[j] = cloud.rgb[idx[j]];
  }
  if (cloud.has_pixel_index()) {
    out.pixel_index.resize(k);
    for (std::size_t j = 0; j < k; ++j) out.pixel_index[j] = cloud.pixel_index[idx[j]];
  }
  return out;
}
#else
;
#endif

/// @brief As above, for an oriented box.
[[nodiscard]] inline point_cloud crop(const point_cloud& cloud, const oriented_box& box) {
  if (!cloud.consistent()) throw std::invalid_argument("gvla::crop: cloud channels differ in size");
  return cloud.select(crop_indices(cloud, box));
}

}  // namespace gvla
