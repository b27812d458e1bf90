// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Robust pixel lookup: a continuous pixel position to a camera-frame point using
/// the median of the valid depths around it (the "lift" of the ASM's 2D points).
///
/// For a query `(u, v)` (continuous pixel-centre coordinates, see camera.hpp) the window
/// is the `(2r + 1) x (2r + 1)` square of pixels centred on the containing pixel
/// `(floor(u + 0.5), floor(v + 0.5))`, clipped at the image border. A depth is valid when
/// finite, > 0 and within `[min_depth, max_depth]` (metres; `value * (1 / depth_scale)`). The depth used is the
/// **median** of the valid depths: the middle value for an odd count, and for an even
/// count the **mean of the two middle values** (computed in double). The returned point
/// is `K.unproject((u, v), median)`: the ray of the given continuous `(u, v)`, not of the
/// pixel centre.
///
/// Threading: pure functions; concurrent calls are safe (outputs must not be shared).

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/cpu_features.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/geometry/detail/depth_validity.hpp"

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
  float min_depth{0.0f};  ///< metres, not NaN
  float max_depth{std::numeric_limits<float>::infinity()};  ///< metres, not NaN, >= min_depth (may be +inf)

  /// @brief Nothing, or `core_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const;
};

/// @brief Largest accepted `lookup_options::radius`.
inline constexpr int max_lookup_radius = 32;

#if GVLA_HEADER_BODIES
GVLA_INLINE result<void> lookup_options::validate() const
{
  constexpr auto code = core_errc::invalid_settings;
  if (radius < 0 || radius > max_lookup_radius)
    return setting_error(code, "lookup_options::radius", "must be in [0, " + std::to_string(max_lookup_radius) + "]",
                         radius);
  const int window = (2 * radius + 1) * (2 * radius + 1);
  if (min_valid < 1 || min_valid > window)
    return setting_error(code, "lookup_options::min_valid",
                         "must be in [1, (2 radius + 1)^2 = " + std::to_string(window) + "]", min_valid);
  if (std::isnan(min_depth)) return setting_error(code, "lookup_options::min_depth", "must not be NaN", min_depth);
  if (!(max_depth >= min_depth))
    return setting_error(code, "lookup_options::max_depth", "must be >= min_depth and not NaN", max_depth);
  return {};
}
#endif

namespace detail {

struct lookup_plan {
  depth_range range{};
  int radius{2};
  int min_valid{3};
  float inv_scale{1.0f};
};

template <class DepthT>
[[nodiscard]] inline result<lookup_plan> make_lookup_plan(const depth_view<DepthT>& depth, const pinhole& K,
                                                          const lookup_options& opt) {
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  if (auto ok = check_depth_and_intrinsics(depth, K); !ok) return forward_error(ok.error());
  auto range = depth_range::create(opt.min_depth, opt.max_depth);
  if (!range) return forward_error(range.error());
  return lookup_plan{*range, opt.radius, opt.min_valid, 1.0f / depth.depth_scale()};
}

/// @brief Median of `v[0..n)` (reorders `v`): middle value, or the mean of the two middle
/// values for an even count. @pre n >= 1.
[[nodiscard]] GVLA_INLINE double median_inplace(float* v, std::size_t n) noexcept
#if GVLA_HEADER_BODIES
{
  const std::size_t h = n / 2;
  std::nth_element(v, v + h, v + n);
  const float hi = v[h];
  if (n % 2 == 1) return static_cast<double>(hi);
  const float lo = *std::max_element(v, v + h);
  return 0.5 * (static_cast<double>(lo) + static_cast<double>(hi));
}
#else
;
#endif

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
      const float z = static_cast<float>(row[x]) * p.inv_scale;
      if (p.range(z)) scratch[n++] = z;
    }
  }
  if (n < static_cast<std::size_t>(p.min_valid))
    return make_error(core_errc::no_valid_depth, std::to_string(n) + " valid depths in the window, " +
                                                     std::to_string(p.min_valid) + " needed");
  return median_inplace(scratch, n);
}

/// @brief A comparator network that sorts `N` values (wire `a` gets the min, `b` the max).
template <std::size_t Count>
struct sorting_network {
  std::array<std::pair<std::uint8_t, std::uint8_t>, Count> cmp{};
  std::size_t size{0};
};

/// @brief Batcher's odd-even merge sort for the next power of two >= N (<= 64), pruned
/// for the padding wires N.. (which hold +inf): a comparator whose max wire is known to
/// hold +inf is dropped. Sorts any N inputs ascending (checked exhaustively by the tests
/// with the 0-1 principle for N = 9 and 25).
template <std::size_t N>
[[nodiscard]] constexpr auto make_median_network() {
  static_assert(N >= 1 && N <= 64);
  std::size_t P = 1;
  while (P < N) P <<= 1;
  sorting_network<64 * 21> net{};  // enough for P = 64 (543 comparators)
  bool inf[64]{};
  for (std::size_t w = N; w < P; ++w) inf[w] = true;
  for (std::size_t p = 1; p < P; p <<= 1)
    for (std::size_t k = p; k >= 1; k >>= 1) {
      for (std::size_t j = k % p; j + k < P; j += 2 * k)
        for (std::size_t i = 0; i < k && i + j + k < P; ++i)
          if ((i + j) / (2 * p) == (i + j + k) / (2 * p)) {
            const std::size_t a = i + j, b = i + j + k;
            if (inf[b]) continue;          // max is already in place
            if (inf[a]) {                  // the +inf moves up to b
              inf[a] = false;
              inf[b] = true;
            }
            net.cmp[net.size++] = {static_cast<std::uint8_t>(a), static_cast<std::uint8_t>(b)};
          }
      if (k == 1) break;
    }
  return net;
}

template <std::size_t N>
inline constexpr auto median_network_full = make_median_network<N>();

/// @brief The network trimmed to its comparators.
template <std::size_t N>
[[nodiscard]] constexpr auto make_trimmed_network() {
  constexpr auto full = median_network_full<N>;
  std::array<std::pair<std::uint8_t, std::uint8_t>, full.size> t{};
  for (std::size_t i = 0; i < full.size; ++i) t[i] = full.cmp[i];
  return t;
}

template <std::size_t N>
inline constexpr auto median_network = make_trimmed_network<N>();

/// @brief Lanes of a batch: 8 queries sorted at once.
inline constexpr int lookup_lanes = 8;

/// @brief Sorts `buf[w * 8 + q]` over `w` for each of the 8 lanes `q` (portable version).
template <std::size_t N>
[[gnu::always_inline]] inline void sort_lanes_body(float* buf) noexcept {
  for (const auto& [a, b] : median_network<N>) {
    float* pa = buf + a * lookup_lanes;
    float* pb = buf + b * lookup_lanes;
    for (int q = 0; q < lookup_lanes; ++q) {
      const float x = pa[q], y = pb[q];
      pa[q] = x < y ? x : y;
      pb[q] = x < y ? y : x;
    }
  }
}

template <std::size_t N>
inline void sort_lanes_default(float* buf) noexcept {
  sort_lanes_body<N>(buf);
}

#if GVLA_DETAIL_X86_DISPATCH
template <std::size_t N>
[[gnu::target("avx2")]] inline void sort_lanes_avx2(float* buf) noexcept {
  __m256 v[N];
  for (std::size_t w = 0; w < N; ++w) v[w] = _mm256_loadu_ps(buf + w * lookup_lanes);
  for (const auto& [a, b] : median_network<N>) {
    const __m256 x = v[a], y = v[b];
    v[a] = _mm256_min_ps(x, y);
    v[b] = _mm256_max_ps(x, y);
  }
  for (std::size_t w = 0; w < N; ++w) _mm256_storeu_ps(buf + w * lookup_lanes, v[w]);
}
#endif

template <std::size_t N>
inline void sort_lanes(float* buf, [[maybe_unused]] bool avx2) noexcept {
#if GVLA_DETAIL_X86_DISPATCH
  if (avx2) {
    sort_lanes_avx2<N>(buf);
    return;
  }
#endif
  sort_lanes_default<N>(buf);
}

/// @brief Batched lookups for radius R in {1, 2}: windows gathered into lanes (invalid
/// and off-image samples as +inf), sorted by a network, the median read per lane.
template <int R, class DepthT>
[[nodiscard]] inline std::size_t lookup_batched(const depth_view<DepthT>& depth, const lookup_plan& p,
                                                const pinhole& K, std::span<const Eigen::Vector2d> uv,
                                                std::span<Eigen::Vector3f> out, std::span<std::uint8_t> status) {
  constexpr int S = 2 * R + 1;
  constexpr std::size_t N = static_cast<std::size_t>(S * S);
  constexpr float inf = std::numeric_limits<float>::infinity();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const int W = depth.width(), H = depth.height();
#if GVLA_DETAIL_X86_DISPATCH
  const bool avx2 = cpu_has_avx2();
#else
  const bool avx2 = false;
#endif
  alignas(32) float buf[N * lookup_lanes];
  int count[lookup_lanes];
  std::uint8_t code[lookup_lanes];
  std::size_t ok = 0;
  for (std::size_t base = 0; base < uv.size(); base += lookup_lanes) {
    const int lanes = static_cast<int>(std::min<std::size_t>(lookup_lanes, uv.size() - base));
    for (int q = 0; q < lookup_lanes; ++q) {
      count[q] = 0;
      code[q] = 0;
      if (q >= lanes) {
        for (std::size_t w = 0; w < N; ++w) buf[w * lookup_lanes + static_cast<std::size_t>(q)] = inf;
        continue;
      }
      const Eigen::Vector2d& c = uv[base + static_cast<std::size_t>(q)];
      auto px = containing_pixel(c, W, H);
      if (!px) {
        code[q] = static_cast<std::uint8_t>(core_errc::out_of_range);
        for (std::size_t w = 0; w < N; ++w) buf[w * lookup_lanes + static_cast<std::size_t>(q)] = inf;
        continue;
      }
      int n = 0;
      std::size_t w = 0;
      const bool interior = px->x >= R && px->y >= R && px->x + R < W && px->y + R < H;
      for (int dy = -R; dy <= R; ++dy) {
        const int y = px->y + dy;
        const bool row_in = interior || (y >= 0 && y < H);
        const DepthT* row = row_in ? depth.pixels().row(y) : nullptr;
        for (int dx = -R; dx <= R; ++dx, ++w) {
          const int x = px->x + dx;
          float z = inf;
          if (interior || (row_in && x >= 0 && x < W)) {
            const float d = static_cast<float>(row[x]) * p.inv_scale;
            const bool v = p.range(d);
            z = v ? d : inf;
            n += v ? 1 : 0;
          }
          buf[w * lookup_lanes + static_cast<std::size_t>(q)] = z;
        }
      }
      count[q] = n;
    }
    sort_lanes<N>(buf, avx2);
    for (int q = 0; q < lanes; ++q) {
      const std::size_t i = base + static_cast<std::size_t>(q);
      if (code[q] == 0 && count[q] < p.min_valid) code[q] = static_cast<std::uint8_t>(core_errc::no_valid_depth);
      if (code[q] != 0) {
        out[i] = Eigen::Vector3f(nan, nan, nan);
        if (!status.empty()) status[i] = code[q];
        continue;
      }
      const auto n = static_cast<std::size_t>(count[q]);
      const float hi = buf[(n / 2) * lookup_lanes + static_cast<std::size_t>(q)];
      const double z = n % 2 == 1 ? static_cast<double>(hi)
                                  : 0.5 * (static_cast<double>(buf[(n / 2 - 1) * lookup_lanes +
                                                                   static_cast<std::size_t>(q)]) +
                                           static_cast<double>(hi));
      out[i] = K.unproject(uv[i], z).template cast<float>();
      if (!status.empty()) status[i] = 0;
      ++ok;
    }
  }
  return ok;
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
///         message says how many), `shape_mismatch` / `invalid_argument` for bad inputs, `invalid_settings`
///         (`opt.validate()`).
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
///
/// Same results as `lookup_point` per query (cast to float). Radii 1 and 2 run eight
/// queries at once through a sorting network (AVX2 when the CPU has it); other radii use
/// a selection per query.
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
  if (opt.radius == 2) return detail::lookup_batched<2>(depth, *plan, K, uv, out, status);
  if (opt.radius == 1) return detail::lookup_batched<1>(depth, *plan, K, uv, out, status);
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
