// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Mask to points: `k` well-spread pixels of a segmentation mask that have valid
/// depth (the ASM's ">= 3 points per object").
///
/// Candidates are the mask pixels with valid depth (finite, > 0, within
/// `[min_depth, max_depth]` metres). With `prefer_interior`, the candidates are first
/// restricted to the **interior**: pixels whose whole `(2m + 1) x (2m + 1)` neighbourhood
/// (`m = interior_margin`, Chebyshev distance, pixels off the image count as outside the
/// mask) lies in the mask; when fewer than `k` interior pixels have valid depth, all
/// candidates are used instead. The points are then picked by farthest point sampling,
/// in pixel space or in 3D (camera frame) as `spread` says.
///
/// **Deterministic choices.** The first pick is the candidate nearest (in pixel space) to
/// the centroid of *all* mask pixels; ties go to the lowest row-major index. Every later
/// pick is the candidate farthest from the picks so far (squared float distance), ties to
/// the lowest row-major index. The result lists the picks in pick order.
///
/// Threading: a pure function; concurrent calls are safe.

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/geometry/backproject.hpp"  // pixel_roi
#include "gvla/geometry/detail/backproject_kernels.hpp"  // the byte-mask run scanner
#include "gvla/geometry/detail/depth_validity.hpp"
#include "gvla/geometry/fps.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

namespace gvla {

/// @brief Settings of the mask sampling.
struct mask_sampling_options {
  std::size_t k{3};             ///< how many points, >= 1 (the paper's minimum is 3)
  bool prefer_interior{true};   ///< use pixels at least `interior_margin` px from the mask edge when >= k of them have valid depth
  int interior_margin{2};       ///< pixels, in [0, 1024]
  float min_depth{0.0f};        ///< metres, not NaN
  float max_depth{std::numeric_limits<float>::infinity()};  ///< metres, not NaN, >= min_depth (may be +inf)
  /// @brief Where distances are measured for the spread.
  enum class space : unsigned char {
    pixel,   ///< image plane distances
    camera,  ///< 3D distances between the back-projected points (optical frame)
  } spread{space::camera};

  /// @brief Nothing, or `core_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = core_errc::invalid_settings;
    if (k < 1) return setting_error(code, "mask_sampling_options::k", "must be >= 1", k);
    if (interior_margin < 0 || interior_margin > 1024)
      return setting_error(code, "mask_sampling_options::interior_margin", "must be in [0, 1024]", interior_margin);
    if (std::isnan(min_depth)) return setting_error(code, "mask_sampling_options::min_depth", "must not be NaN", min_depth);
    if (!(max_depth >= min_depth))
      return setting_error(code, "mask_sampling_options::max_depth", "must be >= min_depth and not NaN", max_depth);
    if (spread != space::pixel && spread != space::camera)
      return setting_error(code, "mask_sampling_options::spread", "must be pixel or camera", spread);
    return {};
  }
};

namespace detail {

/// @brief Interior flags: out[i] = 1 when the (2m+1)^2 square around pixel i is all set in `m8`.
[[nodiscard]] GVLA_INLINE std::vector<std::uint8_t> erode_square(const std::vector<std::uint8_t>& m8, int W, int H,
                                                            int m)
#if GVLA_HEADER_BODIES
{
  const std::size_t N = static_cast<std::size_t>(W) * static_cast<std::size_t>(H);
  if (m == 0) return m8;
  const int span = 2 * m + 1;
  std::vector<std::uint8_t> h(N, 0), out(N, 0);
  for (int y = 0; y < H; ++y) {
    const std::size_t r = static_cast<std::size_t>(y) * static_cast<std::size_t>(W);
    int run = 0;  // consecutive set pixels ending at x
    for (int x = 0; x < W; ++x) {
      run = m8[r + static_cast<std::size_t>(x)] ? run + 1 : 0;
      if (run >= span) h[r + static_cast<std::size_t>(x - m)] = 1;  // centre of a full run
    }
  }
  std::vector<int> run(static_cast<std::size_t>(W), 0);
  for (int y = 0; y < H; ++y) {
    const std::size_t r = static_cast<std::size_t>(y) * static_cast<std::size_t>(W);
    for (int x = 0; x < W; ++x) {
      int& c = run[static_cast<std::size_t>(x)];
      c = h[r + static_cast<std::size_t>(x)] ? c + 1 : 0;
      if (c >= span) out[static_cast<std::size_t>(y - m) * static_cast<std::size_t>(W) + static_cast<std::size_t>(x)] = 1;
    }
  }
  return out;
}
#else
;
#endif

/// @brief The first set pixel of a byte-mask row of `W` pixels, or -1. Whole 64-byte
/// blocks without a set pixel are skipped with one test.
template <mask_like M>
[[nodiscard]] inline int first_set_in_row(const std::uint8_t* row, int W, std::uint64_t pattern) noexcept {
  auto byte_of = [](std::uint64_t f) noexcept {
    if constexpr (std::endian::native == std::endian::little) return std::countr_zero(f) >> 3;
    else return std::countl_zero(f) >> 3;
  };
  int x = 0;
  for (; x + 64 <= W; x += 64) {
    std::uint64_t w[8], any = 0;
    std::memcpy(w, row + x, 64);
    for (int k = 0; k < 8; ++k) any |= set_byte_flags<M>(w[k], pattern);
    if (any == 0) continue;
    for (int k = 0; k < 8; ++k)
      if (const std::uint64_t f = set_byte_flags<M>(w[k], pattern); f != 0) return x + 8 * k + byte_of(f);
  }
  for (; x + 8 <= W; x += 8) {
    std::uint64_t w;
    std::memcpy(&w, row + x, 8);
    if (const std::uint64_t f = set_byte_flags<M>(w, pattern); f != 0) return x + byte_of(f);
  }
  for (; x < W; ++x)
    if (is_set_byte<M>(row[x], pattern)) return x;
  return -1;
}

/// @brief The bounding rectangle of set pixels, grown row by row.
struct bounds_accumulator {
  int x0, x1{-1}, y0, y1{-1};
  bounds_accumulator(int W, int H) noexcept : x0(W), y0(H) {}
  /// @brief Row `y` has set pixels from `first` to `last`.
  void add(int y, int first, int last) noexcept {
    x0 = std::min(x0, first);
    x1 = std::max(x1, last);
    y0 = std::min(y0, y);
    y1 = y;
  }
  [[nodiscard]] std::optional<pixel_roi> rect() const noexcept {
    if (x1 < 0) return std::nullopt;
    return pixel_roi{x0, y0, x1 - x0 + 1, y1 - y0 + 1};
  }
};

#if GVLA_DETAIL_X86_DISPATCH
/// @brief `mask_bounds` of a byte mask with 32 bytes per step (same rectangle).
template <mask_like M>
[[nodiscard, gnu::target("avx2")]] inline std::optional<pixel_roi> mask_bounds_avx2(const M& mask, int W, int H) {
  bounds_accumulator box(W, H);
  const std::uint64_t pattern = byte_mask_pattern(mask);
  for (int y = 0; y < H; ++y) {
    const std::uint8_t* row = mask.pixels.row(y);
    const int first = next_state_avx2<M>(row, 0, W, true, pattern);
    if (first < W) box.add(y, first, last_set_in_row_avx2<M>(row, W, first, pattern));
  }
  return box.rect();
}
#endif

/// @brief The bounding rectangle of the set pixels of `mask` (a `W x H` mask), or nothing
/// when none is set. Byte masks: each row is searched for its first set pixel (64 bytes
/// per step; 32 with AVX2) and, when it has one, for its last from the right end, so the
/// inside of the rectangle is not read; other masks pixel by pixel.
template <mask_like M>
[[nodiscard]] inline std::optional<pixel_roi> mask_bounds(const M& mask, int W, int H, bool simd = true) {
#if GVLA_DETAIL_X86_DISPATCH
  if constexpr (is_byte_mask_v<M>) {
    if (simd && cpu_has_avx2()) return mask_bounds_avx2(mask, W, H);
  }
#endif
  (void)simd;
  bounds_accumulator box(W, H);
  for (int y = 0; y < H; ++y) {
    int first = -1, last = -1;
    if constexpr (is_byte_mask_v<M>) {
      const std::uint8_t* row = mask.pixels.row(y);
      const std::uint64_t pattern = byte_mask_pattern(mask);
      first = first_set_in_row<M>(row, W, pattern);
      if (first >= 0) last = last_set_in_row<M>(row, W, first, pattern);
    } else {
      for (int x = 0; x < W; ++x)
        if (static_cast<bool>(mask(x, y))) {
          if (first < 0) first = x;
          last = x;
        }
    }
    if (first >= 0) box.add(y, first, last);
  }
  return box.rect();
}


/// @brief `sample_mask_points` once the inputs are checked, given a rectangle `box` inside
/// the image that holds every set pixel of `mask` (e.g. its `mask_bounds`, computed once by
/// a caller that needs them for more than the sampling). Everything works on the box:
/// pixels outside it are unset, so the erosion, the candidate order and the picks are those
/// of the whole image, for any such box.
template <class DepthT, mask_like M>
[[nodiscard]] result<std::vector<pixel>> sample_mask_points_in(const depth_view<DepthT>& depth, const M& mask,
                                                               const pinhole& K, const mask_sampling_options& opt,
                                                               const depth_range& range, const pixel_roi& box) {
  const int W = box.width, H = box.height, X0 = box.x, Y0 = box.y;
  const std::size_t N = static_cast<std::size_t>(W) * static_cast<std::size_t>(H);
  std::vector<std::uint8_t> m8(N, 0);
  std::size_t mask_count = 0, valid_count = 0;
  std::int64_t sx = 0, sy = 0;  // exact (at most 2^30 pixels of coordinates below 2^15), no loop-carried double add
  std::vector<float> z(N, 0.0f);
  const float inv_scale = 1.0f / depth.depth_scale();
  for (int y = 0; y < H; ++y) {
    const DepthT* row = depth.pixels().row(Y0 + y);
    for (int x = 0; x < W; ++x) {
      if (!static_cast<bool>(mask(X0 + x, Y0 + y))) continue;
      const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(W) + static_cast<std::size_t>(x);
      m8[i] = 1;
      ++mask_count;
      sx += X0 + x;
      sy += Y0 + y;
      const float d = static_cast<float>(row[X0 + x]) * inv_scale;
      if (range(d)) {
        z[i] = d;
        ++valid_count;
      }
    }
  }
  if (mask_count == 0) return make_error(core_errc::empty_input, "the mask has no pixel set");
  if (valid_count < opt.k)
    return make_error(core_errc::too_few_points, "the mask has " + std::to_string(mask_count) + " pixels, " +
                                                     std::to_string(valid_count) + " with valid depth; " +
                                                     std::to_string(opt.k) + " needed");
  // Candidate set: interior pixels with valid depth when there are enough of them, in
  // row-major order, each with its image pixel and depth (no division per candidate).
  std::vector<pixel> cand;
  std::vector<float> cand_z;
  auto collect = [&](const std::uint8_t* keep) {
    cand.clear();
    cand_z.clear();
    for (int y = 0; y < H; ++y) {
      const std::size_t r = static_cast<std::size_t>(y) * static_cast<std::size_t>(W);
      for (int x = 0; x < W; ++x) {
        const std::size_t i = r + static_cast<std::size_t>(x);
        if ((keep == nullptr || keep[i]) && z[i] > 0.0f) {
          cand.push_back(pixel{X0 + x, Y0 + y});
          cand_z.push_back(z[i]);
        }
      }
    }
  };
  if (opt.prefer_interior && opt.interior_margin > 0) {
    const std::vector<std::uint8_t> inner = detail::erode_square(m8, W, H, opt.interior_margin);
    cand.reserve(valid_count);
    cand_z.reserve(valid_count);
    collect(inner.data());
    if (cand.size() < opt.k) cand.clear();
  }
  if (cand.empty()) {
    cand.reserve(valid_count);
    cand_z.reserve(valid_count);
    collect(nullptr);
  }
  // Start: nearest to the mask centroid in pixel space, ties -> lowest index.
  const double cxm = static_cast<double>(sx) / static_cast<double>(mask_count),
               cym = static_cast<double>(sy) / static_cast<double>(mask_count);
  std::size_t start = 0;
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t c = 0; c < cand.size(); ++c) {
    const double dx = static_cast<double>(cand[c].x) - cxm;
    const double dy = static_cast<double>(cand[c].y) - cym;
    const double d = dx * dx + dy * dy;
    if (d < best) {
      best = d;
      start = c;
    }
  }
  std::vector<Eigen::Vector3f> pts(cand.size());
  for (std::size_t c = 0; c < cand.size(); ++c) {
    const int x = cand[c].x, y = cand[c].y;
    if (opt.spread == mask_sampling_options::space::pixel) {
      pts[c] = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), 0.0f);
    } else {
      pts[c] = K.unproject(Eigen::Vector2d(x, y), static_cast<double>(cand_z[c])).template cast<float>();
    }
  }
  auto idx = farthest_point_sampling(pts, opt.k, start);
  if (!idx) return forward_error(idx.error());
  std::vector<pixel> out;
  out.reserve(idx->size());
  for (const std::uint32_t c : *idx) out.push_back(cand[c]);
  return out;
}

}  // namespace detail

/// @brief Picks `opt.k` well-spread mask pixels with valid depth (see file doc).
///
/// @param[in] depth depth image (size of `K`).
/// @param[in] mask any `mask_like` of the depth's size.
/// @param[in] K intrinsics (for the 3D spread).
/// @param[in] opt k, interior preference, depth range, spread space.
/// @return exactly `k` distinct pixels in pick order, or `core_errc::shape_mismatch`
///         (mask / depth / intrinsics sizes), `invalid_settings` (`opt.validate()`: k = 0,
///         bad margin or depth range), `empty_input` (no mask pixel), `too_few_points` (fewer valid
///         mask pixels than k; the message gives the counts).
/// Example: `auto px = gvla::sample_mask_points(depth, gvla::binary_mask{m}, K, {.k = 5});`
template <class DepthT, mask_like M>
[[nodiscard]] result<std::vector<pixel>> sample_mask_points(const depth_view<DepthT>& depth, const M& mask,
                                                            const pinhole& K, const mask_sampling_options& opt = {}) {
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  if (auto ok = detail::check_depth_and_intrinsics(depth, K); !ok) return forward_error(ok.error());
  if (auto ok = check_same_shape(mask, depth, "mask and depth"); !ok) return forward_error(ok.error());
  auto range = detail::depth_range::create(opt.min_depth, opt.max_depth);
  if (!range) return forward_error(range.error());

  const auto box = detail::mask_bounds(mask, depth.width(), depth.height());
  if (!box) return make_error(core_errc::empty_input, "the mask has no pixel set");
  return detail::sample_mask_points_in(depth, mask, K, opt, *range, *box);
}

/// @brief As above, with the mask's bounding box when the caller has it: `bounds` is any
/// rectangle inside the image holding every set pixel of `mask`; only it is read, and the
/// picks are the same.
/// @return also `core_errc::out_of_range` for a rectangle not inside the image.
/// Example: `auto px = gvla::sample_mask_points(depth, gvla::binary_mask{m}, K, {.k = 5}, gvla::pixel_roi{x, y, w, h});`
template <class DepthT, mask_like M>
[[nodiscard]] result<std::vector<pixel>> sample_mask_points(const depth_view<DepthT>& depth, const M& mask,
                                                            const pinhole& K, const mask_sampling_options& opt,
                                                            const pixel_roi& bounds) {
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  if (auto ok = detail::check_depth_and_intrinsics(depth, K); !ok) return forward_error(ok.error());
  if (auto ok = check_same_shape(mask, depth, "mask and depth"); !ok) return forward_error(ok.error());
  auto range = detail::depth_range::create(opt.min_depth, opt.max_depth);
  if (!range) return forward_error(range.error());
  if (auto ok = detail::check_bounds_inside(bounds, depth.width(), depth.height(), "bounds"); !ok)
    return forward_error(ok.error());
  return detail::sample_mask_points_in(depth, mask, K, opt, *range, bounds);
}

}  // namespace gvla
