// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Stage `lift`: segments to 3D scene objects, each with the points of the frame
/// under its mask, a robust centre, and the target found.
///
/// Per segment: the mask's points (every valid pixel under it, back-projected with the
/// scene cloud's camera and depth range, whatever the scene's stride); their robust depth band
/// (`robust_depth_band`: median ± a MAD-scaled half width, cut at the first depth gap of more
/// than 2 cm on either side of the median); the mask cloud restricted to
/// the band (`clouds_world`) and its centroid (`scene_object::cloud_centre_world`, the
/// object's centre); `lift_options::sampling.k` well-spread mask pixels inside the band
/// (`sample_mask_points`) lifted with the robust lookup inside the band (`points_world`,
/// what the planner's prompt carries). Turn the band off with `depth_band_options::enabled`.
///
/// Objects keep the segments' order (`objects[i]` comes from `segments[i]`, and
/// `clouds_world[i]` is its mask's scene points), so later stages address the target by
/// index, never by comparing labels.
///
/// Steps (`stage_failure::step`): `"lift"` (a mask with too few valid points, a mask of
/// the wrong size, ...: `perception_errc` / `core_errc`, index = the segment), `"cloud"`
/// (the mask against the scene cloud), `"target"` (`perception_errc::no_target`: no
/// object has the `target` role). Thread-safety: a pure function.

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/stage.hpp"
#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/detail/depth_validity.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/geometry/scene_cloud.hpp"
#include "gvla/perception/lift.hpp"
#include "gvla/perception/object_mask.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace gvla {

/// @brief The robust depth band of an object, in two cuts of its mask's valid depths:
/// 1. `median ± half_width`, where `half_width = clamp(mad_scale * 1.4826 * MAD, min, max)`
///    (MAD = median absolute deviation from the median);
/// 2. within that, the depth-connected run about the median: sorted, the depths on each
///    side of the median are kept up to the first gap wider than `max_gap_m` between two
///    consecutive ones (compared with 1 µm of slack, `detail::gap_slack_m`: depths quantised
///    to a step that divides the gap, millimetres against 2 cm, then give the same band
///    whichever way they were converted to metres).
/// Depth outliers at mask edges (the table or a farther object seen through the mask's
/// border, flying pixels) fall outside it, so the object's points lie on its visible
/// surface, while the surface itself is continuous in depth and stays whole (a tall object
/// seen from the side, a toy's legs): the MAD cut alone would have to be narrow enough to
/// drop a background 6 cm behind and would then cut such objects short.
///
/// Defaults measured on real label masks (GraspNet-1Billion, M2T2): the centre of the band's
/// points is within 5 mm of the centroid of all the mask's valid points for 20 of 21 masks
/// (`mad_scale = 4` without the gap cut: 16), and no point below the table is kept.
struct depth_band_options {
  bool enabled{true};
  double mad_scale{6.0};             ///< > 0
  float min_half_width_m{0.02f};     ///< metres, > 0
  float max_half_width_m{0.25f};     ///< metres, >= min_half_width_m
  float max_gap_m{0.02f};            ///< metres, > 0; infinity turns the gap cut off

  [[nodiscard]] result<void> validate() const {
    if (!(std::isfinite(mad_scale) && mad_scale > 0.0))
      return make_error(perception_errc::invalid_settings, "depth_band_options::mad_scale must be finite and > 0");
    if (!(std::isfinite(min_half_width_m) && min_half_width_m > 0.0f))
      return make_error(perception_errc::invalid_settings, "depth_band_options::min_half_width_m must be finite and > 0");
    if (!(std::isfinite(max_half_width_m) && max_half_width_m >= min_half_width_m))
      return make_error(perception_errc::invalid_settings,
                        "depth_band_options::max_half_width_m must be finite and >= min_half_width_m");
    if (!(max_gap_m > 0.0f))  // NaN fails too
      return make_error(perception_errc::invalid_settings, "depth_band_options::max_gap_m must be > 0 (infinity: no gap cut)");
    return {};
  }
};

/// @brief A depth band `[lo, hi]`, metres (camera z).
struct depth_band {
  float lo{0.0f};
  float hi{std::numeric_limits<float>::infinity()};
  [[nodiscard]] bool contains(float z) const noexcept { return z >= lo && z <= hi; }
};

namespace detail {

/// @brief The `k`-th smallest value of `v` (0-based, `k < v.size()`), the value
/// `std::nth_element` puts at `k`. When every value is finite and not
/// negative (no -0 either), their bit patterns sort as the values do: one pass finds the
/// smallest and largest pattern, a second counts the values per bucket of at most 4096
/// buckets between them, and only the values of the bucket holding the `k`-th are
/// selected among (exactly). Other values: `std::nth_element` on all of them (the only
/// case that reorders `v`).
[[nodiscard]] GVLA_INLINE float kth_smallest(std::vector<float>& v, std::size_t k)
#if GVLA_HEADER_BODIES
{
  std::uint32_t lo = std::numeric_limits<std::uint32_t>::max(), hi = 0;
  for (const float f : v) {
    const auto b = std::bit_cast<std::uint32_t>(f);
    lo = std::min(lo, b);
    hi = std::max(hi, b);
  }
  if (hi >= 0x7F800000u) {  // +inf, NaN or a set sign bit
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
    return v[k];
  }
  const std::uint32_t range = hi - lo;
  if (range == 0) return v[k];
  const int shift = std::max(0, static_cast<int>(std::bit_width(range)) - 12);
  std::uint32_t count[4096] = {};
  for (const float f : v) ++count[(std::bit_cast<std::uint32_t>(f) - lo) >> shift];
  std::uint32_t bucket = 0;
  std::size_t below = 0;
  while (below + count[bucket] <= k) below += count[bucket++];
  if (shift == 0) return std::bit_cast<float>(lo + bucket);
  std::vector<float> in_bucket;
  in_bucket.reserve(count[bucket]);
  for (const float f : v)
    if (((std::bit_cast<std::uint32_t>(f) - lo) >> shift) == bucket) in_bucket.push_back(f);
  const auto at = in_bucket.begin() + static_cast<std::ptrdiff_t>(k - below);
  std::nth_element(in_bucket.begin(), at, in_bucket.end());
  return *at;
}
#else
;
#endif

}  // namespace detail

namespace detail {

/// @brief Slack of the gap cut, metres (see `depth_band_options`).
inline constexpr float gap_slack_m = 1e-6f;

/// @brief The depth-connected run of `depths_m` about `median` inside `[lo, hi]`
/// (`depth_band_options::max_gap_m`): the smallest and largest depth reached from the median
/// through consecutive (sorted) depths at most `gap + gap_slack_m` apart. Exact without sorting: the
/// depths fall into bins of `gap / 2` (so no gap inside a bin is wider than `gap`), each bin
/// keeps its smallest and largest depth, and the gaps between consecutive non-empty bins
/// are the only candidates. Bins are capped at 1 << 16; past that, a sort.
[[nodiscard]] GVLA_INLINE depth_band connected_run(std::span<const float> depths_m, float median, float lo, float hi, float gap)
#if GVLA_HEADER_BODIES
{
  const double w = 0.5 * static_cast<double>(gap);
  gap += gap_slack_m;
  const double span = static_cast<double>(hi) - static_cast<double>(lo);
  if (!(std::isfinite(median) && median >= lo && median <= hi && span >= 0.0 && std::isfinite(span)))
    return {lo, hi};  // not a band about a depth (the caller's contract): nothing to bin
  if (span / w > static_cast<double>(1 << 16)) {
    std::vector<float> z;
    for (const float d : depths_m)
      if (d >= lo && d <= hi) z.push_back(d);
    std::sort(z.begin(), z.end());
    const auto m = static_cast<std::size_t>(std::lower_bound(z.begin(), z.end(), median) - z.begin());
    std::size_t a = m, b = m;
    while (b + 1 < z.size() && z[b + 1] - z[b] <= gap) ++b;
    while (a > 0 && z[a] - z[a - 1] <= gap) --a;
    return {z[a], z[b]};
  }
  const auto nb = static_cast<std::size_t>(span / w) + 1;
  std::vector<float> bmin(nb, std::numeric_limits<float>::infinity()), bmax(nb, -std::numeric_limits<float>::infinity());
  auto bin = [&](float d) {
    return std::min(nb - 1, static_cast<std::size_t>((static_cast<double>(d) - static_cast<double>(lo)) / w));
  };
  for (const float d : depths_m) {
    if (!(d >= lo && d <= hi)) continue;
    const std::size_t b = bin(d);
    bmin[b] = std::min(bmin[b], d);
    bmax[b] = std::max(bmax[b], d);
  }
  const std::size_t m = bin(median);
  float top = bmax[m], bottom = bmin[m];
  for (std::size_t b = m + 1; b < nb; ++b) {
    if (bmin[b] > bmax[b]) continue;  // empty
    if (bmin[b] - top > gap) break;
    top = bmax[b];
  }
  for (std::size_t b = m; b-- > 0;) {
    if (bmin[b] > bmax[b]) continue;
    if (bottom - bmax[b] > gap) break;
    bottom = bmin[b];
  }
  return {bottom, top};
}
#else
;
#endif

}  // namespace detail

/// @brief The robust band of `depths_m` (finite, > 0), see `depth_band_options`; the whole
/// range when the band is off or there is no depth. With the gap cut on, `lo` and `hi` are
/// the smallest and largest depth kept.
[[nodiscard]] GVLA_INLINE depth_band robust_depth_band(std::vector<float> depths_m, const depth_band_options& opt)
#if GVLA_HEADER_BODIES
{
  if (!opt.enabled || depths_m.empty()) return {};
  const std::size_t mid = depths_m.size() / 2;
  std::vector<float> dev = depths_m;
  const float median = detail::kth_smallest(dev, mid);
  for (float& d : dev) d = std::abs(d - median);
  const double mad = detail::kth_smallest(dev, mid);
  const float half = static_cast<float>(
      std::clamp(opt.mad_scale * 1.4826 * mad, static_cast<double>(opt.min_half_width_m), static_cast<double>(opt.max_half_width_m)));
  const float lo = median - half, hi = median + half;
  // Outside the contract (a NaN or infinite median): the MAD cut's band, no bins.
  if (!std::isfinite(opt.max_gap_m) || !std::isfinite(lo) || !std::isfinite(hi)) return {lo, hi};
  return detail::connected_run(depths_m, median, lo, hi, opt.max_gap_m);
}
#else
;
#endif

/// @brief An object's mask cloud within its depth band.
struct banded_cloud {
  point_cloud cloud_world;  ///< the scene points under the mask whose depth is inside the band (world, pixel indices)
  depth_band band;          ///< camera z, metres
  std::size_t outliers{0};  ///< mask points outside the band
};

/// @brief The scene points under `mask`, restricted to their robust depth band (the rule of
/// the lift stage, also used by `gvla filter-grasps --mask`). The points are every valid
/// pixel under the mask, whatever the scene's stride: they are back-projected from `depth`
/// with the scene's camera and depth range (the values of a stride-1 scene's `under(mask)`).
/// @return the cloud and band, or `core_errc::shape_mismatch` (mask vs scene / depth),
///   `perception_errc::invalid_settings` (bad band options).
template <class DepthT, mask_like M>
[[nodiscard]] result<banded_cloud> banded_mask_cloud(const scene_cloud& scene, const depth_view<DepthT>& depth,
                                                     const M& mask, const depth_band_options& opt = {}) {
  return banded_mask_cloud(scene, depth, mask, std::nullopt, opt);
}

/// @brief As above, with the mask's bounding box when the caller has it (any rectangle
/// inside the frame holding every set pixel; only it is read): the same cloud.
/// @return also `core_errc::out_of_range` for a rectangle not inside the frame.
template <class DepthT, mask_like M>
[[nodiscard]] result<banded_cloud> banded_mask_cloud(const scene_cloud& scene, const depth_view<DepthT>& depth,
                                                     const M& mask, const std::optional<pixel_roi>& bounds,
                                                     const depth_band_options& opt = {}) {
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  if (depth.width() != scene.width() || depth.height() != scene.height())
    return make_error(core_errc::shape_mismatch, "the depth image is not the scene cloud's");
  if (mask.width() != scene.width() || mask.height() != scene.height())
    return make_error(core_errc::shape_mismatch, "mask is " + std::to_string(mask.width()) + "x" +
                                                     std::to_string(mask.height()) + ", the scene " +
                                                     std::to_string(scene.width()) + "x" + std::to_string(scene.height()));
  backproject_options bo;
  bo.min_depth = scene.range().min_depth;
  bo.max_depth = scene.range().max_depth;
  bo.frame = cloud_frame::world;
  if (bounds) {
    if (auto ok = detail::check_bounds_inside(*bounds, scene.width(), scene.height(), "bounds"); !ok)
      return forward_error(std::move(ok.error()));
    if (bounds->width == 0 || bounds->height == 0) {  // an empty rectangle holds no point
      banded_cloud none;
      none.band = robust_depth_band({}, opt);
      return none;
    }
    bo.roi = *bounds;
  }
  auto c = backproject(depth, mask, scene.cam(), bo);
  if (!c) return forward_error(std::move(c.error()));
  const auto w = static_cast<std::uint32_t>(scene.width());
  std::vector<float> z;
  z.reserve(c->size());
  // The pixel indices ascend (row-major), so the row is tracked instead of divided out.
  // Metres as the lift kernels and the sampler compute them (`value * (1 / scale)`), so the
  // band's ends, which are depths of the mask, compare equal to the sampler's depths.
  const float inv_scale = 1.0f / depth.depth_scale();
  std::uint32_t y = 0, row = 0;
  for (const std::uint32_t p : c->pixel_index) {
    while (p - row >= w) {
      ++y;
      row += w;
    }
    z.push_back(detail::to_metres(depth.pixels()(static_cast<int>(p - row), static_cast<int>(y)), inv_scale));
  }
  banded_cloud out;
  out.band = robust_depth_band(z, opt);
  // The points inside the band, compacted in place (order kept) and moved out.
  point_cloud& pc = *c;
  std::size_t n = 0;
  for (std::size_t k = 0; k < pc.size(); ++k)
    if (out.band.contains(z[k])) {
      pc.xyz[n] = pc.xyz[k];
      pc.pixel_index[n] = pc.pixel_index[k];
      ++n;
    }
  out.outliers = pc.size() - n;
  pc.xyz.resize(n);
  pc.pixel_index.resize(n);
  out.cloud_world = std::move(pc);
  return out;
}

/// @brief What the `lift` stage produced.
struct lift_report {
  std::vector<scene_object> objects;      ///< one per segment, segment order
  std::vector<lift_drop> drops;           ///< points that could not be lifted
  std::vector<point_cloud> clouds_world;  ///< per object: its mask's scene points within its depth band (world, with pixel indices)
  std::vector<depth_band> bands;          ///< per object: its depth band (camera z, metres)
  std::optional<std::size_t> target{};    ///< index of the first object with the `target` role

  /// @brief The target object, or nullptr.
  [[nodiscard]] const scene_object* target_object() const noexcept { return target ? &objects[*target] : nullptr; }
};

/// @brief Lifts `segments` (see the file doc).
/// @param depth, cam the frame's depth and camera
/// @param scene the frame's scene cloud (`scene_cloud::create` on the same depth and camera)
/// @param segments the perceive stage's segments (masks of the depth's size)
/// @param opt sampling, lookup and minimum points
/// Example: `auto lifted = gvla::lift_stage(frame.depth, frame.cam, scene, perceived.report.segments);`
template <class DepthT>
[[nodiscard]] stage_result<lift_report> lift_stage(const depth_view<DepthT>& depth, const camera& cam,
                                                   const scene_cloud& scene, std::span<const object_mask> segments,
                                                   const lift_options& opt = {}, const depth_band_options& band = {}) {
  stage_result<lift_report> out;
  lift_report& r = out.report;
  if (auto ok = band.validate(); !ok) return std::move(out.fail("settings", std::move(ok.error())));
  r.clouds_world.reserve(segments.size());
  r.bands.reserve(segments.size());
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const object_mask& s = segments[i];
    if (auto ok = check_score(s); !ok) {
      ok.error().index = i;
      return std::move(out.fail("lift", std::move(ok.error())));
    }
    // The mask's bounding box, found once (one pass over the mask) and shared by its cloud
    // and its sampling; none when the mask has another size or no pixel set.
    std::optional<pixel_roi> box;
    if (s.mask.width() == depth.width() && s.mask.height() == depth.height())
      box = detail::mask_bounds(s.mask_view(), depth.width(), depth.height());
    if (!box) {
      auto ok = check_segment(s, depth.pixels());  // fails: the mask's size, or no pixel set
      error e = ok ? make_error(perception_errc::empty_mask, "mask of '" + s.label + "' is empty").value() : ok.error();
      e.index = i;
      return std::move(out.fail("lift", std::move(e)));
    }
    auto bc = banded_mask_cloud(scene, depth, s.mask_view(), box, band);
    if (!bc) {
      bc.error().index = i;
      return std::move(out.fail("cloud", std::move(bc.error())));
    }
    const depth_band b = bc->band;
    point_cloud kept = std::move(bc->cloud_world);
    lift_options o = opt;
    o.sampling.min_depth = std::max(o.sampling.min_depth, b.lo);
    o.sampling.max_depth = std::min(o.sampling.max_depth, b.hi);
    o.lookup.min_depth = std::max(o.lookup.min_depth, b.lo);
    o.lookup.max_depth = std::min(o.lookup.max_depth, b.hi);
    auto px = sample_mask_points(depth, s.mask_view(), cam.intrinsics, o.sampling, *box);
    if (!px) {
      error e = px.error();
      e.index = i;
      if (e.code == core_errc::too_few_points) e.code = make_error_code(perception_errc::too_few_points);
      return std::move(out.fail("lift", std::move(e)));
    }
    std::vector<Eigen::Vector2d> uv;
    uv.reserve(px->size());
    for (const pixel& p : *px) uv.emplace_back(p.x, p.y);
    auto obj = lift_pixels(depth, cam, s.label, s.role, s.score, uv, o, r.drops, i);
    if (!obj) return std::move(out.fail("lift", std::move(obj.error())));
    if (!kept.empty()) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (const auto& p : kept.xyz) sum += p.cast<double>();
      obj->cloud_centre_world = sum / static_cast<double>(kept.size());
    }
    r.objects.push_back(std::move(*obj));
    r.clouds_world.push_back(std::move(kept));
    r.bands.push_back(b);
  }
  for (std::size_t i = 0; i < r.objects.size(); ++i)
    if (r.objects[i].role == object_role::target) {
      r.target = i;
      return out;
    }
  return std::move(out.fail("target", make_error(perception_errc::no_target, "no segmented object has the target role")));
}

#if GVLA_INSTANTIATE
// gvla::compiled carries these two (gvla/core/config.hpp).
GVLA_EXTERN_TEMPLATE stage_result<lift_report> lift_stage<float>(const depth_view<float>&, const camera&, const scene_cloud&,
                                                                 std::span<const object_mask>, const lift_options&,
                                                                 const depth_band_options&);
GVLA_EXTERN_TEMPLATE stage_result<lift_report> lift_stage<std::uint16_t>(const depth_view<std::uint16_t>&, const camera&,
                                                                         const scene_cloud&, std::span<const object_mask>,
                                                                         const lift_options&, const depth_band_options&);
#endif

}  // namespace gvla
