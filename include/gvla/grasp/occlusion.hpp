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
#include "gvla/core/cpu_features.hpp"
#include "gvla/core/image.hpp"
#include "gvla/grasp/gripper.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string_view>
#include <type_traits>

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

namespace detail {

/// @brief What a row of samples needs besides its start and step: the projection, the image
/// size and the margin.
struct occlusion_row_consts {
  double fx, fy, cx, cy, width, height, margin;
};

/// @brief The counts of one row of `n` samples `p_k = pij + k dK` (k = 0..n-1), added to
/// `counts` (outside, unobserved, occluded): the classes of the file doc, sample by sample.
template <class DepthT>
inline void occluded_row_scalar(const Eigen::Vector3d& pij, const Eigen::Vector3d& dK, int n,
                                const occlusion_row_consts& c, const depth_view<DepthT>& depth,
                                std::size_t counts[3]) noexcept {
  std::size_t outside = 0, unobserved = 0, occluded = 0;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d p = pij + static_cast<double>(k) * dK;
    const bool front = p.z() > 0.0;
    const double inv_z = 1.0 / (front ? p.z() : 1.0);  // no division by zero or by a negative depth
    // The containing pixel (camera.hpp's convention), without allocating on misses.
    const double u = round_half_up(c.fx * p.x() * inv_z + c.cx);
    const double v = round_half_up(c.fy * p.y() * inv_z + c.cy);
    const bool on_image = front & (u >= 0.0) & (v >= 0.0) & (u < c.width) & (v < c.height);
    float d = 0.0f;
    if (on_image) d = depth.metres(static_cast<int>(u), static_cast<int>(v));
    const bool observed = d > 0.0f;
    outside += !on_image;
    unobserved += on_image & !observed;
    occluded += on_image & observed & (p.z() > static_cast<double>(d) + c.margin);
  }
  counts[0] += outside;
  counts[1] += unobserved;
  counts[2] += occluded;
}

#if GVLA_DETAIL_X86_DISPATCH
/// @brief `round_half_up` of four doubles.
[[GVLA_DETAIL_AVX2_KERNEL, gnu::always_inline]] inline __m256d round_half_up_avx2(__m256d u, __m256d half, __m256d one) noexcept {
  const __m256d f = _mm256_floor_pd(u);
  return _mm256_add_pd(f, _mm256_and_pd(_mm256_cmp_pd(_mm256_sub_pd(u, f), half, _CMP_GE_OQ), one));
}

/// @brief `occluded_row_scalar` with the projection of four samples at a time (AVX2): the
/// same operations in the same order on each lane (no fused multiply-add), so the same pixel
/// and class for every sample; the depth reads and counts stay per sample.
template <class DepthT>
[[GVLA_DETAIL_AVX2_KERNEL]] inline void occluded_row_avx2(
    const Eigen::Vector3d& pij, const Eigen::Vector3d& dK, int n, const occlusion_row_consts& c,
    const depth_view<DepthT>& depth, std::size_t counts[3]) noexcept {
  const __m256d px = _mm256_set1_pd(pij.x()), py = _mm256_set1_pd(pij.y()), pz = _mm256_set1_pd(pij.z());
  const __m256d dx = _mm256_set1_pd(dK.x()), dy = _mm256_set1_pd(dK.y()), dz = _mm256_set1_pd(dK.z());
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0), half = _mm256_set1_pd(0.5);
  const __m256d fx = _mm256_set1_pd(c.fx), fy = _mm256_set1_pd(c.fy), cx = _mm256_set1_pd(c.cx), cy = _mm256_set1_pd(c.cy);
  const __m256d w = _mm256_set1_pd(c.width), h = _mm256_set1_pd(c.height), four = _mm256_set1_pd(4.0);
  const __m256d margin = _mm256_set1_pd(c.margin);
  const __m128 scale = _mm_set1_ps(depth.depth_scale()), inf = _mm_set1_ps(std::numeric_limits<float>::infinity());
  auto bit_count4 = [](int b) noexcept { return (b & 1) + ((b >> 1) & 1) + ((b >> 2) & 1) + ((b >> 3) & 1); };
  std::size_t outside = 0, unobserved = 0, occluded = 0;
  __m256d kk = _mm256_setr_pd(0.0, 1.0, 2.0, 3.0);
  for (int k = 0; k < n; k += 4) {
    const __m256d x = _mm256_add_pd(px, _mm256_mul_pd(kk, dx));
    const __m256d y = _mm256_add_pd(py, _mm256_mul_pd(kk, dy));
    const __m256d z = _mm256_add_pd(pz, _mm256_mul_pd(kk, dz));
    const __m256d front = _mm256_cmp_pd(z, zero, _CMP_GT_OQ);
    const __m256d inv_z = _mm256_div_pd(one, _mm256_blendv_pd(one, z, front));
    const __m256d u = round_half_up_avx2(_mm256_add_pd(_mm256_mul_pd(_mm256_mul_pd(fx, x), inv_z), cx), half, one);
    const __m256d v = round_half_up_avx2(_mm256_add_pd(_mm256_mul_pd(_mm256_mul_pd(fy, y), inv_z), cy), half, one);
    const __m256d on = _mm256_and_pd(
        _mm256_and_pd(front, _mm256_and_pd(_mm256_cmp_pd(u, zero, _CMP_GE_OQ), _mm256_cmp_pd(v, zero, _CMP_GE_OQ))),
        _mm256_and_pd(_mm256_cmp_pd(u, w, _CMP_LT_OQ), _mm256_cmp_pd(v, h, _CMP_LT_OQ)));
    // Off-image lanes convert 0 (their coordinates may not fit an int).
    alignas(16) int ui[4], vi[4];
    _mm_store_si128(reinterpret_cast<__m128i*>(ui), _mm256_cvttpd_epi32(_mm256_and_pd(u, on)));
    _mm_store_si128(reinterpret_cast<__m128i*>(vi), _mm256_cvttpd_epi32(_mm256_and_pd(v, on)));
    const int lanes = std::min(4, n - k);
    const int on_bits = _mm256_movemask_pd(on) & ((1 << lanes) - 1);
    // The stored values of the on-image lanes, then their metres as `depth_view::metres`
    // computes them (v / scale, none at a float scale of 1; observed: > 0 and finite, which
    // is what its NaN for an invalid value means to the count).
    auto raw = [&](int l) noexcept {
      return ((on_bits >> l) & 1) != 0 ? static_cast<float>(depth.pixels()(ui[l], vi[l])) : 0.0f;
    };
    __m128 m = _mm_setr_ps(raw(0), raw(1), raw(2), raw(3));
    if (!(std::is_same_v<DepthT, float> && depth.depth_scale() == 1.0f)) m = _mm_div_ps(m, scale);
    const int observed_bits =
        _mm_movemask_ps(_mm_and_ps(_mm_cmpgt_ps(m, _mm_setzero_ps()), _mm_cmplt_ps(m, inf))) & on_bits;
    const int behind_bits = _mm256_movemask_pd(_mm256_cmp_pd(z, _mm256_add_pd(_mm256_cvtps_pd(m), margin), _CMP_GT_OQ));
    outside += static_cast<std::size_t>(lanes - bit_count4(on_bits));
    unobserved += static_cast<std::size_t>(bit_count4(on_bits & ~observed_bits));
    occluded += static_cast<std::size_t>(bit_count4(observed_bits & behind_bits));
    kk = _mm256_add_pd(kk, four);
  }
  counts[0] += outside;
  counts[1] += unobserved;
  counts[2] += occluded;
}
#endif

#if GVLA_DETAIL_AVX512
/// The target of the AVX-512 occlusion kernel and its helpers.
#define GVLA_DETAIL_OCCLUSION_AVX512 "avx512f,avx512bw,avx512dq,avx512vl,popcnt"

/// @brief `v`, opaque to the optimiser: a product passed through this is never contracted
/// into a fused multiply-add (the AVX-512 target brings FMA; the counts must equal the
/// portable kernel's).
[[gnu::always_inline, gnu::target(GVLA_DETAIL_OCCLUSION_AVX512)]] inline __m512d occlusion_nc(__m512d v) noexcept {
  __asm__("" : "+v"(v));
  return v;
}

/// @brief `round_half_up` of eight doubles.
[[gnu::always_inline, gnu::target(GVLA_DETAIL_OCCLUSION_AVX512)]] inline __m512d round_half_up_avx512(
    __m512d u, __m512d half, __m512d one) noexcept {
  const __m512d f = _mm512_roundscale_pd(u, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
  return _mm512_mask_add_pd(f, _mm512_cmp_pd_mask(_mm512_sub_pd(u, f), half, _CMP_GE_OQ), f, one);
}

/// @brief `occluded_row_avx2` with eight samples at a time (AVX-512 F/DQ/VL): the same
/// operations in the same order on each lane, the last step masked to the row. Float depth
/// is read with a masked gather (off-image and past-the-row lanes read nothing) when every
/// pixel's element offset fits an `int`; otherwise, and for `uint16` depth, per sample.
template <class DepthT>
[[gnu::target(GVLA_DETAIL_OCCLUSION_AVX512), GVLA_DETAIL_NO_FP_CONTRACT]] inline void
occluded_row_avx512(const Eigen::Vector3d& pij, const Eigen::Vector3d& dK, int n, const occlusion_row_consts& c,
                    const depth_view<DepthT>& depth, std::size_t counts[3]) noexcept {
  const __m512d px = _mm512_set1_pd(pij.x()), py = _mm512_set1_pd(pij.y()), pz = _mm512_set1_pd(pij.z());
  const __m512d dx = _mm512_set1_pd(dK.x()), dy = _mm512_set1_pd(dK.y()), dz = _mm512_set1_pd(dK.z());
  const __m512d zero = _mm512_setzero_pd(), one = _mm512_set1_pd(1.0), half = _mm512_set1_pd(0.5);
  const __m512d fx = _mm512_set1_pd(c.fx), fy = _mm512_set1_pd(c.fy), cx = _mm512_set1_pd(c.cx), cy = _mm512_set1_pd(c.cy);
  const __m512d w = _mm512_set1_pd(c.width), h = _mm512_set1_pd(c.height), eight = _mm512_set1_pd(8.0);
  const __m512d margin = _mm512_set1_pd(c.margin);
  const __m256 scale = _mm256_set1_ps(depth.depth_scale()), inf = _mm256_set1_ps(std::numeric_limits<float>::infinity());
  const bool divide = !(std::is_same_v<DepthT, float> && depth.depth_scale() == 1.0f);
  const image_view<DepthT>& img = depth.pixels();
  const std::ptrdiff_t stride = img.row_stride_bytes() / static_cast<std::ptrdiff_t>(sizeof(DepthT));
  bool gather = false;
  if constexpr (std::is_same_v<DepthT, float>)
    gather = static_cast<double>(stride) * static_cast<double>(img.height()) < 2147483647.0;
  const __m256i stride8 = _mm256_set1_epi32(static_cast<int>(gather ? stride : 0));
  std::size_t outside = 0, unobserved = 0, occluded = 0;
  __m512d kk = _mm512_setr_pd(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0);
  for (int k = 0; k < n; k += 8) {
    const int lanes = std::min(8, n - k);
    const auto live = static_cast<__mmask8>((1u << lanes) - 1u);
    const __m512d x = _mm512_add_pd(px, occlusion_nc(_mm512_mul_pd(kk, dx)));
    const __m512d y = _mm512_add_pd(py, occlusion_nc(_mm512_mul_pd(kk, dy)));
    const __m512d z = _mm512_add_pd(pz, occlusion_nc(_mm512_mul_pd(kk, dz)));
    const __mmask8 front = _mm512_cmp_pd_mask(z, zero, _CMP_GT_OQ);
    const __m512d inv_z = _mm512_div_pd(one, _mm512_mask_blend_pd(front, one, z));
    const __m512d fx_x = occlusion_nc(_mm512_mul_pd(fx, x)), fy_y = occlusion_nc(_mm512_mul_pd(fy, y));
    const __m512d u = round_half_up_avx512(_mm512_add_pd(occlusion_nc(_mm512_mul_pd(fx_x, inv_z)), cx), half, one);
    const __m512d v = round_half_up_avx512(_mm512_add_pd(occlusion_nc(_mm512_mul_pd(fy_y, inv_z)), cy), half, one);
    const __mmask8 on = static_cast<__mmask8>(
        live & front & _mm512_cmp_pd_mask(u, zero, _CMP_GE_OQ) & _mm512_cmp_pd_mask(v, zero, _CMP_GE_OQ) &
        _mm512_cmp_pd_mask(u, w, _CMP_LT_OQ) & _mm512_cmp_pd_mask(v, h, _CMP_LT_OQ));
    // Off-image lanes convert 0 (their coordinates may not fit an int).
    const __m256i ui = _mm512_cvttpd_epi32(_mm512_maskz_mov_pd(on, u));
    const __m256i vi = _mm512_cvttpd_epi32(_mm512_maskz_mov_pd(on, v));
    __m256 m;
    if (gather) {
      const __m256i at = _mm256_add_epi32(_mm256_mullo_epi32(vi, stride8), ui);
      m = _mm256_mmask_i32gather_ps(_mm256_setzero_ps(), on, at, reinterpret_cast<const float*>(img.data()), 4);
    } else {
      alignas(32) int uu[8], vv[8];
      _mm256_store_si256(reinterpret_cast<__m256i*>(uu), ui);
      _mm256_store_si256(reinterpret_cast<__m256i*>(vv), vi);
      auto raw = [&](int l) noexcept { return ((on >> l) & 1) != 0 ? static_cast<float>(img(uu[l], vv[l])) : 0.0f; };
      m = _mm256_setr_ps(raw(0), raw(1), raw(2), raw(3), raw(4), raw(5), raw(6), raw(7));
    }
    // Their metres as `depth_view::metres` computes them; observed: > 0 and finite.
    if (divide) m = _mm256_div_ps(m, scale);
    const __mmask8 observed = static_cast<__mmask8>(
        on & _mm256_cmp_ps_mask(m, _mm256_setzero_ps(), _CMP_GT_OQ) & _mm256_cmp_ps_mask(m, inf, _CMP_LT_OQ));
    const __mmask8 behind = _mm512_cmp_pd_mask(z, _mm512_add_pd(_mm512_cvtps_pd(m), margin), _CMP_GT_OQ);
    outside += static_cast<std::size_t>(lanes - __builtin_popcount(on));
    unobserved += static_cast<std::size_t>(__builtin_popcount(on & ~observed & 0xFFu));
    occluded += static_cast<std::size_t>(__builtin_popcount(observed & behind));
    kk = _mm512_add_pd(kk, eight);
  }
  counts[0] += outside;
  counts[1] += unobserved;
  counts[2] += occluded;
}
#endif

/// @brief Which row kernel `count_occluded_with` runs.
enum class occlusion_kernel : std::uint8_t {
  portable,  ///< `occluded_row_scalar`
  avx2,      ///< `occluded_row_avx2` when the CPU has AVX2, else portable
  best,      ///< the fastest the CPU has (AVX-512, AVX2, portable)
};

/// @brief `count_occluded` with the row kernel `kernel`. The same counts with every kernel
/// (tested).
template <class DepthT>
[[nodiscard]] occlusion_count count_occluded_with(const grasp_candidate& c, const parallel_jaw_gripper& gripper,
                                                  const depth_view<DepthT>& depth, const camera& cam,
                                                  const occlusion_settings& s, occlusion_kernel kernel) {
  occlusion_count n;
  const Eigen::Isometry3d T_camera_grasp = cam.T_world_camera.inverse() * c.T_world_grasp;
  const Eigen::Matrix3d R = T_camera_grasp.linear();
  const Eigen::Vector3d t = T_camera_grasp.translation();
  const pinhole& K = cam.intrinsics;
  const double cap = static_cast<double>(s.max_samples_per_axis);
  const occlusion_row_consts rc{K.fx, K.fy, K.cx, K.cy, static_cast<double>(depth.width()),
                                static_cast<double>(depth.height()), s.margin_m};
  [[maybe_unused]] bool avx2 = false, avx512 = false;
#if GVLA_DETAIL_X86_DISPATCH
  avx2 = kernel != occlusion_kernel::portable && cpu_has_avx2();
#endif
#if GVLA_DETAIL_AVX512
  avx512 = kernel == occlusion_kernel::best && cpu_has_avx512();
#endif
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
    // The rows run along the box axis with the most cells (z on a tie), so the vector
    // kernel's lanes are full more often (a palm is 20 cells across and 2 deep).
    const int row = cells[0] > cells[1] && cells[0] > cells[2] ? 0 : cells[1] > cells[2] ? 1 : 2;
    const int ia = row == 0 ? 1 : 0, ib = row == 2 ? 1 : 2;
    const Eigen::Vector3d p0 = R * (lo + 0.5 * step) + t;
    const Eigen::Vector3d dI = R.col(ia) * step[ia], dJ = R.col(ib) * step[ib], dK = R.col(row) * step[row];
    // Branch-free counts (the classes of the file doc): a sample's pixel is read only when
    // it is in front of the camera and on the image.
    std::size_t counts[3] = {0, 0, 0};
    for (int i = 0; i < cells[ia]; ++i)
      for (int j = 0; j < cells[ib]; ++j) {
        const Eigen::Vector3d pij = p0 + static_cast<double>(i) * dI + static_cast<double>(j) * dJ;
#if GVLA_DETAIL_AVX512
        if (avx512) {
          occluded_row_avx512(pij, dK, cells[row], rc, depth, counts);
          continue;
        }
#endif
#if GVLA_DETAIL_X86_DISPATCH
        if (avx2) {
          occluded_row_avx2(pij, dK, cells[row], rc, depth, counts);
          continue;
        }
#endif
        occluded_row_scalar(pij, dK, cells[row], rc, depth, counts);
      }
    n.outside += counts[0];
    n.unobserved += counts[1];
    n.occluded += counts[2];
  }
  return n;
}

}  // namespace detail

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
  return detail::count_occluded_with(c, gripper, depth, cam, s, detail::occlusion_kernel::best);
}

}  // namespace gvla
