// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `scene_cloud`: a frame's depth back-projected **once** (world frame, every valid
/// pixel of its stride, row-major, with pixel indices), and the views the stages take of it
/// without back-projecting again: the stride-`s` subsample the collision filter uses, and
/// the points under an object's mask.
///
/// A scene of stride `k` (`create(..., k)`, default 1) holds the valid pixels whose column
/// and row are multiples of `k`: exactly the points `backproject(depth, cam, {stride = k,
/// frame = world})` gives (same pixels, same order, same float values: the kernels compute
/// each pixel alone). `scene.strided(s)` keeps the stored points whose column and row are
/// multiples of `s` (for `s` a multiple of `k`, the stride-`s` back-projection), and
/// `scene.under(mask)` the stored points under the mask (at stride 1, those of the masked
/// `backproject`). The pipeline builds its scene at the grasp filter's stride (2): the
/// filter then reads the scene's own points, and the lift stage back-projects each mask's
/// pixels itself (`banded_mask_cloud`), so nothing needs every pixel of the frame.
///
/// Memory: 16 bytes per stored point (12 for the point, 4 for its pixel index), e.g.
/// 14.7 MB for a fully valid 1280 x 720 frame at stride 1, 3.7 MB at stride 2.
/// Thread-safety: concurrent reads are safe; `recreate` is a write (no reader may run alongside).

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/geometry/backproject.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace gvla {

/// @brief The valid depth range of a scene back-projection (metres).
struct scene_depth_range {
  float min_depth{0.05f};  ///< metres, >= 0
  float max_depth{5.0f};   ///< metres, > min_depth (may be +inf)

  /// @brief `core_errc::invalid_settings`-style check: `core_errc::invalid_argument` naming
  /// the field unless `0 <= min_depth < max_depth` (NaN fails).
  [[nodiscard]] result<void> validate() const {
    if (!(min_depth >= 0.0f) || !(min_depth < std::numeric_limits<float>::infinity()))
      return make_error(core_errc::invalid_argument,
                        "scene_depth_range::min_depth must be finite and >= 0, got " + std::to_string(min_depth));
    if (!(max_depth > min_depth))
      return make_error(core_errc::invalid_argument, "scene_depth_range::max_depth must be greater than min_depth, got " +
                                                         std::to_string(max_depth));
    return {};
  }
};

/// @brief A frame's scene, back-projected once (see the file doc).
class scene_cloud {
 public:
  scene_cloud() = default;

  /// @brief Back-projects every valid pixel of `depth` whose column and row are multiples
  /// of `stride` (in [1, 64]; 1: every valid pixel) into the world frame.
  /// @return the scene, or `core_errc::invalid_argument` (a stride outside [1, 64], a bad
  ///   range), or the back-projection's errors (`core_errc::shape_mismatch`,
  ///   `invalid_argument`, `too_large`, `empty_input`).
  /// Example: `auto scene = gvla::scene_cloud::create(frame.depth, frame.cam);`
  template <class DepthT>
  [[nodiscard]] static result<scene_cloud> create(const depth_view<DepthT>& depth, const camera& cam,
                                                  const scene_depth_range& range = {}, int stride = 1) {
    scene_cloud s;
    if (auto ok = s.recreate(depth, cam, range, stride); !ok) return forward_error(std::move(ok.error()));
    return s;
  }

  /// @brief As `create`, into this scene, reusing its storage: a scene rebuilt for each
  /// frame of the same size allocates nothing after the first (what the pipeline does with
  /// the scene it keeps between runs). The capacity stays that of the largest frame seen.
  /// @return as `create`; on an error the scene is left empty (size 0, width and height 0).
  template <class DepthT>
  [[nodiscard]] result<void> recreate(const depth_view<DepthT>& depth, const camera& cam,
                                      const scene_depth_range& range = {}, int stride = 1) {
    points_.clear();
    row_begin_.clear();
    width_ = height_ = 0;
    if (auto ok = range.validate(); !ok) return forward_error(ok.error());
    if (stride < 1 || stride > 64)
      return make_error(core_errc::invalid_argument, "scene_cloud stride must be in [1, 64], got " + std::to_string(stride));
    backproject_options o;
    o.min_depth = range.min_depth;
    o.max_depth = range.max_depth;
    o.stride = stride;
    o.frame = cloud_frame::world;
    if (auto ok = detail::backproject_reusing(depth, cam, o, points_, false); !ok) return forward_error(std::move(ok.error()));
    width_ = depth.width();
    height_ = depth.height();
    stride_ = stride;
    range_ = range;
    cam_ = cam;
    // row_begin_[y]: the first point of row y. The points are row-major (pixel indices
    // ascending), so it is the first point whose index is at least y * width: a binary
    // search per row (the height's worth of them, not a walk over every point).
    const auto h = static_cast<std::size_t>(height_);
    const auto w = static_cast<std::uint64_t>(width_);
    row_begin_.assign(h + 1, 0);
    const index_vector& pix = points_.pixel_index;
    auto from = pix.begin();
    for (std::size_t y = 0; y <= h; ++y) {
      const std::uint64_t first = y * w;
      from = std::lower_bound(from, pix.end(), first,
                              [](std::uint32_t p, std::uint64_t v) { return static_cast<std::uint64_t>(p) < v; });
      row_begin_[y] = static_cast<std::size_t>(from - pix.begin());
    }
    return {};
  }

  /// @brief Every stored point (the valid pixels of the stride), world frame, row-major,
  /// with `pixel_index` (y * width + x).
  [[nodiscard]] const point_cloud& points() const noexcept { return points_; }
  /// @brief The stride the scene was back-projected at (1: every valid pixel).
  [[nodiscard]] int stride() const noexcept { return stride_; }
  /// @brief The depth range the scene was back-projected with.
  [[nodiscard]] const scene_depth_range& range() const noexcept { return range_; }
  /// @brief The camera the scene was back-projected with.
  [[nodiscard]] const camera& cam() const noexcept { return cam_; }
  [[nodiscard]] std::size_t size() const noexcept { return points_.size(); }
  [[nodiscard]] bool empty() const noexcept { return points_.empty(); }
  [[nodiscard]] int width() const noexcept { return width_; }
  [[nodiscard]] int height() const noexcept { return height_; }
  /// @brief The bytes its storage holds (capacity, not size: what `recreate` reuses).
  [[nodiscard]] std::size_t storage_bytes() const noexcept {
    return points_.xyz.capacity() * sizeof(Eigen::Vector3f) + points_.rgb.capacity() * sizeof(rgb8) +
           points_.pixel_index.capacity() * sizeof(std::uint32_t) + row_begin_.capacity() * sizeof(std::size_t);
  }

  /// @brief The stored points whose pixel (x, y) has `x % stride == 0` and `y % stride == 0`
  /// (the stride-`stride` back-projection when `stride` is a multiple of `this->stride()`).
  /// `stride <= 1`, or the scene's own stride, gives every stored point.
  [[nodiscard]] std::vector<Eigen::Vector3f> strided(int stride) const {
    if (stride <= 1 || stride == stride_) return points_.xyz;
    const auto s = static_cast<std::uint32_t>(stride), w = static_cast<std::uint32_t>(width_);
    std::vector<Eigen::Vector3f> out;
    // A power-of-two stride tests the column with a mask instead of a division per point.
    const bool pow2 = (s & (s - 1)) == 0;
    // At most ceil(width / s) points per kept row (the capacity the compaction below needs).
    const std::size_t per_row = (static_cast<std::size_t>(w) + s - 1) / s;
    const std::size_t rows = (static_cast<std::size_t>(height_) + s - 1) / s;
    out.reserve(pow2 ? rows * per_row + 1 : points_.size() / (static_cast<std::size_t>(s) * s) + 1);
    for (std::uint32_t y = 0; y < static_cast<std::uint32_t>(height_); y += s) {
      const std::uint32_t row = y * w;
      if (pow2) {
        // Branch-free compaction into the reserved space: each point is written, the count
        // advances only for kept ones (at most per_row of them, so per_row + 1 slots suffice).
        const std::size_t b = row_begin_[y], e = row_begin_[y + 1], n0 = out.size();
        out.resize(n0 + std::min(e - b, per_row + 1));
        std::size_t n = n0;
        for (std::size_t k = b; k < e; ++k) {
          out[n] = points_.xyz[k];
          n += ((points_.pixel_index[k] - row) & (s - 1)) == 0 ? 1u : 0u;
        }
        out.resize(n);
      } else {
        for (std::size_t k = row_begin_[y]; k < row_begin_[y + 1]; ++k)
          if ((points_.pixel_index[k] - row) % s == 0) out.push_back(points_.xyz[k]);
      }
    }
    return out;
  }

  /// @brief The stored points whose pixel lies in the image rectangle where the world box
  /// `box_world` can be seen, in order: every stored point inside the box is among them.
  /// The rectangle bounds the box's eight corners projected with the scene's camera, widened
  /// by two pixels for rounding; every stored point when a corner is not in front of the
  /// camera or the box is not finite, none when the box is empty.
  [[nodiscard]] std::vector<Eigen::Vector3f> points_seeing(const Eigen::AlignedBox3d& box_world) const {
    std::vector<Eigen::Vector3f> out;
    points_seeing_into(box_world, out);
    return out;
  }

  /// @brief As `points_seeing`, into `out` (cleared first; its storage reused).
  void points_seeing_into(const Eigen::AlignedBox3d& box_world, std::vector<Eigen::Vector3f>& out) const {
    out.clear();
    const auto all = [&] { out.assign(points_.xyz.begin(), points_.xyz.end()); };
    if (box_world.isEmpty()) return;
    if (!box_world.min().allFinite() || !box_world.max().allFinite() || height_ == 0) return all();
    const Eigen::Isometry3d T_camera_world = cam_.T_world_camera.inverse();
    double u_lo = std::numeric_limits<double>::infinity(), u_hi = -u_lo, v_lo = u_lo, v_hi = -u_lo;
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d p = T_camera_world * box_world.corner(static_cast<Eigen::AlignedBox3d::CornerType>(k));
      if (!(p.z() > 1e-9)) return all();
      const double u = cam_.intrinsics.fx * (p.x() / p.z()) + cam_.intrinsics.cx;
      const double v = cam_.intrinsics.fy * (p.y() / p.z()) + cam_.intrinsics.cy;
      u_lo = std::min(u_lo, u);
      u_hi = std::max(u_hi, u);
      v_lo = std::min(v_lo, v);
      v_hi = std::max(v_hi, v);
    }
    if (!std::isfinite(u_lo) || !std::isfinite(u_hi) || !std::isfinite(v_lo) || !std::isfinite(v_hi)) return all();
    const double w = static_cast<double>(width_), h = static_cast<double>(height_);
    const auto x0 = static_cast<std::uint32_t>(std::clamp(std::floor(u_lo) - 2.0, 0.0, w));
    const auto x1 = static_cast<std::uint32_t>(std::clamp(std::ceil(u_hi) + 3.0, 0.0, w));
    const auto y0 = static_cast<std::size_t>(std::clamp(std::floor(v_lo) - 2.0, 0.0, h));
    const auto y1 = static_cast<std::size_t>(std::clamp(std::ceil(v_hi) + 3.0, 0.0, h));
    if (x0 >= x1 || y0 >= y1) return;
    const auto* pix = points_.pixel_index.data();
    const auto W = static_cast<std::uint32_t>(width_);
    for (std::size_t y = y0; y < y1; ++y) {
      const std::uint32_t row = static_cast<std::uint32_t>(y) * W;
      const auto* b = std::lower_bound(pix + row_begin_[y], pix + row_begin_[y + 1], row + x0);
      const auto* e = std::lower_bound(b, pix + row_begin_[y + 1], row + x1);
      out.insert(out.end(), points_.xyz.begin() + (b - pix), points_.xyz.begin() + (e - pix));
    }
  }

  /// @brief The stored points under `mask` (a `mask_like` of the frame's size), with their
  /// pixel indices.
  /// @return the points, or `core_errc::shape_mismatch` for a mask of another size.
  template <mask_like M>
  [[nodiscard]] result<point_cloud> under(const M& mask) const {
    if (auto ok = check_mask(mask); !ok) return forward_error(std::move(ok.error()));
    return under_in(mask, pixel_roi{0, 0, width_, height_}, 0);
  }

  /// @brief As above, reading only the rectangle `bounds`, which must hold every set pixel
  /// of `mask` (e.g. its bounding box, when the caller has it): the same points.
  /// @return also `core_errc::out_of_range` for a rectangle not inside the frame (an empty
  ///   rectangle gives no point).
  /// Example: `auto c = scene.under(gvla::binary_mask{m.view()}, gvla::pixel_roi{x, y, w, h});`
  template <mask_like M>
  [[nodiscard]] result<point_cloud> under(const M& mask, const pixel_roi& bounds) const {
    if (auto ok = check_mask(mask); !ok) return forward_error(std::move(ok.error()));
    if (auto ok = detail::check_bounds_inside(bounds, width_, height_, "bounds"); !ok)
      return forward_error(std::move(ok.error()));
    // At most the rectangle's pixels, and at most the points of its rows (storage cut to
    // fit when much of it stays unused, as in `backproject`).
    const std::size_t at_most =
        std::min(static_cast<std::size_t>(bounds.width) * static_cast<std::size_t>(bounds.height),
                 row_begin_[static_cast<std::size_t>(bounds.y + bounds.height)] - row_begin_[static_cast<std::size_t>(bounds.y)]);
    point_cloud out = under_in(mask, bounds, at_most);
    if (out.size() < out.xyz.capacity() / 2) {
      out.xyz.shrink_to_fit();
      out.pixel_index.shrink_to_fit();
    }
    return out;
  }

 private:
  template <mask_like M>
  [[nodiscard]] result<void> check_mask(const M& mask) const {
    if (mask.width() != width_ || mask.height() != height_)
      return make_error(core_errc::shape_mismatch, "mask is " + std::to_string(mask.width()) + "x" +
                                                       std::to_string(mask.height()) + ", the scene " +
                                                       std::to_string(width_) + "x" + std::to_string(height_));
    return {};
  }

  /// The points under `mask` in the rectangle `b` (inside the frame), `reserve` points reserved.
  template <mask_like M>
  [[nodiscard]] point_cloud under_in(const M& mask, const pixel_roi& b, std::size_t reserve) const {
    point_cloud out;
    out.xyz.reserve(reserve);
    out.pixel_index.reserve(reserve);
    const auto w = static_cast<std::uint32_t>(width_);
    const int x_end = b.x + b.width, y_end = b.y + b.height;
    const auto* pix = points_.pixel_index.data();
    if constexpr (detail::is_byte_mask_v<M>) {
      // Byte masks: the mask's rows are scanned a word at a time for runs of set pixels, and
      // only the points of each run are read (found by binary search: a row's points are in
      // pixel order). Same points, same order as the pixel-by-pixel loop below.
      const std::uint64_t pattern = detail::byte_mask_pattern(mask);
      for (int y = b.y; y < y_end; ++y) {
        const std::size_t rb = row_begin_[static_cast<std::size_t>(y)], re = row_begin_[static_cast<std::size_t>(y) + 1];
        if (rb == re) continue;
        const std::uint8_t* mrow = mask.pixels.row(y);
        const std::uint32_t row = static_cast<std::uint32_t>(y) * w;
        int x = detail::next_state<M>(mrow, b.x, x_end, true, pattern);
        std::size_t k = rb;
        while (x < x_end && k < re) {
          const int e = detail::next_state<M>(mrow, x, x_end, false, pattern);
          k = static_cast<std::size_t>(std::lower_bound(pix + k, pix + re, row + static_cast<std::uint32_t>(x)) - pix);
          for (; k < re && pix[k] < row + static_cast<std::uint32_t>(e); ++k) {
            out.xyz.push_back(points_.xyz[k]);
            out.pixel_index.push_back(pix[k]);
          }
          x = e < x_end ? detail::next_state<M>(mrow, e, x_end, true, pattern) : x_end;
        }
      }
      return out;
    }
    for (int y = b.y; y < y_end; ++y) {
      const std::uint32_t row = static_cast<std::uint32_t>(y) * w;
      for (std::size_t k = row_begin_[static_cast<std::size_t>(y)]; k < row_begin_[static_cast<std::size_t>(y) + 1]; ++k) {
        const std::uint32_t p = pix[k];
        const int x = static_cast<int>(p - row);
        if (x >= b.x && x < x_end && static_cast<bool>(mask(x, y))) {
          out.xyz.push_back(points_.xyz[k]);
          out.pixel_index.push_back(p);
        }
      }
    }
    return out;
  }

  point_cloud points_;
  std::vector<std::size_t> row_begin_;  ///< height + 1 offsets into points_
  int width_{0};
  int height_{0};
  int stride_{1};
  scene_depth_range range_{};
  camera cam_{};
};

#if GVLA_INSTANTIATE
// gvla::compiled carries these four (gvla/core/config.hpp).
GVLA_EXTERN_TEMPLATE result<scene_cloud> scene_cloud::create<float>(const depth_view<float>&, const camera&,
                                                                    const scene_depth_range&, int);
GVLA_EXTERN_TEMPLATE result<scene_cloud> scene_cloud::create<std::uint16_t>(const depth_view<std::uint16_t>&, const camera&,
                                                                            const scene_depth_range&, int);
GVLA_EXTERN_TEMPLATE result<void> scene_cloud::recreate<float>(const depth_view<float>&, const camera&,
                                                               const scene_depth_range&, int);
GVLA_EXTERN_TEMPLATE result<void> scene_cloud::recreate<std::uint16_t>(const depth_view<std::uint16_t>&, const camera&,
                                                                       const scene_depth_range&, int);
#endif

}  // namespace gvla
