// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Pinhole intrinsics, the camera pose, and pixel / normalised image coordinates.
///
/// **Camera frame** is the optical frame: x right, y down, z forward; depth is z.
///
/// **Pixel coordinates** `(u, v)` are continuous, origin at the top-left, with the
/// **centre** of pixel `(i, j)` (column i, row j) at exactly `(i, j)` (the OpenCV
/// convention, the one calibrated `cx, cy` use). The image therefore covers
/// `u in [-0.5, width - 0.5]`, `v in [-0.5, height - 0.5]`; the integer pixel that
/// contains `(u, v)` is `(floor(u + 0.5), floor(v + 0.5))`.
///
/// **Normalised image coordinates** `(x_n, y_n)` are in [0, 1] with the origin at
/// the **bottom-left** corner of the image (the ASM answer convention):
/// `x_n = (u + 0.5) / width`, `y_n = 1 - (v + 0.5) / height`. So `(0, 0)` is the
/// bottom-left corner of the bottom-left pixel, `(1, 1)` the top-right corner of the
/// top-right pixel, and the centre of pixel `(i, j)` is
/// `((i + 0.5) / width, 1 - (j + 0.5) / height)`.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>
#include <optional>

namespace gvla {

/// @brief Pinhole intrinsics with the image size. No distortion (rectify first).
///
/// Build with `pinhole::create` (validated) rather than aggregate initialisation,
/// unless the values are known good.
struct pinhole {
  double fx{0}, fy{0};  ///< focal lengths, pixels
  double cx{0}, cy{0};  ///< principal point, pixels (pixel-centre convention, see file doc)
  int width{0}, height{0};

  /// @brief Validated intrinsics: `fx, fy` in [1e-3, 1e7], finite `|cx|, |cy|` <= 1e7, `0 < width, height <= max_image_side`.
  /// @return `core_errc::invalid_argument` (or `too_large`) with the offending field named.
  /// Example: `auto K = gvla::pinhole::create(615.0, 615.0, 319.5, 239.5, 640, 480);`
  [[nodiscard]] static result<pinhole> create(double fx, double fy, double cx, double cy, int width,
                                              int height) {
    // Ranges that keep back-projection finite for any depth a frame can hold (1e-3..1e7 px
    // focal lengths, principal point within 1e7 px): fx = 1e-308 would give infinite points.
    if (!(std::isfinite(fx) && fx >= 1e-3 && fx <= 1e7)) return make_error(core_errc::invalid_argument, "fx must be in [1e-3, 1e7] pixels");
    if (!(std::isfinite(fy) && fy >= 1e-3 && fy <= 1e7)) return make_error(core_errc::invalid_argument, "fy must be in [1e-3, 1e7] pixels");
    if (!(std::isfinite(cx) && std::abs(cx) <= 1e7)) return make_error(core_errc::invalid_argument, "cx must be finite, |cx| <= 1e7");
    if (!(std::isfinite(cy) && std::abs(cy) <= 1e7)) return make_error(core_errc::invalid_argument, "cy must be finite, |cy| <= 1e7");
    if (width <= 0 || height <= 0) return make_error(core_errc::invalid_argument, "image size must be positive");
    if (width > (1 << 15) || height > (1 << 15))
      return make_error(core_errc::too_large, "image side larger than 32768 pixels");
    return pinhole{fx, fy, cx, cy, width, height};
  }

  /// @brief From a 3x3 K = [fx s cx; 0 fy cy; 0 0 1]. A non-zero skew or a last row
  /// other than (0, 0, 1) is `core_errc::invalid_argument`.
  [[nodiscard]] static result<pinhole> from_K(const Eigen::Matrix3d& K, int width, int height) {
    if (!K.allFinite()) return make_error(core_errc::invalid_argument, "K has a non-finite entry");
    if (K(1, 0) != 0.0 || K(2, 0) != 0.0 || K(2, 1) != 0.0 || K(2, 2) != 1.0)
      return make_error(core_errc::invalid_argument, "K's last row must be (0, 0, 1) and K(1,0) zero");
    if (std::abs(K(0, 1)) > 1e-9 * std::abs(K(0, 0)))
      return make_error(core_errc::invalid_argument, "skewed intrinsics are not supported");
    return create(K(0, 0), K(1, 1), K(0, 2), K(1, 2), width, height);
  }

  [[nodiscard]] Eigen::Matrix3d K() const noexcept {
    Eigen::Matrix3d k;
    k << fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0;
    return k;
  }

  /// @brief Camera point (optical frame, metres) to continuous pixel coordinates.
  /// @return `nullopt` when `p_camera.z() <= 0` (behind or on the camera plane).
  [[nodiscard]] std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& p_camera) const noexcept {
    if (!(p_camera.z() > 0.0)) return std::nullopt;
    return Eigen::Vector2d(fx * p_camera.x() / p_camera.z() + cx, fy * p_camera.y() / p_camera.z() + cy);
  }

  /// @brief The ray through pixel `(u, v)` as a direction with z = 1 (so `ray * depth` is the point).
  [[nodiscard]] Eigen::Vector3d ray(const Eigen::Vector2d& uv) const noexcept {
    return {(uv.x() - cx) / fx, (uv.y() - cy) / fy, 1.0};
  }

  /// @brief The camera point at pixel `(u, v)` with depth `z` (metres, along the optical axis).
  [[nodiscard]] Eigen::Vector3d unproject(const Eigen::Vector2d& uv, double z) const noexcept {
    return ray(uv) * z;
  }

  /// @brief True when the continuous coordinates fall on the image (see file doc for the extent).
  [[nodiscard]] bool in_image(const Eigen::Vector2d& uv) const noexcept {
    return uv.x() >= -0.5 && uv.y() >= -0.5 && uv.x() < width - 0.5 && uv.y() < height - 0.5;
  }
};

/// @brief Pixel-centre coordinates to normalised bottom-left coordinates (see file doc).
[[nodiscard]] inline Eigen::Vector2d pixel_to_normalized(const Eigen::Vector2d& uv, int width, int height) noexcept {
  return {(uv.x() + 0.5) / width, 1.0 - (uv.y() + 0.5) / height};
}

/// @brief Normalised bottom-left coordinates to continuous pixel coordinates (exact inverse
/// of `pixel_to_normalized` up to floating-point rounding).
[[nodiscard]] inline Eigen::Vector2d normalized_to_pixel(const Eigen::Vector2d& xy_n, int width, int height) noexcept {
  return {xy_n.x() * width - 0.5, (1.0 - xy_n.y()) * height - 0.5};
}

/// @brief An integer pixel (column x, row y).
struct pixel {
  int x{0}, y{0};
  friend constexpr bool operator==(const pixel&, const pixel&) = default;
};

/// @brief `u` rounded half up (`floor(u + 0.5)` in exact arithmetic) without forming
/// `u + 0.5`, which rounds up to the next integer for the largest doubles below k + 0.5
/// (e.g. `0.49999999999999994 + 0.5 == 1.0`). The pixel convention's rounding: the
/// containing pixel of `u` is `round_half_up(u)`.
[[nodiscard]] inline double round_half_up(double u) noexcept {
  const double f = std::floor(u);
  return f + static_cast<double>(u - f >= 0.5);  // u - f is exact; no branch (hot in the occlusion test)
}

/// @brief The integer pixel that contains continuous `(u, v)`, or `core_errc::out_of_range`
/// when it is off the image (or not finite).
[[nodiscard]] GVLA_INLINE result<pixel> containing_pixel(const Eigen::Vector2d& uv, int width, int height)
#if GVLA_HEADER_BODIES
{
  if (!uv.allFinite()) return make_error(core_errc::out_of_range, "pixel coordinates are not finite");
  const double fx = round_half_up(uv.x()), fy = round_half_up(uv.y());
  if (fx < 0 || fy < 0 || fx >= width || fy >= height)
    return make_error(core_errc::out_of_range, "pixel coordinates outside the image");
  return pixel{static_cast<int>(fx), static_cast<int>(fy)};
}
#else
;
#endif

/// @brief The integer pixel for normalised bottom-left coordinates. A coordinate of exactly 1
/// maps to the last pixel (the closed upper edge belongs to the image); values outside [0, 1]
/// or non-finite are `core_errc::out_of_range`.
[[nodiscard]] GVLA_INLINE result<pixel> normalized_to_pixel_index(const Eigen::Vector2d& xy_n, int width, int height)
#if GVLA_HEADER_BODIES
{
  if (!xy_n.allFinite() || xy_n.x() < 0.0 || xy_n.x() > 1.0 || xy_n.y() < 0.0 || xy_n.y() > 1.0)
    return make_error(core_errc::out_of_range, "normalised coordinates outside [0, 1]");
  int x = static_cast<int>(std::floor(xy_n.x() * width));
  int y = static_cast<int>(std::floor((1.0 - xy_n.y()) * height));
  if (x >= width) x = width - 1;
  if (y >= height) y = height - 1;
  return pixel{x, y};
}
#else
;
#endif

/// @brief A calibrated camera: intrinsics and its pose. `T_world_camera` maps
/// camera-frame points to the world: `p_world = T_world_camera * p_camera`.
struct camera {
  pinhole intrinsics{};
  Eigen::Isometry3d T_world_camera{Eigen::Isometry3d::Identity()};
};

/// @brief `core_errc::invalid_argument` unless `T` is finite with an orthonormal,
/// right-handed rotation (to `tol`), a translation within 1e6 m and a last row (0, 0, 0, 1).
[[nodiscard]] GVLA_INLINE result<Eigen::Isometry3d> make_isometry(const Eigen::Matrix4d& T, double tol = 1e-3)
#if GVLA_HEADER_BODIES
{
  if (!T.allFinite()) return make_error(core_errc::invalid_argument, "transform has a non-finite entry");
  // 1e6 m: far beyond any scene, near enough that transformed points stay finite.
  if (T.topRightCorner<3, 1>().cwiseAbs().maxCoeff() > 1e6)
    return make_error(core_errc::invalid_argument, "transform's translation is beyond 1e6 m");
  if (T(3, 0) != 0.0 || T(3, 1) != 0.0 || T(3, 2) != 0.0 || T(3, 3) != 1.0)
    return make_error(core_errc::invalid_argument, "transform's last row must be (0, 0, 0, 1)");
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > tol || R.determinant() < 0.0)
    return make_error(core_errc::invalid_argument, "transform's rotation is not orthonormal and right-handed");
  Eigen::Isometry3d iso = Eigen::Isometry3d::Identity();
  iso.matrix() = T;
  return iso;
}
#else
;
#endif

}  // namespace gvla
