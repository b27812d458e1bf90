// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Registration of an image taken by a second camera (a colour camera, or a label
/// image drawn on the colour image) onto the depth camera's pixel grid.
///
/// Every gvla stage takes colour and depth on one grid (`rgbd_view`). Real sensors rarely
/// give that: the RealSense colour stream is another camera a few centimetres from the depth
/// one (unless aligned by the driver), the Azure Kinect's colour camera has its own
/// intrinsics, and the PhoXi's colour image has twice the depth resolution. This header maps
/// the second image onto the depth grid with the depth itself:
///
/// 1. each valid depth pixel (u, v, z) is back-projected with the depth intrinsics, moved
///    into the second camera by `T_other_depth` and projected with its intrinsics;
/// 2. a z-buffer over the second image keeps, per pixel, the nearest depth point that
///    lands on it (each point covers the footprint of one depth pixel seen from the second
///    camera: the pixels whose centres lie in that square, so a near surface hides what lies
///    behind it even when the second image is finer, and neighbouring depth pixels do not
///    overlap: with the same optical centre nothing is occluded);
/// 3. a depth pixel takes the value of the pixel it lands on (nearest neighbour, so labels
///    stay labels) unless it falls outside the second image or lies more than
///    `occlusion_margin_m` behind the nearest point there — the second camera did not see
///    it (occluded): those pixels get `fill` and are marked invalid.
///
/// When the second camera is the depth camera at an integer multiple k of its resolution
/// (same optical centre, as the PhoXi's colour image), `scaled_intrinsics(K, k)` gives its
/// intrinsics and `T_other_depth` is the identity.
///
/// Errors (`core_errc`): `shape_mismatch` when an image's size differs from its intrinsics;
/// `invalid_argument` for a transform `make_isometry` refuses (non-finite, not rigid); `invalid_settings` for
/// options out of range (`align_options::validate`).
///
/// Thread-safety: pure functions. Cost: linear in the pixels of both images.

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace gvla {

/// @brief Settings of `align_to_depth`.
struct align_options {
  /// A depth point farther than this behind the nearest point the second camera sees at its
  /// pixel is occluded (not seen by the second camera), metres, in [0, 1].
  float occlusion_margin_m{0.01f};

  /// @brief Nothing, or `core_errc::invalid_settings` naming the field.
  [[nodiscard]] result<void> validate() const {
    if (!(occlusion_margin_m >= 0.0f && occlusion_margin_m <= 1.0f))
      return setting_error(core_errc::invalid_settings, "align_options::occlusion_margin_m", "must be in [0, 1]",
                           occlusion_margin_m);
    return {};
  }
};

/// @brief An image registered onto the depth grid, and how each depth pixel fared.
template <class P>
struct aligned_image {
  image<P> pixels;              ///< depth resolution; `fill` where `valid` is 0
  image<std::uint8_t> valid;    ///< 1 where the pixel took a value from the second image
  std::size_t taken{0};         ///< depth pixels that took a value
  std::size_t no_depth{0};      ///< depth pixels without a valid depth
  std::size_t outside{0};       ///< valid depth pixels that project outside the second image (or behind it)
  std::size_t occluded{0};      ///< valid depth pixels the second camera does not see
};

/// @brief The intrinsics of the same camera at `k` times the resolution (pixel-centre
/// convention: the centre of pixel 0 stays at the edge + 1/2 of a finer pixel).
/// @return `core_errc::invalid_argument` for `k` < 1 or a size beyond `pinhole::create`'s range.
[[nodiscard]] inline result<pinhole> scaled_intrinsics(const pinhole& K, int k) {
  if (k < 1 || k > 64) return make_error(core_errc::invalid_argument, "scaled_intrinsics: k must be in [1, 64]");
  const double s = k;
  return pinhole::create(K.fx * s, K.fy * s, (K.cx + 0.5) * s - 0.5, (K.cy + 0.5) * s - 0.5,
                         K.width * k, K.height * k);
}

/// @brief Registers `other` (seen by a camera with intrinsics `other_K`, posed at
/// `T_other_depth` relative to the depth camera: p_other = T_other_depth * p_depth) onto
/// the depth grid (see the file doc). Pixels the second camera did not see get `fill`.
/// Example: `auto rgb = gvla::align_to_depth(depth, K_depth, colour.view(), K_colour, T_colour_depth, gvla::rgb8{});`
template <class D, class P>
[[nodiscard]] result<aligned_image<P>> align_to_depth(const depth_view<D>& depth, const pinhole& depth_K,
                                                      const image_view<P>& other, const pinhole& other_K,
                                                      const Eigen::Isometry3d& T_other_depth, P fill = P{},
                                                      const align_options& options = {}) {
  if (auto ok = options.validate(); !ok) return forward_error(std::move(ok.error()));
  if (depth.width() != depth_K.width || depth.height() != depth_K.height)
    return make_error(core_errc::shape_mismatch, "align_to_depth: the depth image is " + std::to_string(depth.width()) +
                                                     "x" + std::to_string(depth.height()) + ", its intrinsics " +
                                                     std::to_string(depth_K.width) + "x" + std::to_string(depth_K.height));
  if (other.width() != other_K.width || other.height() != other_K.height)
    return make_error(core_errc::shape_mismatch, "align_to_depth: the second image is " + std::to_string(other.width()) +
                                                     "x" + std::to_string(other.height()) + ", its intrinsics " +
                                                     std::to_string(other_K.width) + "x" + std::to_string(other_K.height));
  // The rule of every pose the library reads (`make_isometry`: rotation orthonormal to 1e-3).
  if (auto rigid = make_isometry(T_other_depth.matrix()); !rigid)
    return make_error(core_errc::invalid_argument, "align_to_depth: T_other_depth: " + rigid.error().message);

  const int W = depth.width(), H = depth.height();
  const int OW = other.width(), OH = other.height();
  aligned_image<P> out;
  out.pixels = image<P>(W, H, fill);
  out.valid = image<std::uint8_t>(W, H, 0);

  // Where each depth pixel lands: the other image's pixel index (or -1) and its depth there.
  constexpr std::int32_t none = -1;
  std::vector<std::int32_t> lands(static_cast<std::size_t>(W) * static_cast<std::size_t>(H), none);
  std::vector<float> z_other(lands.size(), 0.0f);
  std::vector<float> zbuf(static_cast<std::size_t>(OW) * static_cast<std::size_t>(OH),
                          std::numeric_limits<float>::infinity());
  // Half the size of one depth pixel seen from the other camera at the same depth, in its pixels.
  const double foot = 0.5 * std::max(other_K.fx / depth_K.fx, other_K.fy / depth_K.fy);
  const Eigen::Matrix3d R = T_other_depth.linear();
  const Eigen::Vector3d t = T_other_depth.translation();
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const float z = depth.metres(u, v);
      if (!(z > 0.0f)) {
        ++out.no_depth;
        continue;
      }
      const Eigen::Vector3d p = R * depth_K.unproject({double(u), double(v)}, double(z)) + t;
      const auto uv = other_K.project(p);
      if (!uv || !other_K.in_image(*uv)) {
        ++out.outside;
        continue;
      }
      const int ou = std::clamp(static_cast<int>(std::lround(uv->x())), 0, OW - 1);
      const int ov = std::clamp(static_cast<int>(std::lround(uv->y())), 0, OH - 1);
      const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(W) + static_cast<std::size_t>(u);
      lands[i] = ov * OW + ou;
      const float zo = static_cast<float>(p.z());
      z_other[i] = zo;
      // The point's footprint in the other image: the pixels whose centres lie in the depth
      // pixel's square seen from there (half a side of `foot`, scaled by the depth ratio, at
      // most 16), so neighbouring depth pixels tile the other image without overlapping: a
      // colour image at k times the depth's resolution gets k x k pixels from each, and an
      // edge's near side does not cover its far side's pixels.
      const double half = std::min(16.0, foot * double(z) / p.z());
      const int x0 = std::max(0, static_cast<int>(std::ceil(uv->x() - half))),
                x1 = std::min(OW - 1, static_cast<int>(std::floor(uv->x() + half)));
      const int y0 = std::max(0, static_cast<int>(std::ceil(uv->y() - half))),
                y1 = std::min(OH - 1, static_cast<int>(std::floor(uv->y() + half)));
      // The landing pixel always (a footprint narrower than a pixel may hold no centre).
      zbuf[static_cast<std::size_t>(ov) * static_cast<std::size_t>(OW) + static_cast<std::size_t>(ou)] =
          std::min(zbuf[static_cast<std::size_t>(ov) * static_cast<std::size_t>(OW) + static_cast<std::size_t>(ou)], zo);
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          float& b = zbuf[static_cast<std::size_t>(y) * static_cast<std::size_t>(OW) + static_cast<std::size_t>(x)];
          b = std::min(b, zo);
        }
    }
  }
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(W) + static_cast<std::size_t>(u);
      if (lands[i] == none) continue;
      const int ou = lands[i] % OW, ov = lands[i] / OW;
      if (z_other[i] > zbuf[static_cast<std::size_t>(lands[i])] + options.occlusion_margin_m) {
        ++out.occluded;
        continue;
      }
      out.pixels(u, v) = other(ou, ov);
      out.valid(u, v) = 1;
      ++out.taken;
    }
  }
  return out;
}

}  // namespace gvla
