// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Internal: the back-projection kernels behind `gvla/geometry/backproject.hpp`
/// (validated plan, per-pixel arithmetic, the baseline / AVX2 / AVX-512 span kernels, the
/// mask run scanners, the counting passes). Include the public header instead; the
/// contracts (valid depth, arithmetic, threading) are documented there.
///
/// Every kernel computes a point exactly as `lift_one` does (no FMA contraction in any
/// version), so all versions give bit-identical results.

#include "gvla/core/camera.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/cpu_features.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/geometry/detail/depth_validity.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

namespace gvla::detail {

/// @brief Everything the lift kernels need, validated.
struct lift_plan {
  int x0{0}, y0{0};    ///< first sampled pixel
  int nx{0}, ny{0};    ///< sampled columns / rows
  int stride{1};
  int width{0};        ///< full image width (for pixel indices)
  depth_range range{};
  float inv_scale{1.0f};  ///< metres = value * inv_scale
  float cx{0}, cy{0}, ifx{1}, ify{1};  ///< rx = (x - cx) * ifx
  bool world{false};
  float R[9]{1, 0, 0, 0, 1, 0, 0, 0, 1};  ///< column-major rotation (world frame)
  float t[3]{0, 0, 0};
  /// AVX-512 kernels: write the pixel indices with the memory-form compress store
  /// (`cpu_prefers_compress_store()`, set by `make_lift_plan`); the same output either way
  /// (it writes exactly the valid indices, the other form a full register at the running
  /// position). On Zen 5 it took the owning `backproject` at 640x480 from ~95 to ~70 us.
  bool compress_store{false};

  [[nodiscard]] std::size_t candidates() const noexcept {
    return static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  }
};

/// @brief Per-row constants: `p = z * (rx * a + b) + t` with `a = R.col(0)`,
/// `b = ry * R.col(1) + R.col(2)` (camera frame: `a = (1,0,0)`, `b = (0, ry, 1)`, `t = 0`).
struct row_consts {
  float ry{0};
  float b[3]{0, 0, 1};
};

[[nodiscard]] inline row_consts make_row_consts(const lift_plan& p, int y) noexcept {
  GVLA_DETAIL_FP_CONTRACT_OFF
  row_consts rc;
  rc.ry = (static_cast<float>(y) - p.cy) * p.ify;
  if (p.world)
    for (int i = 0; i < 3; ++i) rc.b[i] = rc.ry * p.R[3 + i] + p.R[6 + i];
  return rc;
}

/// @brief One point, computed exactly as the dense kernel does.
template <bool World>
[[gnu::always_inline]] inline void lift_one(const lift_plan& p, const row_consts& rc, float xf, float z,
                                            float* o) noexcept {
  GVLA_DETAIL_FP_CONTRACT_OFF
  const float rx = (xf - p.cx) * p.ifx;
  if constexpr (World) {
    o[0] = z * (rx * p.R[0] + rc.b[0]) + p.t[0];
    o[1] = z * (rx * p.R[1] + rc.b[1]) + p.t[1];
    o[2] = z * (rx * p.R[2] + rc.b[2]) + p.t[2];
  } else {
    o[0] = rx * z;
    o[1] = rc.ry * z;
    o[2] = z;
  }
}

/// @brief Dense span kernel: `count` pixels starting at `src` (element step `step`),
/// pixel x coordinates `x_first + i * step`. Writes every candidate unconditionally at
/// the running output position (overwritten when invalid), so `out` must have room for
/// `count` points (and `pix` for `count` indices when `WithPixel`). Returns the number of
/// valid points.
template <class DepthT, bool World, bool WithPixel>
[[gnu::always_inline]] inline std::size_t lift_span_body(const lift_plan& p, const row_consts& rc,
                                                         const DepthT* src, int count, int step, int x_first,
                                                         std::uint32_t pix_first, float* out,
                                                         std::uint32_t* pix) noexcept {
  GVLA_DETAIL_FP_CONTRACT_OFF
  constexpr int B = 16;
  std::size_t n = 0;
  const float lo = p.range.lo, hi = p.range.hi, inv_scale = p.inv_scale;
  int i = 0;
  for (; i + B <= count; i += B) {
    alignas(64) float X[B], Y[B], Z[B];
    alignas(64) std::uint32_t M[B];
    const DepthT* s = src + static_cast<std::ptrdiff_t>(i) * step;
    for (int k = 0; k < B; ++k) {
      const float z = static_cast<float>(s[static_cast<std::ptrdiff_t>(k) * step]) * inv_scale;
      const float xf = static_cast<float>(x_first + (i + k) * step);
      const float rx = (xf - p.cx) * p.ifx;
      if constexpr (World) {
        X[k] = z * (rx * p.R[0] + rc.b[0]) + p.t[0];
        Y[k] = z * (rx * p.R[1] + rc.b[1]) + p.t[1];
        Z[k] = z * (rx * p.R[2] + rc.b[2]) + p.t[2];
      } else {
        X[k] = rx * z;
        Y[k] = rc.ry * z;
        Z[k] = z;
      }
      M[k] = static_cast<std::uint32_t>(z > lo) & static_cast<std::uint32_t>(z < hi);
    }
    for (int k = 0; k < B; ++k) {
      float* o = out + 3 * n;
      o[0] = X[k];
      o[1] = Y[k];
      o[2] = Z[k];
      if constexpr (WithPixel) pix[n] = pix_first + static_cast<std::uint32_t>((i + k) * step);
      n += M[k];
    }
  }
  for (; i < count; ++i) {
    const float z = static_cast<float>(src[static_cast<std::ptrdiff_t>(i) * step]) * inv_scale;
    lift_one<World>(p, rc, static_cast<float>(x_first + i * step), z, out + 3 * n);
    if constexpr (WithPixel) pix[n] = pix_first + static_cast<std::uint32_t>(i * step);
    n += static_cast<std::size_t>(static_cast<std::uint32_t>(z > lo) & static_cast<std::uint32_t>(z < hi));
  }
  return n;
}

/// @brief Outcome of a capacity-bounded kernel run.
struct lift_outcome {
  std::size_t written{0};
  bool overflow{false};
};

/// @brief Safe (capacity-checked) span: used near the end of the output buffer.
template <class DepthT, bool World, bool WithPixel>
[[nodiscard]] inline bool lift_span_checked(const lift_plan& p, const row_consts& rc, const DepthT* src, int count,
                                            int step, int x_first, std::uint32_t pix_first, float* out,
                                            std::uint32_t* pix, std::size_t cap, std::size_t& n) noexcept {
  for (int i = 0; i < count; ++i) {
    const float z = static_cast<float>(src[static_cast<std::ptrdiff_t>(i) * step]) * p.inv_scale;
    if (!p.range(z)) continue;
    if (n >= cap) return false;
    lift_one<World>(p, rc, static_cast<float>(x_first + i * step), z, out + 3 * n);
    if constexpr (WithPixel) pix[n] = pix_first + static_cast<std::uint32_t>(i * step);
    ++n;
  }
  return true;
}

#if GVLA_DETAIL_X86_DISPATCH
/// @brief For each 8-bit lane mask, the lane indices of the set lanes first (3 bits each
/// would do; one byte each here), for the AVX2 left-packing permute.
[[nodiscard]] constexpr std::array<std::uint64_t, 256> make_compaction_table() noexcept {
  std::array<std::uint64_t, 256> t{};
  for (unsigned m = 0; m < 256; ++m) {
    std::uint64_t v = 0;
    unsigned k = 0;
    for (unsigned lane = 0; lane < 8; ++lane)
      if (m & (1u << lane)) v |= static_cast<std::uint64_t>(lane) << (8 * k++);
    for (unsigned lane = 0; k < 8; ++lane) v |= static_cast<std::uint64_t>(lane) << (8 * k++);  // filler
    t[m] = v;
  }
  return t;
}
inline constexpr std::array<std::uint64_t, 256> compaction_table = make_compaction_table();

/// @brief For each 8-bit lane mask, the three permutes that left-pack the set lanes of X,
/// Y and Z and interleave them to AoS in one step: `idx[m][ch][j] = c[perm_ch[j]]` with
/// `c` the packed lane order of `compaction_table[m]` and `perm_x = 0 3 6 1 4 7 2 5`,
/// `perm_y = 5 0 3 6 1 4 7 2`, `perm_z = 2 5 0 3 6 1 4 7`. Precomposed so the kernel loads
/// them instead of expanding and permuting the packed order (4 fewer shuffles per 8
/// pixels); dense images touch only a few entries (mostly `m = 0xFF`).
struct alignas(32) aos_pack_entry {
  std::int32_t idx[3][8];
};
[[nodiscard]] constexpr std::array<aos_pack_entry, 256> make_aos_pack_table() noexcept {
  constexpr int perm[3][8] = {{0, 3, 6, 1, 4, 7, 2, 5}, {5, 0, 3, 6, 1, 4, 7, 2}, {2, 5, 0, 3, 6, 1, 4, 7}};
  std::array<aos_pack_entry, 256> t{};
  for (unsigned m = 0; m < 256; ++m) {
    int c[8]{};
    int k = 0;
    for (int lane = 0; lane < 8; ++lane)
      if (m & (1u << lane)) c[k++] = lane;
    for (int lane = 0; k < 8; ++lane) c[k++] = lane;  // filler, as in compaction_table
    for (int ch = 0; ch < 3; ++ch)
      for (int j = 0; j < 8; ++j) t[m].idx[ch][j] = c[perm[ch][j]];
  }
  return t;
}
inline constexpr std::array<aos_pack_entry, 256> aos_pack_table = make_aos_pack_table();

/// @brief AVX2 span kernel for step 1 (same contract and same arithmetic as
/// `lift_span_body`): 8 pixels per step, valid lanes left-packed with one permute per
/// channel fused with the SoA -> AoS interleave, three unconditional 32-byte stores.
template <class DepthT, bool World, bool WithPixel>
[[gnu::target("avx2")]] inline std::size_t lift_span_avx2(
    const lift_plan& p, const row_consts& rc, const DepthT* src, int count, int x_first, std::uint32_t pix_first,
    float* out, std::uint32_t* pix) noexcept {
  std::size_t n = 0;
  const __m256 lo = _mm256_set1_ps(p.range.lo), hi = _mm256_set1_ps(p.range.hi);
  const __m256 inv_scale = _mm256_set1_ps(p.inv_scale);
  const __m256 cx = _mm256_set1_ps(p.cx), ifx = _mm256_set1_ps(p.ifx), ry = _mm256_set1_ps(rc.ry);
  const __m256 eight = _mm256_set1_ps(8.0f);
  __m256 xf = _mm256_add_ps(_mm256_set1_ps(static_cast<float>(x_first)), _mm256_setr_ps(0, 1, 2, 3, 4, 5, 6, 7));
  __m256i pv = _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(pix_first)), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  const __m256i eight_i = _mm256_set1_epi32(8);
  // AoS interleave (aos_pack_table): X' = x0 x3 x6 x1 x4 x7 x2 x5, Y' = y5 y0 y3 y6 y1 y4 y7 y2,
  // Z' = z2 z5 z0 z3 z6 z1 z4 z7 of the packed lanes; then out0/1/2 are two blends each.
  __m256 r0{}, r1{}, r2{}, tx{}, ty{}, tz{};
  if constexpr (World) {
    r0 = _mm256_set1_ps(p.R[0]);
    r1 = _mm256_set1_ps(p.R[1]);
    r2 = _mm256_set1_ps(p.R[2]);
    tx = _mm256_set1_ps(p.t[0]);
    ty = _mm256_set1_ps(p.t[1]);
    tz = _mm256_set1_ps(p.t[2]);
  }
  const __m256 b0 = _mm256_set1_ps(rc.b[0]), b1 = _mm256_set1_ps(rc.b[1]), b2 = _mm256_set1_ps(rc.b[2]);
  int i = 0;
  for (; i + 8 <= count; i += 8) {
    __m256 z;
    if constexpr (std::is_same_v<DepthT, float>) {
      z = _mm256_loadu_ps(src + i);
    } else {
      const __m128i raw = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + i));
      z = _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(raw));
    }
    z = _mm256_mul_ps(z, inv_scale);
    const __m256 valid = _mm256_and_ps(_mm256_cmp_ps(z, lo, _CMP_GT_OQ), _mm256_cmp_ps(z, hi, _CMP_LT_OQ));
    const unsigned m = static_cast<unsigned>(_mm256_movemask_ps(valid));
    const __m256 rx = _mm256_mul_ps(_mm256_sub_ps(xf, cx), ifx);
    __m256 X, Y, Z;
    if constexpr (World) {
      X = _mm256_add_ps(_mm256_mul_ps(z, _mm256_add_ps(_mm256_mul_ps(rx, r0), b0)), tx);
      Y = _mm256_add_ps(_mm256_mul_ps(z, _mm256_add_ps(_mm256_mul_ps(rx, r1), b1)), ty);
      Z = _mm256_add_ps(_mm256_mul_ps(z, _mm256_add_ps(_mm256_mul_ps(rx, r2), b2)), tz);
    } else {
      X = _mm256_mul_ps(rx, z);
      Y = _mm256_mul_ps(ry, z);
      Z = z;
    }
    const aos_pack_entry& e = aos_pack_table[m];
    const __m256 Xp = _mm256_permutevar8x32_ps(X, _mm256_load_si256(reinterpret_cast<const __m256i*>(e.idx[0])));
    const __m256 Yp = _mm256_permutevar8x32_ps(Y, _mm256_load_si256(reinterpret_cast<const __m256i*>(e.idx[1])));
    const __m256 Zp = _mm256_permutevar8x32_ps(Z, _mm256_load_si256(reinterpret_cast<const __m256i*>(e.idx[2])));
    // out0: X' at {0,3,6}, Y' at {1,4,7}, Z' at {2,5}
    const __m256 o0 = _mm256_blend_ps(_mm256_blend_ps(Xp, Yp, 0x92), Zp, 0x24);
    // out1: X' at {1,4,7}, Y' at {2,5}, Z' at {0,3,6}
    const __m256 o1 = _mm256_blend_ps(_mm256_blend_ps(Xp, Yp, 0x24), Zp, 0x49);
    // out2: X' at {2,5}, Y' at {0,3,6}, Z' at {1,4,7}
    const __m256 o2 = _mm256_blend_ps(_mm256_blend_ps(Xp, Yp, 0x49), Zp, 0x92);
    float* o = out + 3 * n;
    _mm256_storeu_ps(o, o0);
    _mm256_storeu_ps(o + 8, o1);
    _mm256_storeu_ps(o + 16, o2);
    if constexpr (WithPixel) {
      const __m256i c = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(static_cast<long long>(compaction_table[m])));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(pix + n), _mm256_permutevar8x32_epi32(pv, c));
    }
    n += static_cast<std::size_t>(__builtin_popcount(m));
    xf = _mm256_add_ps(xf, eight);
    pv = _mm256_add_epi32(pv, eight_i);
  }
  for (; i < count; ++i) {
    const float z = static_cast<float>(src[i]) * p.inv_scale;
    lift_one<World>(p, rc, static_cast<float>(x_first + i), z, out + 3 * n);
    if constexpr (WithPixel) pix[n] = pix_first + static_cast<std::uint32_t>(i);
    n += static_cast<std::size_t>(static_cast<std::uint32_t>(z > p.range.lo) & static_cast<std::uint32_t>(z < p.range.hi));
  }
  return n;
}
#endif

#if GVLA_DETAIL_AVX512
/// @brief The two `permutex2var` index vectors per output register that interleave 16
/// packed X, Y, Z lanes to 48 AoS floats: `xy[c]` takes x (0..15) / y (16..31) slots,
/// `z[c]` keeps those (0..15) and takes z (16..31).
struct aos16_index {
  std::int32_t xy[3][16];
  std::int32_t z[3][16];
};
[[nodiscard]] constexpr aos16_index make_aos16_index() noexcept {
  aos16_index t{};
  for (int c = 0; c < 3; ++c)
    for (int j = 0; j < 16; ++j) {
      const int g = 16 * c + j, point = g / 3, comp = g % 3;
      t.xy[c][j] = comp == 0 ? point : comp == 1 ? 16 + point : 0;
      t.z[c][j] = comp == 2 ? 16 + point : j;
    }
  return t;
}
inline constexpr aos16_index aos16 = make_aos16_index();

#define GVLA_DETAIL_AVX512_TARGET "avx512f,avx512bw,avx512dq,avx512vl"

/// @brief `v`, opaque to the optimiser: GCC's AVX-512 targets enable FMA, and a product
/// passed through this is never contracted into a fused multiply-add (results must equal
/// the baseline's bit for bit).
[[gnu::always_inline, gnu::target(GVLA_DETAIL_AVX512_TARGET)]] inline __m512 no_contract(__m512 v) noexcept {
  __asm__("" : "+v"(v));
  return v;
}

/// @brief The last 1..15 pixels of a step-1 span for the AVX-512 kernel: one masked load
/// (nothing past the span is read), the same arithmetic, and stores of exactly the valid
/// points. Cheaper than the AVX2 kernel's set-up for a few pixels, which a masked lift
/// pays once per run of set pixels.
template <class DepthT, bool World, bool WithPixel>
[[gnu::target(GVLA_DETAIL_AVX512_TARGET), GVLA_DETAIL_NO_FP_CONTRACT]] inline std::size_t
lift_tail_avx512(const lift_plan& p, const row_consts& rc, const DepthT* src, int count, int x_first,
                 std::uint32_t pix_first, float* out, std::uint32_t* pix) noexcept {
  const auto lanes = static_cast<__mmask16>((1u << count) - 1u);
  __m512 z;
  if constexpr (std::is_same_v<DepthT, float>) {
    z = _mm512_maskz_loadu_ps(lanes, src);
  } else {
    z = _mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_maskz_cvtepu16_epi32(0xFFFF, _mm256_maskz_loadu_epi16(lanes, src)));
  }
  z = _mm512_mul_ps(z, _mm512_set1_ps(p.inv_scale));
  const __mmask16 k = _mm512_mask_cmp_ps_mask(_mm512_mask_cmp_ps_mask(lanes, z, _mm512_set1_ps(p.range.lo), _CMP_GT_OQ),
                                              z, _mm512_set1_ps(p.range.hi), _CMP_LT_OQ);
  const __m512 xf = _mm512_add_ps(_mm512_set1_ps(static_cast<float>(x_first)),
                                  _mm512_setr_ps(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15));
  const __m512 rx = _mm512_mul_ps(_mm512_sub_ps(xf, _mm512_set1_ps(p.cx)), _mm512_set1_ps(p.ifx));
  // Per lane: X, Y, Z as `lift_one` computes them (no contraction), then packed.
  __m512 c[3];
  if constexpr (World) {
#pragma GCC unroll 3
    for (int r = 0; r < 3; ++r) {
      const __m512 dir = _mm512_add_ps(no_contract(_mm512_mul_ps(rx, _mm512_set1_ps(p.R[r]))), _mm512_set1_ps(rc.b[r]));
      c[r] = _mm512_maskz_compress_ps(k, _mm512_add_ps(no_contract(_mm512_mul_ps(z, dir)), _mm512_set1_ps(p.t[r])));
    }
  } else {
    c[2] = _mm512_maskz_compress_ps(k, z);
    c[0] = _mm512_mul_ps(_mm512_maskz_compress_ps(k, rx), c[2]);
    c[1] = _mm512_mul_ps(_mm512_set1_ps(rc.ry), c[2]);
  }
  const unsigned cnt = static_cast<unsigned>(__builtin_popcount(static_cast<unsigned>(k))), floats = 3 * cnt;
#pragma GCC unroll 3
  for (unsigned j = 0; j < 3; ++j) {
    const __m512 v = _mm512_permutex2var_ps(_mm512_permutex2var_ps(c[0], _mm512_loadu_si512(aos16.xy[j]), c[1]),
                                            _mm512_loadu_si512(aos16.z[j]), c[2]);
    const unsigned have = floats > 16 * j ? std::min(16u, floats - 16 * j) : 0u;
    _mm512_mask_storeu_ps(out + 16 * j, static_cast<__mmask16>((1u << have) - 1u), v);
  }
  if constexpr (WithPixel) {
    const __m512i pv = _mm512_add_epi32(_mm512_set1_epi32(static_cast<int>(pix_first)),
                                        _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15));
    _mm512_mask_storeu_epi32(pix, static_cast<__mmask16>((1u << cnt) - 1u), _mm512_maskz_compress_epi32(k, pv));
  }
  return cnt;
}

/// @brief AVX-512 span kernel for step 1 or 2 (same contract and arithmetic as
/// `lift_span_body`): 16 pixels per step, valid lanes left-packed with `vcompressps` /
/// `vpcompressd`, interleaved to AoS with two two-source permutes per output register,
/// three stores. In the camera frame the depths and the rays are packed and X and Y are
/// computed from the packed lanes (the same products of the same values, so the same
/// bits), one compress fewer than packing X, Y and Z; on Zen 5 a compress costs more than
/// the products, and the step-1 kernel went from 285 to about 190 ps per pixel. In the
/// world frame the points are computed first and X, Y, Z packed (the longer arithmetic
/// behind the packing measured no faster there). At step 2 the even pixels of 32 are
/// picked from two loads (a block runs only when the pixel after its last is in the span,
/// so nothing past it is read).
template <class DepthT, bool World, bool WithPixel, bool CompressStore = false>
[[gnu::target(GVLA_DETAIL_AVX512_TARGET), GVLA_DETAIL_NO_FP_CONTRACT]] inline std::size_t
lift_span_avx512(const lift_plan& p, const row_consts& rc, const DepthT* src, int count, int step, int x_first,
                 std::uint32_t pix_first, float* out, std::uint32_t* pix) noexcept {
  std::size_t n = 0;
  const __m512 lo = _mm512_set1_ps(p.range.lo), hi = _mm512_set1_ps(p.range.hi);
  const __m512 inv_scale = _mm512_set1_ps(p.inv_scale);
  const __m512 cx = _mm512_set1_ps(p.cx), ifx = _mm512_set1_ps(p.ifx), ry = _mm512_set1_ps(rc.ry);
  const __m512 sixteen = _mm512_set1_ps(static_cast<float>(16 * step));
  const __m512i lane = _mm512_mullo_epi32(_mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
                                          _mm512_set1_epi32(step));
  __m512 xf = _mm512_add_ps(_mm512_set1_ps(static_cast<float>(x_first)), _mm512_maskz_cvtepi32_ps(0xFFFF, lane));
  __m512i pv = _mm512_add_epi32(_mm512_set1_epi32(static_cast<int>(pix_first)), lane);
  const __m512i sixteen_i = _mm512_set1_epi32(16 * step);
  const __m512i evens = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
  // Written out, not looped: at -O2 GCC 12 keeps a loop over three vectors rolled (the
  // indices then live in memory), and the kernel ran 1.2-1.5x slower than at -O3.
  const __m512i ixy0 = _mm512_loadu_si512(aos16.xy[0]), ixy1 = _mm512_loadu_si512(aos16.xy[1]),
                ixy2 = _mm512_loadu_si512(aos16.xy[2]);
  const __m512i iz0 = _mm512_loadu_si512(aos16.z[0]), iz1 = _mm512_loadu_si512(aos16.z[1]),
                iz2 = _mm512_loadu_si512(aos16.z[2]);
  __m512 r0{}, r1{}, r2{}, tx{}, ty{}, tz{};
  if constexpr (World) {
    r0 = _mm512_set1_ps(p.R[0]);
    r1 = _mm512_set1_ps(p.R[1]);
    r2 = _mm512_set1_ps(p.R[2]);
    tx = _mm512_set1_ps(p.t[0]);
    ty = _mm512_set1_ps(p.t[1]);
    tz = _mm512_set1_ps(p.t[2]);
  }
  const __m512 b0 = _mm512_set1_ps(rc.b[0]), b1 = _mm512_set1_ps(rc.b[1]), b2 = _mm512_set1_ps(rc.b[2]);
  int i = 0;
  const int block_end = step == 1 ? count : count - 1;  // step 2 reads one pixel past the block
  for (; i + 16 <= block_end; i += 16) {
    __m512 z;
    if constexpr (std::is_same_v<DepthT, float>) {
      if (step == 1) {
        z = _mm512_loadu_ps(src + i);
      } else {
        const float* s2 = src + 2 * static_cast<std::ptrdiff_t>(i);
        z = _mm512_permutex2var_ps(_mm512_loadu_ps(s2), evens, _mm512_loadu_ps(s2 + 16));
      }
    } else {
      // The maskz forms: GCC 12's plain forms trip -Wuninitialized on their undefined source.
      __m256i raw;
      if (step == 1) {
        raw = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(src + i));
      } else {
        // 32 values; the low half of each 32-bit pair is the even pixel (little endian).
        const __m512i both = _mm512_loadu_si512(src + 2 * static_cast<std::ptrdiff_t>(i));
        raw = _mm512_maskz_cvtepi32_epi16(0xFFFF, both);
      }
      z = _mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_maskz_cvtepu16_epi32(0xFFFF, raw));
    }
    z = _mm512_mul_ps(z, inv_scale);
    const __mmask16 k = _mm512_mask_cmp_ps_mask(_mm512_cmp_ps_mask(z, lo, _CMP_GT_OQ), z, hi, _CMP_LT_OQ);
    const __m512 rx = _mm512_mul_ps(_mm512_sub_ps(xf, cx), ifx);
    __m512 X, Y, Z;
    if constexpr (World) {
      X = _mm512_add_ps(no_contract(_mm512_mul_ps(z, _mm512_add_ps(no_contract(_mm512_mul_ps(rx, r0)), b0))), tx);
      Y = _mm512_add_ps(no_contract(_mm512_mul_ps(z, _mm512_add_ps(no_contract(_mm512_mul_ps(rx, r1)), b1))), ty);
      Z = _mm512_add_ps(no_contract(_mm512_mul_ps(z, _mm512_add_ps(no_contract(_mm512_mul_ps(rx, r2)), b2))), tz);
      X = _mm512_maskz_compress_ps(k, X);
      Y = _mm512_maskz_compress_ps(k, Y);
      Z = _mm512_maskz_compress_ps(k, Z);
    } else {
      Z = _mm512_maskz_compress_ps(k, z);
      const __m512 rxc = _mm512_maskz_compress_ps(k, rx);
      X = _mm512_mul_ps(rxc, Z);
      Y = _mm512_mul_ps(ry, Z);
    }
    float* o = out + 3 * n;
    _mm512_storeu_ps(o, _mm512_permutex2var_ps(_mm512_permutex2var_ps(X, ixy0, Y), iz0, Z));
    _mm512_storeu_ps(o + 16, _mm512_permutex2var_ps(_mm512_permutex2var_ps(X, ixy1, Y), iz1, Z));
    _mm512_storeu_ps(o + 32, _mm512_permutex2var_ps(_mm512_permutex2var_ps(X, ixy2, Y), iz2, Z));
    if constexpr (WithPixel) {
      // Exactly the valid indices (Zen 5), or a full register at the running position.
      if constexpr (CompressStore) _mm512_mask_compressstoreu_epi32(pix + n, k, pv);
      else _mm512_storeu_si512(pix + n, _mm512_maskz_compress_epi32(k, pv));
      pv = _mm512_add_epi32(pv, sixteen_i);
    }
    n += static_cast<std::size_t>(__builtin_popcount(static_cast<unsigned>(k)));
    xf = _mm512_add_ps(xf, sixteen);
  }
  // The rest (fewer than 16): at step 2 with the baseline's arithmetic, at step 1 with one
  // masked block; both the same arithmetic. Skipped outright when there is none.
  if (i == count) return n;
  if (step != 1)
    return n + lift_span_body<DepthT, World, WithPixel>(p, rc, src + static_cast<std::ptrdiff_t>(i) * step, count - i, step,
                                                        x_first + i * step, pix_first + static_cast<std::uint32_t>(i * step),
                                                        out + 3 * n, WithPixel ? pix + n : pix);
  return n + lift_tail_avx512<DepthT, World, WithPixel>(p, rc, src + i, count - i, x_first + i,
                                                        pix_first + static_cast<std::uint32_t>(i), out + 3 * n,
                                                        WithPixel ? pix + n : pix);
}
#endif

/// @brief Runs one span with the unchecked kernel when it fits, else the checked one.
template <class DepthT, bool World, bool WithPixel, bool Avx2, bool Avx512 = false, bool CompressStore = false>
[[gnu::always_inline]] inline bool lift_span_any(const lift_plan& p, const row_consts& rc, const DepthT* src,
                                                 int count, int step, int x_first, std::uint32_t pix_first,
                                                 float* out, std::uint32_t* pix, std::size_t cap,
                                                 std::size_t& n) noexcept {
  if (n + static_cast<std::size_t>(count) <= cap) {
#if GVLA_DETAIL_X86_DISPATCH
#if GVLA_DETAIL_AVX512
    if constexpr (Avx512) {
      if (step <= 2) {
        n += lift_span_avx512<DepthT, World, WithPixel, CompressStore>(p, rc, src, count, step, x_first, pix_first, out + 3 * n,
                                                        WithPixel ? pix + n : pix);
        return true;
      }
    } else
#endif
    if constexpr (Avx2) {
      if (step == 1) {
        n += lift_span_avx2<DepthT, World, WithPixel>(p, rc, src, count, x_first, pix_first, out + 3 * n,
                                                      WithPixel ? pix + n : pix);
        return true;
      }
    }
#endif
    n += lift_span_body<DepthT, World, WithPixel>(p, rc, src, count, step, x_first, pix_first, out + 3 * n,
                                                  WithPixel ? pix + n : pix);
    return true;
  }
  return lift_span_checked<DepthT, World, WithPixel>(p, rc, src, count, step, x_first, pix_first, out, pix, cap, n);
}

/// @brief The whole dense (unmasked) lift.
template <class DepthT, bool World, bool WithPixel, bool Avx2, bool Avx512 = false, bool CompressStore = false>
[[gnu::always_inline]] inline lift_outcome lift_dense_body(const lift_plan& p, const image_view<DepthT>& img,
                                                           float* out, std::uint32_t* pix,
                                                           std::size_t cap) noexcept {
  std::size_t n = 0;
  for (int j = 0; j < p.ny; ++j) {
    const int y = p.y0 + j * p.stride;
    const row_consts rc = make_row_consts(p, y);
    const DepthT* src = img.row(y) + p.x0;
    const std::uint32_t pix0 = static_cast<std::uint32_t>(y) * static_cast<std::uint32_t>(p.width) +
                               static_cast<std::uint32_t>(p.x0);
    if (!lift_span_any<DepthT, World, WithPixel, Avx2, Avx512, CompressStore>(p, rc, src, p.nx, p.stride, p.x0, pix0, out, pix,
                                                               cap, n))
      return {n, true};
  }
  return {n, false};
}

template <class DepthT, bool World, bool WithPixel>
[[nodiscard]] inline lift_outcome lift_dense_default(const lift_plan& p, const image_view<DepthT>& img, float* out,
                                                     std::uint32_t* pix, std::size_t cap) noexcept {
  return lift_dense_body<DepthT, World, WithPixel, false>(p, img, out, pix, cap);
}

#if GVLA_DETAIL_X86_DISPATCH
template <class DepthT, bool World, bool WithPixel>
[[nodiscard, gnu::target("avx2")]] inline lift_outcome lift_dense_avx2(const lift_plan& p,
                                                                      const image_view<DepthT>& img, float* out,
                                                                      std::uint32_t* pix, std::size_t cap) noexcept {
  return lift_dense_body<DepthT, World, WithPixel, true>(p, img, out, pix, cap);
}
#endif

#if GVLA_DETAIL_AVX512
template <class DepthT, bool World, bool WithPixel>
[[nodiscard, gnu::target(GVLA_DETAIL_AVX512_TARGET), GVLA_DETAIL_NO_FP_CONTRACT]] inline lift_outcome
lift_dense_avx512(const lift_plan& p, const image_view<DepthT>& img, float* out, std::uint32_t* pix, std::size_t cap) noexcept {
  // Two versions for the pixel-index store, chosen once per call (a branch inside the
  // loop measured up to 15 % slower on uint16 depth).
  if constexpr (WithPixel)
    if (p.compress_store) return lift_dense_body<DepthT, World, true, true, true, true>(p, img, out, pix, cap);
  return lift_dense_body<DepthT, World, WithPixel, true, true>(p, img, out, pix, cap);
}
#endif

template <class DepthT, bool World, bool WithPixel>
[[nodiscard]] inline lift_outcome lift_dense(const lift_plan& p, const image_view<DepthT>& img, float* out,
                                             std::uint32_t* pix, std::size_t cap) noexcept {
#if GVLA_DETAIL_X86_DISPATCH
#if GVLA_DETAIL_AVX512
  if (cpu_has_avx512()) return lift_dense_avx512<DepthT, World, WithPixel>(p, img, out, pix, cap);
#endif
  if (cpu_has_avx2()) return lift_dense_avx2<DepthT, World, WithPixel>(p, img, out, pix, cap);
#endif
  return lift_dense_default<DepthT, World, WithPixel>(p, img, out, pix, cap);
}

/// @brief Number of valid sampled pixels (no writes).
template <class DepthT>
[[nodiscard]] inline std::size_t count_dense(const lift_plan& p, const image_view<DepthT>& img) noexcept {
  std::size_t n = 0;
  for (int j = 0; j < p.ny; ++j) {
    const DepthT* src = img.row(p.y0 + j * p.stride) + p.x0;
    std::uint32_t c = 0;
    for (int i = 0; i < p.nx; ++i) {
      const float z = static_cast<float>(src[static_cast<std::ptrdiff_t>(i) * p.stride]) * p.inv_scale;
      c += static_cast<std::uint32_t>(z > p.range.lo) & static_cast<std::uint32_t>(z < p.range.hi);
    }
    n += c;
  }
  return n;
}

// ---------------------------------------------------------------------------------------
// Masks: runs of set pixels. binary_mask and label_mask<uint8_t> scan bytes a word at a
// time and read depth only inside runs; any other mask_like is asked pixel by pixel.
// ---------------------------------------------------------------------------------------

template <class M>
inline constexpr bool is_byte_mask_v = std::is_same_v<M, binary_mask> || std::is_same_v<M, label_mask<std::uint8_t>>;

/// @brief Byte value that a set pixel has (binary: any non-zero; label: the label).
template <class M>
[[nodiscard]] inline std::uint64_t byte_mask_pattern(const M& m) noexcept {
  if constexpr (std::is_same_v<M, binary_mask>) {
    (void)m;
    return 0;  // unused: binary masks test "!= 0"
  } else {
    return 0x0101010101010101ull * m.label;
  }
}

/// @brief For a byte mask row: first index >= x in [x, end) whose "set" state equals `want`.
template <class M>
[[nodiscard]] inline int next_state(const std::uint8_t* row, int x, int end, bool want, std::uint64_t pattern) noexcept {
  constexpr bool binary = std::is_same_v<M, binary_mask>;
  auto is_set = [&](std::uint8_t b) noexcept {
    if constexpr (binary) return b != 0;
    else return b == static_cast<std::uint8_t>(pattern & 0xFFu);
  };
  while (x < end && (x & 7) != 0) {
    if (is_set(row[x]) == want) return x;
    ++x;
  }
  for (; x + 8 <= end; x += 8) {
    std::uint64_t w;
    std::memcpy(&w, row + x, 8);
    if constexpr (!binary) w ^= pattern;  // zero bytes are now "set" bytes
    // Per-byte non-zero flag in the high bit of each byte.
    constexpr std::uint64_t lo7 = 0x7F7F7F7F7F7F7F7Full;
    const std::uint64_t nonzero = (((w & lo7) + lo7) | w) & ~lo7;
    // For binary masks "set" = non-zero; for labels "set" = zero after the xor.
    const std::uint64_t set_bits = binary ? nonzero : (~nonzero & ~lo7);
    const std::uint64_t hit = want ? set_bits : (~set_bits & ~lo7);
    if (hit != 0) {
      int k = 0;
      if constexpr (std::endian::native == std::endian::little) {
        k = std::countr_zero(hit) >> 3;
      } else {
        k = std::countl_zero(hit) >> 3;
      }
      return x + k;
    }
  }
  for (; x < end; ++x)
    if (is_set(row[x]) == want) return x;
  return end;
}

#if GVLA_DETAIL_X86_DISPATCH
/// @brief `next_state` with 32 bytes per step (same result).
template <class M>
[[nodiscard, gnu::target("avx2")]] inline int next_state_avx2(const std::uint8_t* row, int x, int end, bool want,
                                                              std::uint64_t pattern) noexcept {
  constexpr bool binary = std::is_same_v<M, binary_mask>;
  const __m256i ref = _mm256_set1_epi8(static_cast<char>(binary ? 0 : (pattern & 0xFFu)));
  for (; x + 32 <= end; x += 32) {
    const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(row + x));
    const auto eq = static_cast<std::uint32_t>(_mm256_movemask_epi8(_mm256_cmpeq_epi8(v, ref)));
    const std::uint32_t set = binary ? ~eq : eq;
    const std::uint32_t hit = want ? set : ~set;
    if (hit != 0) return x + std::countr_zero(hit);
  }
  return next_state<M>(row, x, end, want, pattern);
}
#endif

#if GVLA_DETAIL_AVX512
/// @brief `next_state` with 64 bytes per step (same result).
template <class M>
[[nodiscard, gnu::target(GVLA_DETAIL_AVX512_TARGET)]] inline int next_state_avx512(const std::uint8_t* row, int x, int end,
                                                                               bool want, std::uint64_t pattern) noexcept {
  constexpr bool binary = std::is_same_v<M, binary_mask>;
  const __m512i ref = _mm512_set1_epi8(static_cast<char>(binary ? 0 : (pattern & 0xFFu)));
  const std::uint64_t flip = (binary == want) ? ~0ull : 0ull;  // hit = (byte == ref) xor flip
  for (; x + 64 <= end; x += 64) {
    const __m512i v = _mm512_loadu_si512(row + x);
    const std::uint64_t hit = static_cast<std::uint64_t>(_mm512_cmpeq_epi8_mask(v, ref)) ^ flip;
    if (hit != 0) return x + std::countr_zero(hit);
  }
  return next_state_avx2<M>(row, x, end, want, pattern);
}
#endif

/// @brief Per byte of an 8-byte word of a byte-mask row: the high bit set where the pixel
/// is set (binary masks: non-zero; label masks: equal to the label, `pattern` being the
/// label in every byte).
template <mask_like M>
[[nodiscard]] inline std::uint64_t set_byte_flags(std::uint64_t w, std::uint64_t pattern) noexcept {
  constexpr std::uint64_t lo7 = 0x7F7F7F7F7F7F7F7Full;
  if constexpr (std::is_same_v<M, binary_mask>) {
    (void)pattern;
    return (((w & lo7) + lo7) | w) & ~lo7;
  } else {
    w ^= pattern;  // set bytes are now zero
    return ~((((w & lo7) + lo7) | w) | lo7);
  }
}

/// @brief Whether one byte of a byte mask is set.
template <mask_like M>
[[nodiscard]] inline bool is_set_byte(std::uint8_t b, std::uint64_t pattern) noexcept {
  if constexpr (std::is_same_v<M, binary_mask>) {
    (void)pattern;
    return b != 0;
  } else {
    return b == static_cast<std::uint8_t>(pattern & 0xFFu);
  }
}

/// @brief The last set pixel of a byte-mask row of `W` pixels that has one at or after
/// `from` (>= 0), scanning from the right end.
template <mask_like M>
[[nodiscard]] inline int last_set_in_row(const std::uint8_t* row, int W, int from, std::uint64_t pattern) noexcept {
  auto set = [&](int x) noexcept { return is_set_byte<M>(row[x], pattern); };
  int x = W;
  while (x > from && (x & 7) != 0) {
    --x;
    if (set(x)) return x;
  }
  for (; x - 8 >= from; x -= 8) {
    std::uint64_t w;
    std::memcpy(&w, row + x - 8, 8);
    if (const std::uint64_t f = set_byte_flags<M>(w, pattern); f != 0) {
      if constexpr (std::endian::native == std::endian::little) return x - 8 + ((63 - std::countl_zero(f)) >> 3);
      else return x - 1 - (std::countr_zero(f) >> 3);
    }
  }
  while (x > from) {
    --x;
    if (set(x)) return x;
  }
  return from;  // not reached when row[from] is set
}

#if GVLA_DETAIL_X86_DISPATCH
/// @brief The last set pixel of a byte-mask row at or after `from` (whose pixel is set),
/// 32 bytes per step from the right end (same result as `last_set_in_row`).
template <mask_like M>
[[nodiscard, gnu::target("avx2")]] inline int last_set_in_row_avx2(const std::uint8_t* row, int W, int from,
                                                                  std::uint64_t pattern) noexcept {
  constexpr bool binary = std::is_same_v<M, binary_mask>;
  const __m256i ref = _mm256_set1_epi8(static_cast<char>(binary ? 0 : (pattern & 0xFFu)));
  int x = W;
  for (; x - 32 >= from; x -= 32) {
    const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(row + x - 32));
    const auto eq = static_cast<std::uint32_t>(_mm256_movemask_epi8(_mm256_cmpeq_epi8(v, ref)));
    const std::uint32_t set = binary ? ~eq : eq;
    if (set != 0) return x - 32 + (31 - std::countl_zero(set));
  }
  while (x > from) {
    --x;
    if (is_set_byte<M>(row[x], pattern)) return x;
  }
  return from;
}
#endif

#if GVLA_DETAIL_AVX512
/// @brief `last_set_in_row` with 64 bytes per step from the right end (same result).
template <mask_like M>
[[nodiscard, gnu::target(GVLA_DETAIL_AVX512_TARGET)]] inline int last_set_in_row_avx512(const std::uint8_t* row, int W,
                                                                                    int from,
                                                                                    std::uint64_t pattern) noexcept {
  constexpr bool binary = std::is_same_v<M, binary_mask>;
  const __m512i ref = _mm512_set1_epi8(static_cast<char>(binary ? 0 : (pattern & 0xFFu)));
  int x = W;
  for (; x - 64 >= from; x -= 64) {
    const auto eq = static_cast<std::uint64_t>(_mm512_cmpeq_epi8_mask(_mm512_loadu_si512(row + x - 64), ref));
    const std::uint64_t set = binary ? ~eq : eq;
    if (set != 0) return x - 64 + (63 - std::countl_zero(set));
  }
  return last_set_in_row_avx2<M>(row, x, from, pattern);
}
#endif

/// @brief The widest `next_state` that `Avx2` / `Avx512` allow (same result).
template <class M, bool Avx2, bool Avx512>
[[gnu::always_inline]] inline int next_state_any(const std::uint8_t* row, int x, int end, bool want,
                                                 std::uint64_t pattern) noexcept {
#if GVLA_DETAIL_X86_DISPATCH
#if GVLA_DETAIL_AVX512
  if constexpr (Avx512) return next_state_avx512<M>(row, x, end, want, pattern);
#endif
  if constexpr (Avx2) return next_state_avx2<M>(row, x, end, want, pattern);
#endif
  return next_state<M>(row, x, end, want, pattern);
}

/// @brief Where a byte-mask row has set pixels: columns `[begin, end)` of row `y`, from its
/// first set pixel to its last (pixels between may be unset).
struct mask_extent {
  int y{0}, begin{0}, end{0};
};

/// @brief Lifts the set pixels of byte-mask row `y` in columns `[x, end)` (stride 1), run by
/// run; false when `cap` is reached.
template <class DepthT, class M, bool World, bool WithPixel, bool Avx2, bool Avx512, bool CompressStore>
[[gnu::always_inline]] inline bool lift_mask_row(const lift_plan& p, const M& mask, const image_view<DepthT>& img, int y,
                                                 int x, int end, float* out, std::uint32_t* pix, std::size_t cap,
                                                 std::size_t& n) noexcept {
  const row_consts rc = make_row_consts(p, y);
  const DepthT* drow = img.row(y);
  const std::uint32_t pix_row = static_cast<std::uint32_t>(y) * static_cast<std::uint32_t>(p.width);
  const std::uint8_t* mrow = mask.pixels.row(y);
  const std::uint64_t pattern = byte_mask_pattern(mask);
  while (x < end) {
    const int b = next_state_any<M, Avx2, Avx512>(mrow, x, end, true, pattern);
    if (b >= end) break;
    const int e = next_state_any<M, Avx2, Avx512>(mrow, b, end, false, pattern);
    if (!lift_span_any<DepthT, World, WithPixel, Avx2, Avx512, CompressStore>(
            p, rc, drow + b, e - b, 1, b, pix_row + static_cast<std::uint32_t>(b), out, pix, cap, n))
      return false;
    x = e;
  }
  return true;
}

/// @brief The whole masked lift. Byte masks at stride 1 are read run by run, over every row
/// of the plan or, when `extents` is not empty, only inside those (`collect_extents`).
template <class DepthT, class M, bool World, bool WithPixel, bool Avx2, bool Avx512 = false, bool CompressStore = false>
[[gnu::always_inline]] inline lift_outcome lift_masked_body(const lift_plan& p, const image_view<DepthT>& img,
                                                            const M& mask, float* out, std::uint32_t* pix,
                                                            std::size_t cap,
                                                            std::span<const mask_extent> extents) noexcept {
  std::size_t n = 0;
  if constexpr (is_byte_mask_v<M>) {
    if (p.stride == 1) {
      auto row = [&](int y, int x, int end) noexcept {
        return lift_mask_row<DepthT, M, World, WithPixel, Avx2, Avx512, CompressStore>(p, mask, img, y, x, end, out, pix,
                                                                                      cap, n);
      };
      if (extents.empty()) {
        for (int y = p.y0; y < p.y0 + p.ny; ++y)
          if (!row(y, p.x0, p.x0 + p.nx)) return {n, true};
      } else {
        for (const mask_extent& e : extents)
          if (!row(e.y, e.begin, e.end)) return {n, true};
      }
      return {n, false};
    }
  }
  for (int j = 0; j < p.ny; ++j) {
    const int y = p.y0 + j * p.stride;
    const row_consts rc = make_row_consts(p, y);
    const DepthT* drow = img.row(y);
    const std::uint32_t pix_row = static_cast<std::uint32_t>(y) * static_cast<std::uint32_t>(p.width);
    // Generic: ask the predicate per sampled pixel.
    for (int i = 0; i < p.nx; ++i) {
      const int x = p.x0 + i * p.stride;
      if (!static_cast<bool>(mask(x, y))) continue;
      const float z = static_cast<float>(drow[x]) * p.inv_scale;
      if (!p.range(z)) continue;
      if (n >= cap) return {n, true};
      lift_one<World>(p, rc, static_cast<float>(x), z, out + 3 * n);
      if constexpr (WithPixel) pix[n] = pix_row + static_cast<std::uint32_t>(x);
      ++n;
    }
  }
  return {n, false};
}

template <class DepthT, class M, bool World, bool WithPixel>
[[nodiscard]] inline lift_outcome lift_masked_default(const lift_plan& p, const image_view<DepthT>& img,
                                                      const M& mask, float* out, std::uint32_t* pix,
                                                      std::size_t cap,
                                                      std::span<const mask_extent> extents = {}) noexcept {
  return lift_masked_body<DepthT, M, World, WithPixel, false>(p, img, mask, out, pix, cap, extents);
}

#if GVLA_DETAIL_X86_DISPATCH
template <class DepthT, class M, bool World, bool WithPixel>
[[nodiscard, gnu::target("avx2")]] inline lift_outcome lift_masked_avx2(const lift_plan& p,
                                                                       const image_view<DepthT>& img, const M& mask,
                                                                       float* out, std::uint32_t* pix,
                                                                       std::size_t cap,
                                                                       std::span<const mask_extent> extents = {}) noexcept {
  return lift_masked_body<DepthT, M, World, WithPixel, true>(p, img, mask, out, pix, cap, extents);
}
#endif

#if GVLA_DETAIL_AVX512
template <class DepthT, class M, bool World, bool WithPixel>
[[nodiscard, gnu::target(GVLA_DETAIL_AVX512_TARGET), GVLA_DETAIL_NO_FP_CONTRACT]] inline lift_outcome
lift_masked_avx512(const lift_plan& p, const image_view<DepthT>& img, const M& mask, float* out, std::uint32_t* pix,
                   std::size_t cap, std::span<const mask_extent> extents = {}) noexcept {
  if constexpr (WithPixel)
    if (p.compress_store)
      return lift_masked_body<DepthT, M, World, true, true, true, true>(p, img, mask, out, pix, cap, extents);
  return lift_masked_body<DepthT, M, World, WithPixel, true, true>(p, img, mask, out, pix, cap, extents);
}
#endif

/// @brief `lift_masked_body` with the widest kernel the CPU has.
template <class DepthT, class M, bool World, bool WithPixel>
[[nodiscard]] inline lift_outcome lift_masked(const lift_plan& p, const image_view<DepthT>& img, const M& mask,
                                              float* out, std::uint32_t* pix, std::size_t cap,
                                              std::span<const mask_extent> extents = {}) noexcept {
#if GVLA_DETAIL_X86_DISPATCH
  if constexpr (is_byte_mask_v<M>) {
#if GVLA_DETAIL_AVX512
    if (cpu_has_avx512()) return lift_masked_avx512<DepthT, M, World, WithPixel>(p, img, mask, out, pix, cap, extents);
#endif
    if (cpu_has_avx2()) return lift_masked_avx2<DepthT, M, World, WithPixel>(p, img, mask, out, pix, cap, extents);
  }
#endif
  return lift_masked_default<DepthT, M, World, WithPixel>(p, img, mask, out, pix, cap, extents);
}

template <class DepthT, class M>
[[nodiscard]] inline std::size_t count_masked(const lift_plan& p, const image_view<DepthT>& img,
                                              const M& mask) noexcept {
  std::size_t n = 0;
  for (int j = 0; j < p.ny; ++j) {
    const int y = p.y0 + j * p.stride;
    const DepthT* drow = img.row(y);
    for (int i = 0; i < p.nx; ++i) {
      const int x = p.x0 + i * p.stride;
      if (!static_cast<bool>(mask(x, y))) continue;
      n += p.range(static_cast<float>(drow[x]) * p.inv_scale) ? 1u : 0u;
    }
  }
  return n;
}

/// @brief The extent of every row of a byte mask that has set pixels, over the plan's rows
/// (stride 1): each row is searched for its first set pixel and then for its last from the
/// right end, so the inside of the extent is not read. Returns the extents' total width
/// (an upper bound of the valid points).
template <class M, bool Avx2, bool Avx512 = false>
[[gnu::always_inline]] inline std::size_t collect_extents_body(const lift_plan& p, const M& mask,
                                                               std::vector<mask_extent>& extents) {
  std::size_t total = 0;
  const std::uint64_t pattern = byte_mask_pattern(mask);
  const int end = p.x0 + p.nx;
  for (int y = p.y0; y < p.y0 + p.ny; ++y) {
    const std::uint8_t* mrow = mask.pixels.row(y);
    const int b = next_state_any<M, Avx2, Avx512>(mrow, p.x0, end, true, pattern);
    if (b >= end) continue;
    int last = 0;
#if GVLA_DETAIL_X86_DISPATCH
#if GVLA_DETAIL_AVX512
    if constexpr (Avx512) last = last_set_in_row_avx512<M>(mrow, end, b, pattern);
    else
#endif
    if constexpr (Avx2) last = last_set_in_row_avx2<M>(mrow, end, b, pattern);
    else
#endif
    last = last_set_in_row<M>(mrow, end, b, pattern);
    extents.push_back({y, b, last + 1});
    total += static_cast<std::size_t>(last + 1 - b);
  }
  return total;
}

template <class M>
[[nodiscard]] inline std::size_t collect_extents_default(const lift_plan& p, const M& mask,
                                                         std::vector<mask_extent>& extents) {
  return collect_extents_body<M, false>(p, mask, extents);
}
#if GVLA_DETAIL_X86_DISPATCH
template <class M>
[[nodiscard, gnu::target("avx2")]] inline std::size_t collect_extents_avx2(const lift_plan& p, const M& mask,
                                                                          std::vector<mask_extent>& extents) {
  return collect_extents_body<M, true>(p, mask, extents);
}
#endif

#if GVLA_DETAIL_AVX512
template <class M>
[[nodiscard, gnu::target(GVLA_DETAIL_AVX512_TARGET)]] inline std::size_t collect_extents_avx512(
    const lift_plan& p, const M& mask, std::vector<mask_extent>& extents) {
  return collect_extents_body<M, true, true>(p, mask, extents);
}
#endif

/// @brief `collect_extents_body` with the widest scanner the CPU has.
template <class M>
[[nodiscard]] inline std::size_t collect_extents(const lift_plan& p, const M& mask, std::vector<mask_extent>& extents) {
#if GVLA_DETAIL_X86_DISPATCH
#if GVLA_DETAIL_AVX512
  if (cpu_has_avx512()) return collect_extents_avx512<M>(p, mask, extents);
#endif
  if (cpu_has_avx2()) return collect_extents_avx2<M>(p, mask, extents);
#endif
  return collect_extents_default<M>(p, mask, extents);
}

[[nodiscard]] inline tl::unexpected<error> too_small_error(std::size_t needed, std::size_t have) {
  return make_error(core_errc::buffer_too_small, "output buffer holds " + std::to_string(have) + " points but " +
                                                     std::to_string(needed) + " are needed");
}

[[nodiscard]] inline result<std::size_t> output_capacity(std::span<Eigen::Vector3f> xyz_out,
                                                         std::span<std::uint32_t> pixel_out) {
  std::size_t cap = xyz_out.size();
  if (!pixel_out.empty()) cap = std::min(cap, pixel_out.size());
  return cap;
}

}  // namespace gvla::detail
