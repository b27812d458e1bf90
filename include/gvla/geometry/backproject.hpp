// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Back-projection: a depth image (and optionally a mask, an RGB image) to a
/// point cloud in the camera (optical) frame or the world frame.
///
/// A pixel `(x, y)` with depth `z` metres becomes
/// `p_camera = ((x - cx) / fx * z, (y - cy) / fy * z, z)` (pixel-centre convention,
/// see camera.hpp), and `p_world = T_world_camera * p_camera` for `cloud_frame::world`.
///
/// **Valid depth.** `z = value * (1 / depth_scale)` is valid when it is finite, `z > 0` and
/// `min_depth <= z <= max_depth`. Everything else (0, NaN, +-inf, negative, out of
/// range) never becomes a point (in the organised output it is a NaN point).
///
/// **Arithmetic.** Points are computed in `float`: `z = value * (1 / depth_scale)`,
/// `x = ((x_px - cx) * (1 / fx)) * z` (and y alike), the world transform in float.
/// The result is within a few float ulps of the exact double computation. On x86-64
/// with GCC or Clang the dense kernels are compiled three times (baseline, AVX2 and
/// AVX-512) and the widest version the CPU has is picked at run time; all give
/// identical results (no FMA contraction in any of them).
///
/// **Threading.** All functions are pure: concurrent calls on the same inputs are safe;
/// concurrent calls must not share output buffers.

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/geometry/detail/backproject_kernels.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>


namespace gvla {

/// @brief A rectangle of pixels: columns `[x, x + width)`, rows `[y, y + height)`.
/// It must lie inside the image (else `core_errc::out_of_range`) and be non-empty
/// (`width, height >= 1`, else `core_errc::invalid_settings`).
struct pixel_roi {
  int x{0}, y{0}, width{0}, height{0};
  friend constexpr bool operator==(const pixel_roi&, const pixel_roi&) = default;
};

namespace detail {

/// @brief Nothing, or `core_errc::out_of_range` unless the rectangle `b` (width and height
/// >= 0; an empty one is allowed) lies inside a `W x H` image; the message names `what`.
[[nodiscard]] GVLA_INLINE result<void> check_bounds_inside(const pixel_roi& b, int W, int H, const char* what)
#if GVLA_HEADER_BODIES
{
  if (b.x >= 0 && b.y >= 0 && b.width >= 0 && b.height >= 0 && b.x <= W - b.width && b.y <= H - b.height) return {};
  return make_error(core_errc::out_of_range, std::string(what) + " (" + std::to_string(b.x) + ", " +
                                                 std::to_string(b.y) + ", " + std::to_string(b.width) + "x" +
                                                 std::to_string(b.height) + ") are not inside the " +
                                                 std::to_string(W) + "x" + std::to_string(H) + " image");
}
#else
;
#endif

}  // namespace detail

/// @brief The frame back-projected points are expressed in.
enum class cloud_frame : unsigned char {
  camera,  ///< the optical frame of the camera (x right, y down, z forward)
  world,   ///< `camera::T_world_camera * p_camera`
};

/// @brief Settings of the back-projection.
struct backproject_options {
  float min_depth{0.0f};  ///< metres, not NaN; a depth d is valid when finite, d > 0, min_depth <= d <= max_depth
  float max_depth{std::numeric_limits<float>::infinity()};  ///< metres, not NaN, >= min_depth (may be +inf)
  int stride{1};                ///< sample every stride-th pixel in x and y (>= 1), starting at the roi corner
  std::optional<pixel_roi> roi{};  ///< restrict to this rectangle (full image when unset); see `pixel_roi`
  cloud_frame frame{cloud_frame::camera};  ///< `camera` or `world`; world uses cam.T_world_camera

  /// @brief Nothing, or `core_errc::invalid_settings` naming the first field outside its
  /// domain. Where the roi lies (inside the image or not, negative corners included) is
  /// checked against the image (`out_of_range`).
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = core_errc::invalid_settings;
    if (std::isnan(min_depth)) return setting_error(code, "backproject_options::min_depth", "must not be NaN", min_depth);
    if (!(max_depth >= min_depth))
      return setting_error(code, "backproject_options::max_depth", "must be >= min_depth and not NaN", max_depth);
    if (stride < 1) return setting_error(code, "backproject_options::stride", "must be >= 1", stride);
    if (roi) {
      if (roi->width < 1) return setting_error(code, "backproject_options::roi.width", "must be >= 1", roi->width);
      if (roi->height < 1) return setting_error(code, "backproject_options::roi.height", "must be >= 1", roi->height);
    }
    if (frame != cloud_frame::camera && frame != cloud_frame::world)
      return setting_error(code, "backproject_options::frame", "must be camera or world", frame);
    return {};
  }
};

namespace detail {

template <class DepthT>
[[nodiscard]] inline result<lift_plan> make_lift_plan(const depth_view<DepthT>& depth, const camera& cam,
                                                      const backproject_options& opt) {
  const pinhole& K = cam.intrinsics;
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  if (auto ok = check_depth_and_intrinsics(depth, K); !ok) return forward_error(ok.error());
  auto range = depth_range::create(opt.min_depth, opt.max_depth);
  if (!range) return forward_error(range.error());
  lift_plan p;
  p.range = *range;
  pixel_roi roi{0, 0, depth.width(), depth.height()};
  if (opt.roi) {
    roi = *opt.roi;
    if (roi.x < 0 || roi.y < 0 || roi.x > depth.width() - roi.width || roi.y > depth.height() - roi.height)
      return make_error(core_errc::out_of_range,
                        "roi (" + std::to_string(roi.x) + ", " + std::to_string(roi.y) + ", " +
                            std::to_string(roi.width) + "x" + std::to_string(roi.height) + ") is not inside the " +
                            std::to_string(depth.width()) + "x" + std::to_string(depth.height()) + " image");
  }
  p.x0 = roi.x;
  p.y0 = roi.y;
  p.stride = opt.stride;
  p.nx = (roi.width - 1) / opt.stride + 1;
  p.ny = (roi.height - 1) / opt.stride + 1;
  p.width = depth.width();
  p.inv_scale = 1.0f / depth.depth_scale();
  p.cx = static_cast<float>(K.cx);
  p.cy = static_cast<float>(K.cy);
  p.ifx = static_cast<float>(1.0 / K.fx);
  p.ify = static_cast<float>(1.0 / K.fy);
  if (opt.frame == cloud_frame::world) {
    const Eigen::Matrix4d& T = cam.T_world_camera.matrix();
    if (!T.allFinite()) return make_error(core_errc::invalid_argument, "T_world_camera has a non-finite entry");
    p.world = true;
    for (int c = 0; c < 3; ++c) {
      for (int r = 0; r < 3; ++r) p.R[c * 3 + r] = static_cast<float>(T(r, c));
      p.t[c] = static_cast<float>(T(c, 3));
    }
  }
#if GVLA_DETAIL_AVX512
  p.compress_store = cpu_prefers_compress_store();
#endif
  return p;
}

}  // namespace detail


/// @brief Back-projects every valid sampled pixel into caller buffers (unorganised,
/// row-major order). Allocates nothing.
///
/// @tparam DepthT `float` or `std::uint16_t`; metres = value * (1 / depth_scale).
/// @param[in] depth the depth image; must have the size of `cam.intrinsics`.
/// @param[in] cam intrinsics (and `T_world_camera` when `opt.frame == cloud_frame::world`).
/// @param[in] opt depth range (metres), stride, roi, output frame.
/// @param[out] xyz_out receives the points (metres, in `opt.frame`); entries past the
///        returned count are unspecified (they may have been written).
/// @param[out] pixel_out when non-empty, receives the source pixel index `y * width + x`
///        of each point; it must then be at least as large as the count too.
/// @return the number of points, or `core_errc::shape_mismatch` (depth vs intrinsics),
///        `invalid_settings` (`opt.validate()`: stride < 1, NaN or crossed depth range, empty
///        roi), `invalid_argument` (bad intrinsics, non-finite pose), `out_of_range` (roi not
///        inside the image), `too_large`
///        (image side > `max_image_side`), `empty_input` (0x0 image), `buffer_too_small`
///        (the message says how many points are needed; buffer contents unspecified).
/// Example:
/// @code
///   std::vector<Eigen::Vector3f> pts(depth.pixels().size());
///   auto n = gvla::backproject_into(depth, cam, {}, pts);
///   if (n) pts.resize(*n);
/// @endcode
template <class DepthT>
[[nodiscard]] result<std::size_t> backproject_into(const depth_view<DepthT>& depth, const camera& cam,
                                                   const backproject_options& opt,
                                                   std::span<Eigen::Vector3f> xyz_out,
                                                   std::span<std::uint32_t> pixel_out = {}) {
  auto plan = detail::make_lift_plan(depth, cam, opt);
  if (!plan) return forward_error(plan.error());
  const std::size_t cap = *detail::output_capacity(xyz_out, pixel_out);
  float* out = xyz_out.empty() ? nullptr : xyz_out.front().data();
  std::uint32_t* pix = pixel_out.empty() ? nullptr : pixel_out.data();
  const auto& img = depth.pixels();
  detail::lift_outcome r;
  if (plan->world) {
    r = pix ? detail::lift_dense<DepthT, true, true>(*plan, img, out, pix, cap)
            : detail::lift_dense<DepthT, true, false>(*plan, img, out, pix, cap);
  } else {
    r = pix ? detail::lift_dense<DepthT, false, true>(*plan, img, out, pix, cap)
            : detail::lift_dense<DepthT, false, false>(*plan, img, out, pix, cap);
  }
  if (r.overflow) return detail::too_small_error(detail::count_dense(*plan, img), cap);
  return r.written;
}

/// @brief As above, restricted to the pixels where `mask` is set.
///
/// @param[in] mask any `mask_like` of the depth's size (`binary_mask`, `label_mask`, ...);
///        for `binary_mask` and `label_mask<std::uint8_t>` with stride 1, depth is read only
///        where the mask is set.
/// @return as above; a mask of another size is `core_errc::shape_mismatch`. An empty
///        mask gives 0 points (not an error).
template <class DepthT, mask_like M>
[[nodiscard]] result<std::size_t> backproject_into(const depth_view<DepthT>& depth, const M& mask, const camera& cam,
                                                   const backproject_options& opt,
                                                   std::span<Eigen::Vector3f> xyz_out,
                                                   std::span<std::uint32_t> pixel_out = {}) {
  auto plan = detail::make_lift_plan(depth, cam, opt);
  if (!plan) return forward_error(plan.error());
  if (auto ok = check_same_shape(mask, depth, "mask and depth"); !ok) return forward_error(ok.error());
  const std::size_t cap = *detail::output_capacity(xyz_out, pixel_out);
  float* out = xyz_out.empty() ? nullptr : xyz_out.front().data();
  std::uint32_t* pix = pixel_out.empty() ? nullptr : pixel_out.data();
  const auto& img = depth.pixels();
  detail::lift_outcome r;
  if (plan->world) {
    r = pix ? detail::lift_masked<DepthT, M, true, true>(*plan, img, mask, out, pix, cap)
            : detail::lift_masked<DepthT, M, true, false>(*plan, img, mask, out, pix, cap);
  } else {
    r = pix ? detail::lift_masked<DepthT, M, false, true>(*plan, img, mask, out, pix, cap)
            : detail::lift_masked<DepthT, M, false, false>(*plan, img, mask, out, pix, cap);
  }
  if (r.overflow) return detail::too_small_error(detail::count_masked(*plan, img, mask), cap);
  return r.written;
}

namespace detail {
/// @brief The owning back-projection into `pc`, reusing its storage: `pc.xyz` and
/// `pc.pixel_index` are sized for every sampled pixel (no zeroing), filled, and cut to the
/// valid count; `pc.rgb` is cleared. With `shrink`, the vectors are shrunk to fit when more
/// than half the pixels are invalid (a fresh cloud; a reused one keeps its capacity). On an
/// error `pc` is left empty.
template <class DepthT>
[[nodiscard]] result<void> backproject_reusing(const depth_view<DepthT>& depth, const camera& cam,
                                               const backproject_options& opt, point_cloud& pc, bool shrink) {
  pc.clear();
  auto plan = detail::make_lift_plan(depth, cam, opt);
  if (!plan) return forward_error(plan.error());
  const std::size_t cap = plan->candidates();
  pc.xyz.resize(cap);  // Eigen::Vector3f's default constructor leaves the floats unwritten
  pc.pixel_index.resize(cap);  // and index_vector does not zero
  float* out = pc.xyz.front().data();
  std::uint32_t* pix = pc.pixel_index.data();
  const detail::lift_outcome r = plan->world ? detail::lift_dense<DepthT, true, true>(*plan, depth.pixels(), out, pix, cap)
                                             : detail::lift_dense<DepthT, false, true>(*plan, depth.pixels(), out, pix, cap);
  pc.xyz.resize(r.written);
  pc.pixel_index.resize(r.written);
  if (shrink && r.written < cap / 2) {
    pc.xyz.shrink_to_fit();
    pc.pixel_index.shrink_to_fit();
  }
  return {};
}
}  // namespace detail

/// @brief Owning back-projection: fills `point_cloud::xyz` and `pixel_index` (row-major).
///
/// One pass: the storage is sized for every sampled pixel (left unwritten: `Eigen::Vector3f`
/// and `index_vector` do not zero on `resize`), the dense kernel writes into it, and the
/// vectors are then cut to the valid count (their capacity may exceed their size by the
/// invalid pixels; when more than half the pixels are invalid the vectors are shrunk to
/// fit).
/// @return as `backproject_into` (never `buffer_too_small`).
/// Example: `auto cloud = gvla::backproject(s.depth_view_m(), s.cam);`
template <class DepthT>
[[nodiscard]] result<point_cloud> backproject(const depth_view<DepthT>& depth, const camera& cam,
                                              const backproject_options& opt = {}) {
  point_cloud pc;
  if (auto ok = detail::backproject_reusing(depth, cam, opt, pc, true); !ok) return forward_error(std::move(ok.error()));
  return pc;
}

/// @brief Owning masked back-projection (see the masked `backproject_into`).
///
/// For `binary_mask` and `label_mask<std::uint8_t>` with stride 1: a first pass finds each
/// row's first and last set pixel (searching from both ends, so it does not read between
/// them), the storage is sized for those extents (left unwritten), and the lift reads the
/// mask again only inside them and depth only in its runs of set pixels. When the valid
/// points fill less than half of it (a mask with holes, or with far-apart parts on the same
/// rows) the storage is shrunk to fit. Other masks: a counting pass, then the lift.
template <class DepthT, mask_like M>
[[nodiscard]] result<point_cloud> backproject(const depth_view<DepthT>& depth, const M& mask, const camera& cam,
                                              const backproject_options& opt = {}) {
  auto plan = detail::make_lift_plan(depth, cam, opt);
  if (!plan) return forward_error(plan.error());
  if (auto ok = check_same_shape(mask, depth, "mask and depth"); !ok) return forward_error(ok.error());
  point_cloud pc;
  if constexpr (detail::is_byte_mask_v<M>) {
    if (plan->stride == 1) {
      std::vector<detail::mask_extent> extents;
      extents.reserve(static_cast<std::size_t>(plan->ny));
      const std::size_t cap = detail::collect_extents(*plan, mask, extents);
      if (cap == 0) return pc;
      pc.xyz.resize(cap);  // uninitialised floats, as above
      pc.pixel_index.resize(cap);
      const auto& img = depth.pixels();
      float* out = pc.xyz.front().data();
      std::uint32_t* pix = pc.pixel_index.data();
      // The storage holds every pixel of the extents, so the lift cannot run out of room.
      const std::size_t n =
          (plan->world ? detail::lift_masked<DepthT, M, true, true>(*plan, img, mask, out, pix, cap, extents)
                       : detail::lift_masked<DepthT, M, false, true>(*plan, img, mask, out, pix, cap, extents))
              .written;
      pc.xyz.resize(n);
      pc.pixel_index.resize(n);
      if (n < cap / 2) {
        pc.xyz.shrink_to_fit();
        pc.pixel_index.shrink_to_fit();
      }
      return pc;
    }
  }
  const std::size_t n = detail::count_masked(*plan, depth.pixels(), mask);
  pc.xyz.resize(n);
  pc.pixel_index.resize(n);
  auto r = backproject_into(depth, mask, cam, opt, std::span<Eigen::Vector3f>(pc.xyz),
                            std::span<std::uint32_t>(pc.pixel_index));
  if (!r) return forward_error(r.error());
  return pc;
}

/// @brief Owning back-projection with colour: also fills `point_cloud::rgb` from the
/// registered RGB image (same size as the depth, else `core_errc::shape_mismatch`).
template <class DepthT>
[[nodiscard]] result<point_cloud> backproject(const depth_view<DepthT>& depth, image_view<rgb8> rgb,
                                              const camera& cam, const backproject_options& opt = {}) {
  if (auto ok = check_same_shape(rgb, depth, "rgb and depth"); !ok) return forward_error(ok.error());
  auto pc = backproject(depth, cam, opt);
  if (!pc) return pc;
  const auto W = static_cast<std::uint32_t>(depth.width());
  pc->rgb.resize(pc->xyz.size());
  for (std::size_t i = 0; i < pc->xyz.size(); ++i) {
    const std::uint32_t idx = pc->pixel_index[i];
    pc->rgb[i] = rgb(static_cast<int>(idx % W), static_cast<int>(idx / W));
  }
  return pc;
}

/// @brief Organised back-projection: an image of `ny x nx` points (the roi sampled with the
/// stride), NaN xyz where the depth is invalid.
/// @return as `backproject_into`.
template <class DepthT>
[[nodiscard]] result<image<Eigen::Vector3f>> backproject_organized(const depth_view<DepthT>& depth,
                                                                   const camera& cam,
                                                                   const backproject_options& opt = {}) {
  auto plan = detail::make_lift_plan(depth, cam, opt);
  if (!plan) return forward_error(plan.error());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  image<Eigen::Vector3f> out(plan->nx, plan->ny, Eigen::Vector3f(nan, nan, nan));
  for (int j = 0; j < plan->ny; ++j) {
    const int y = plan->y0 + j * plan->stride;
    const detail::row_consts rc = detail::make_row_consts(*plan, y);
    const DepthT* src = depth.pixels().row(y);
    for (int i = 0; i < plan->nx; ++i) {
      const int x = plan->x0 + i * plan->stride;
      const float z = static_cast<float>(src[x]) * plan->inv_scale;
      if (!plan->range(z)) continue;
      if (plan->world)
        detail::lift_one<true>(*plan, rc, static_cast<float>(x), z, out(i, j).data());
      else
        detail::lift_one<false>(*plan, rc, static_cast<float>(x), z, out(i, j).data());
    }
  }
  return out;
}

}  // namespace gvla
