// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief A ray-cast tabletop scene with exact ground truth: the built-in scene of the
/// demo, and the oracle of the tests and the data of the benchmarks.
///
/// World frame: the table surface is the plane z = 0, z up (metres). Objects are
/// upright boxes and cylinders standing on it (yaw about z only), and flat "mats"
/// (thin boxes). The camera looks down at the table: the table normal makes
/// `tilt_deg` (default 26 degrees) with the optical axis, and the optical axis meets
/// the table `distance` metres (default 1.0) from the camera, so table depth spans
/// about 0.8 to 1.25 m over a 4:3 image.
///
/// Intrinsics: `fx = fy = 0.9 * width`, `cx = (width - 1) / 2`, `cy = (height - 1) / 2`.
///
/// Depth: the exact ray-cast depth (`depth_true`), then Gaussian noise of `noise_sigma`
/// metres, then invalid pixels (value 0): `hole_count` rectangular holes plus single
/// dropped pixels, so that exactly `invalid_fraction` of all pixels are invalid (rounded
/// to the nearest pixel count). Everything is a deterministic function of the config
/// (`std::mt19937` seeded with `seed`; `std::normal_distribution` is not used, so the
/// output is the same on every standard library).

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/workspace.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#if GVLA_HEADER_BODIES
#include <random>  // the bodies only (the generator)
#endif
#include <string>
#include <vector>

namespace gvla::sim {

/// @brief An object's shape.
enum class shape_kind : unsigned char { box, cylinder };

/// @brief One object standing on the table.
struct object_spec {
  std::string label;                   ///< e.g. "green block"
  shape_kind shape{shape_kind::box};
  Eigen::Vector3d size{0.05, 0.05, 0.05};  ///< box: x, y, z extents; cylinder: (2r, 2r, height), metres
  Eigen::Vector2d xy{0.0, 0.0};        ///< centre on the table (world x, y), metres
  double yaw{0.0};                     ///< rotation about world z, radians
  rgb8 colour{200, 200, 200};
};

/// @brief What to render.
struct scene_config {
  int width{640};
  int height{480};
  double distance{1.0};       ///< camera centre to the table along the optical axis, metres
  double tilt_deg{26.0};      ///< angle between the table normal and the optical axis, degrees
  double noise_sigma{0.001};  ///< depth noise, metres (standard deviation)
  double invalid_fraction{0.05};
  int hole_count{12};
  std::uint32_t seed{42};
  rgb8 table_colour{150, 130, 110};
  std::vector<object_spec> objects;
  /// The rendering camera's pose in the frame of the default camera (`camera_pose`): a
  /// second camera beside the first renders the same scene from there (tests of
  /// colour-to-depth registration). Identity: the default camera.
  Eigen::Isometry3d camera_offset{Eigen::Isometry3d::Identity()};

  /// @brief The benchmark scene of BENCHMARKS.md: four boxes, the target 0.28 x 0.21 x 0.14 m.
  [[nodiscard]] static scene_config benchmark(int width, int height, std::uint32_t seed = 42) {
    scene_config c;
    c.width = width;
    c.height = height;
    c.seed = seed;
    c.objects = {
        {"target box", shape_kind::box, {0.28, 0.21, 0.14}, {0.02, -0.03}, 0.35, {200, 40, 40}},
        {"box 2", shape_kind::box, {0.10, 0.08, 0.12}, {-0.24, 0.14}, -0.2, {40, 170, 60}},
        {"box 3", shape_kind::box, {0.06, 0.12, 0.08}, {0.27, 0.16}, 0.9, {40, 70, 200}},
        {"box 4", shape_kind::box, {0.09, 0.09, 0.20}, {-0.20, -0.20}, 0.1, {220, 200, 40}},
    };
    return c;
  }

  /// @brief The demo scene: small graspable blocks, a cylinder and a red mat.
  [[nodiscard]] static scene_config tabletop(int width = 640, int height = 480, std::uint32_t seed = 42) {
    scene_config c;
    c.width = width;
    c.height = height;
    c.seed = seed;
    c.objects = {
        {"green block", shape_kind::box, {0.05, 0.05, 0.05}, {-0.10, 0.02}, 0.3, {40, 180, 60}},
        {"red mat", shape_kind::box, {0.16, 0.12, 0.004}, {0.14, 0.06}, -0.1, {210, 40, 40}},
        {"blue block", shape_kind::box, {0.04, 0.06, 0.07}, {0.02, -0.14}, -0.5, {40, 70, 210}},
        {"yellow can", shape_kind::cylinder, {0.06, 0.06, 0.10}, {-0.16, -0.15}, 0.0, {225, 205, 40}},
    };
    return c;
  }
};

/// @brief A rendered scene with its ground truth.
struct scene {
  scene_config config;
  camera cam;                       ///< intrinsics and T_world_camera
  image<float> depth;               ///< metres, noisy, 0 where invalid
  image<std::uint16_t> depth_mm;    ///< millimetres (rounded), 0 where invalid; depth scale 1000
  image<float> depth_true;          ///< metres, exact, +inf where the ray hits nothing
  image<rgb8> rgb;
  image<std::uint8_t> labels;       ///< 0 = table, i + 1 = config.objects[i]
  std::size_t invalid_count{0};

  /// @brief T_world_object of object i (origin at the centre of its base on the table).
  [[nodiscard]] Eigen::Isometry3d T_world_object(std::size_t i) const {
    const object_spec& o = config.objects.at(i);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(o.xy.x(), o.xy.y(), 0.0);
    T.linear() = Eigen::AngleAxisd(o.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    return T;
  }

  /// @brief The centre of object i's volume in the world frame.
  [[nodiscard]] Eigen::Vector3d object_centre(std::size_t i) const {
    const object_spec& o = config.objects.at(i);
    return Eigen::Vector3d(o.xy.x(), o.xy.y(), o.size.z() / 2.0);
  }

  /// @brief Distance from `p_world` to the surface of object i (0 on the surface).
  [[nodiscard]] double distance_to_object(std::size_t i, const Eigen::Vector3d& p_world) const {
    const object_spec& o = config.objects.at(i);
    const Eigen::Vector3d q = T_world_object(i).inverse() * p_world - Eigen::Vector3d(0, 0, o.size.z() / 2.0);
    if (o.shape == shape_kind::box) {
      const Eigen::Vector3d h = o.size / 2.0;
      const Eigen::Vector3d d = q.cwiseAbs() - h;
      const double outside = d.cwiseMax(0.0).norm();
      const double inside = std::min(d.maxCoeff(), 0.0);
      return std::abs(outside + inside);
    }
    const double r = o.size.x() / 2.0, hz = o.size.z() / 2.0;
    const double dr = std::hypot(q.x(), q.y()) - r, dz = std::abs(q.z()) - hz;
    const double outside = std::hypot(std::max(dr, 0.0), std::max(dz, 0.0));
    const double inside = std::min(std::max(dr, dz), 0.0);
    return std::abs(outside + inside);
  }

  /// @brief Distance from `p_world` to the nearest true surface (table or object).
  [[nodiscard]] double distance_to_surface(const Eigen::Vector3d& p_world) const {
    double d = std::abs(p_world.z());
    for (std::size_t i = 0; i < config.objects.size(); ++i) d = std::min(d, distance_to_object(i, p_world));
    return d;
  }

  /// @brief A workspace around the table area the objects use (world frame).
  [[nodiscard]] workspace suggested_workspace() const {
    return workspace::create({-0.45, -0.40, -0.02}, {0.45, 0.40, 0.40}).value();
  }

  [[nodiscard]] depth_view<float> depth_view_m() const { return depth_view<float>(depth.view()); }
  [[nodiscard]] depth_view<std::uint16_t> depth_view_mm() const {
    return depth_view<std::uint16_t>(depth_mm.view(), 1000.0f);
  }
};

namespace detail {

#if GVLA_HEADER_BODIES
/// @brief Uniform double in [0, 1) from 53 random bits (portable across libraries).
inline double uniform01(std::mt19937& rng) {
  const std::uint64_t a = rng() >> 5, b = rng() >> 6;
  return (static_cast<double>(a) * 67108864.0 + static_cast<double>(b)) * (1.0 / 9007199254740992.0);
}

/// @brief Standard normal by Box-Muller from `uniform01` (portable).
inline double gaussian(std::mt19937& rng) {
  double u1 = uniform01(rng);
  if (u1 < 1e-300) u1 = 1e-300;
  const double u2 = uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

inline int uniform_int(std::mt19937& rng, int lo, int hi) {  // inclusive
  return lo + static_cast<int>(uniform01(rng) * static_cast<double>(hi - lo + 1));
}
#endif

/// @brief Ray (origin o, direction d, local frame) against an axis-aligned box centred at
/// the origin with half extents h. Returns the entry t and the local normal.
GVLA_INLINE bool ray_box(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& h, double& t_hit,
                    Eigen::Vector3d& n_hit)
#if GVLA_HEADER_BODIES
{
  double t0 = -std::numeric_limits<double>::infinity(), t1 = std::numeric_limits<double>::infinity();
  int axis = -1;
  double sign = 1.0;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-15) {
      if (std::abs(o[a]) > h[a]) return false;
      continue;
    }
    double ta = (-h[a] - o[a]) / d[a], tb = (h[a] - o[a]) / d[a];
    double s = -1.0;
    if (ta > tb) {
      std::swap(ta, tb);
      s = 1.0;
    }
    if (ta > t0) {
      t0 = ta;
      axis = a;
      sign = s;
    }
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  if (axis < 0 || t0 <= 1e-9) return false;
  t_hit = t0;
  n_hit = Eigen::Vector3d::Zero();
  n_hit[axis] = sign;
  return true;
}
#else
;
#endif

/// @brief Ray against an upright cylinder centred at the origin (radius r, half height hz).
GVLA_INLINE bool ray_cylinder(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double r, double hz, double& t_hit,
                         Eigen::Vector3d& n_hit)
#if GVLA_HEADER_BODIES
{
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a > 1e-18) {
    const double b = 2.0 * (o.x() * d.x() + o.y() * d.y());
    const double c = o.x() * o.x() + o.y() * o.y() - r * r;
    const double disc = b * b - 4.0 * a * c;
    if (disc >= 0.0) {
      const double t = (-b - std::sqrt(disc)) / (2.0 * a);
      const double z = o.z() + t * d.z();
      if (t > 1e-9 && std::abs(z) <= hz) {
        best = t;
        n = Eigen::Vector3d(o.x() + t * d.x(), o.y() + t * d.y(), 0.0) / r;
      }
    }
  }
  if (std::abs(d.z()) > 1e-15) {
    for (const double zc : {hz, -hz}) {
      const double t = (zc - o.z()) / d.z();
      if (t > 1e-9 && t < best) {
        const double x = o.x() + t * d.x(), y = o.y() + t * d.y();
        if (x * x + y * y <= r * r) {
          best = t;
          n = Eigen::Vector3d(0, 0, zc > 0 ? 1.0 : -1.0);
        }
      }
    }
  }
  if (!std::isfinite(best)) return false;
  t_hit = best;
  n_hit = n;
  return true;
}
#else
;
#endif

}  // namespace detail

/// @brief The camera pose for a config: looking at the world origin from `distance`,
/// its optical axis at `tilt_deg` to the table normal, image "up" pointing away (+y world).
[[nodiscard]] GVLA_INLINE Eigen::Isometry3d camera_pose(const scene_config& c)
#if GVLA_HEADER_BODIES
{
  const double tilt = c.tilt_deg * std::numbers::pi / 180.0;
  // Optical axis (camera z) in the world: pointing down at the table, tilted towards +y.
  const Eigen::Vector3d z_c(0.0, std::sin(tilt), -std::cos(tilt));
  const Eigen::Vector3d x_c(1.0, 0.0, 0.0);  // image right = world +x
  const Eigen::Vector3d y_c = z_c.cross(x_c);  // image down
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x_c;
  T.linear().col(1) = y_c;
  T.linear().col(2) = z_c;
  T.translation() = -z_c * c.distance;
  return T;
}
#else
;
#endif

/// @brief Renders the scene. Deterministic for a given config.
/// @pre `config.width, config.height` in [1, 8192] and `invalid_fraction` in [0, 1].
[[nodiscard]] GVLA_INLINE scene render(const scene_config& config)
#if GVLA_HEADER_BODIES
{
  scene s;
  s.config = config;
  const int W = config.width, H = config.height;
  s.cam.intrinsics = pinhole::create(0.9 * W, 0.9 * W, (W - 1) / 2.0, (H - 1) / 2.0, W, H).value();
  s.cam.T_world_camera = camera_pose(config) * config.camera_offset;
  s.depth = image<float>(W, H, 0.0f);
  s.depth_mm = image<std::uint16_t>(W, H, 0);
  s.depth_true = image<float>(W, H, std::numeric_limits<float>::infinity());
  s.rgb = image<rgb8>(W, H, rgb8{0, 0, 0});
  s.labels = image<std::uint8_t>(W, H, 0);

  const Eigen::Matrix3d R = s.cam.T_world_camera.linear();
  const Eigen::Vector3d origin = s.cam.T_world_camera.translation();
  const Eigen::Vector3d light = Eigen::Vector3d(0.3, -0.4, 1.0).normalized();
  std::vector<Eigen::Isometry3d> T_object_world;
  for (std::size_t i = 0; i < config.objects.size(); ++i) {
    Eigen::Isometry3d T = s.T_world_object(i);
    T.translation().z() = config.objects[i].size.z() / 2.0;  // volume centre
    T_object_world.push_back(T.inverse());
  }

  std::mt19937 rng(config.seed);
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const Eigen::Vector3d ray_c = s.cam.intrinsics.ray({double(u), double(v)});  // z = 1: t is depth
      const Eigen::Vector3d d = R * ray_c;
      double best = std::numeric_limits<double>::infinity();
      Eigen::Vector3d n_world = Eigen::Vector3d::UnitZ();
      int label = 0;
      rgb8 colour = config.table_colour;
      if (d.z() < -1e-12) {
        const double t = -origin.z() / d.z();
        if (t > 0) best = t;
      }
      for (std::size_t i = 0; i < config.objects.size(); ++i) {
        const object_spec& o = config.objects[i];
        const Eigen::Vector3d ol = T_object_world[i] * origin;
        const Eigen::Vector3d dl = T_object_world[i].linear() * d;
        double t = 0;
        Eigen::Vector3d nl;
        const bool hit = o.shape == shape_kind::box
                             ? detail::ray_box(ol, dl, o.size / 2.0, t, nl)
                             : detail::ray_cylinder(ol, dl, o.size.x() / 2.0, o.size.z() / 2.0, t, nl);
        if (hit && t < best) {
          best = t;
          n_world = T_object_world[i].linear().transpose() * nl;
          label = static_cast<int>(i) + 1;
          colour = o.colour;
        }
      }
      if (!std::isfinite(best)) continue;
      s.depth_true(u, v) = static_cast<float>(best);
      s.labels(u, v) = static_cast<std::uint8_t>(label);
      const double shade = 0.55 + 0.45 * std::max(0.0, n_world.dot(light));
      double texture = 1.0;
      if (label == 0) {  // faint checker texture on the table
        const Eigen::Vector3d p = origin + best * d;
        texture = ((static_cast<int>(std::floor(p.x() / 0.05)) + static_cast<int>(std::floor(p.y() / 0.05))) & 1)
                      ? 0.93
                      : 1.0;
      }
      auto ch = [&](std::uint8_t c) {
        return static_cast<std::uint8_t>(std::clamp(std::lround(c * shade * texture), 0L, 255L));
      };
      s.rgb(u, v) = rgb8{ch(colour.r), ch(colour.g), ch(colour.b)};
    }
  }
  // Noise (drawn for every pixel in row-major order, so holes do not change the noise).
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u) {
      const double g = detail::gaussian(rng);
      const float t = s.depth_true(u, v);
      if (std::isfinite(t)) s.depth(u, v) = static_cast<float>(t + config.noise_sigma * g);
    }

  // Invalid pixels: rectangular holes first, then single dropped pixels to reach the exact count.
  const std::size_t total = static_cast<std::size_t>(W) * static_cast<std::size_t>(H);
  const std::size_t target = static_cast<std::size_t>(std::llround(config.invalid_fraction * static_cast<double>(total)));
  std::vector<std::uint8_t> invalid(total, 0);
  std::size_t count = 0;
  for (std::size_t i = 0; i < total; ++i)
    if (!(s.depth.storage()[i] > 0.0f)) {
      invalid[i] = 1;
      ++count;
    }
  const int hole_w_max = std::max(2, W / 25), hole_h_max = std::max(2, H / 25);
  for (int h = 0; h < config.hole_count && count < target; ++h) {
    const int hw = detail::uniform_int(rng, 2, hole_w_max), hh = detail::uniform_int(rng, 2, hole_h_max);
    const int x0 = detail::uniform_int(rng, 0, std::max(0, W - hw)), y0 = detail::uniform_int(rng, 0, std::max(0, H - hh));
    for (int y = y0; y < std::min(H, y0 + hh) && count < target; ++y)
      for (int x = x0; x < std::min(W, x0 + hw) && count < target; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * W + x;
        if (!invalid[i]) {
          invalid[i] = 1;
          ++count;
        }
      }
  }
  while (count < target) {
    const std::size_t i = static_cast<std::size_t>(detail::uniform01(rng) * static_cast<double>(total));
    if (i < total && !invalid[i]) {
      invalid[i] = 1;
      ++count;
    }
  }
  for (std::size_t i = 0; i < total; ++i) {
    if (invalid[i]) {
      s.depth.storage()[i] = 0.0f;
      s.depth_mm.storage()[i] = 0;
    } else {
      const double mm = std::round(static_cast<double>(s.depth.storage()[i]) * 1000.0);
      s.depth_mm.storage()[i] = static_cast<std::uint16_t>(std::clamp(mm, 1.0, 65535.0));
    }
  }
  s.invalid_count = count;
  return s;
}
#else
;
#endif

}  // namespace gvla::sim
