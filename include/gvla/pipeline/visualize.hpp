// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Pictures of a pipeline run: an RGB overlay (the objects' points, the projected
/// path, the chosen grasp's gripper outline) and a point cloud of the scene with the path
/// and the gripper at the grasp, for a PLY viewer. Header-only, no I/O: write the results
/// with `gvla/io/png.hpp` and `gvla/io/ply.hpp`.
///
/// **Overlay** (`draw_overlay`), drawn in this order onto a copy of the RGB image:
///  1. each segment's mask tinted with its object's role colour (`mask_alpha`, 0 = off;
///     only masks of the image's size);
///  2. each lifted object's pixel points (`scene_object::points_px`) as filled circles in
///     the role colour, with a one-pixel dark rim;
///  3. the path: the assembled trajectory's waypoints when there is one, else the planned
///     path (world steps); world points are projected through `cam`, consecutive points
///     joined by lines, gripper actions marked at the current point (closing: a filled
///     square; opening: a hollow square);
///  4. the chosen grasp: the 12 edges of each box of `style.gripper.boxes(width)` in the
///     grasp frame `T_world_grasp`, projected, and a cross at the TCP.
///
/// Geometry rules: world points go to the camera frame with `cam.T_world_camera.inverse()`
/// and through `cam.intrinsics.project`; a line whose end is behind the camera is clipped
/// at the near plane `near_plane_m` (a point behind it is skipped); everything is clipped to
/// the image rectangle. Non-finite coordinates (NaN, inf) are skipped, never drawn. No
/// pixel outside the image is ever written, whatever the report holds (the output image
/// has the RGB view's size; an empty view gives a grey canvas of the intrinsics' size).
///
/// **Cloud** (`scene_cloud_with_overlay`): the scene's finite points with their colours
/// (grey when the cloud has none), then the path (trajectory, else planned path) sampled
/// every `path_step_m` along each segment in `path_colour`, then the six faces of every
/// gripper box at the chosen grasp sampled on a grid of spacing at most `gripper_step_m`
/// in `gripper_colour`. Every gripper sample lies exactly on a box face (up to float
/// rounding of the world transform).
///
/// Thread-safety: pure functions of their arguments.

#include "gvla/core/camera.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/image.hpp"
#include "gvla/grasp/gripper.hpp"
#include "gvla/pipeline/pipeline.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

namespace gvla {

/// @brief How the overlay is drawn. Sizes in pixels, colours 8-bit RGB.
struct overlay_style {
  rgb8 target_colour{40, 255, 40};     ///< objects with the `target` role
  rgb8 obstacle_colour{255, 60, 60};   ///< `obstacle`
  rgb8 other_colour{60, 160, 255};     ///< `other` (destinations such as a mat)
  rgb8 path_colour{255, 230, 0};
  rgb8 close_colour{255, 80, 0};       ///< marks where the gripper closes (Grasp / Close Gripper)
  rgb8 open_colour{0, 230, 230};       ///< marks where the gripper opens
  rgb8 grasp_colour{255, 0, 255};      ///< the gripper outline at the chosen grasp
  double point_radius_px{4.0};         ///< object point discs, pixels (>= 0)
  int mark_half_px{5};                 ///< half side of the action marks, pixels (>= 0)
  double mask_alpha{0.30};             ///< mask tint opacity in [0, 1]; 0 = no tint
  double near_plane_m{1e-3};           ///< lines are clipped at camera z = near_plane_m, metres (> 0)
  parallel_jaw_gripper gripper{};      ///< the gripper model drawn at the grasp (use the pipeline's)
  bool draw_masks{true};
  bool draw_points{true};
  bool draw_path{true};
  bool draw_grasp{true};
};

/// @brief What `draw_overlay` did (diagnostics, for tests and logs).
struct overlay_stats {
  std::size_t points_drawn{0};      ///< object points with at least one pixel on the image
  std::size_t points_skipped{0};    ///< object points that were non-finite or wholly off the image
  std::size_t path_points{0};       ///< path points considered
  std::size_t path_points_behind{0};///< path points behind the near plane or non-finite
  std::size_t segments_drawn{0};    ///< line segments with at least one pixel on the image
  bool grasp_drawn{false};          ///< a chosen grasp existed and its outline was drawn
};

/// @brief How the overlay cloud is built. Lengths in metres.
struct cloud_overlay_style {
  rgb8 scene_grey{150, 150, 150};    ///< the colour of scene points when the cloud has no RGB
  rgb8 path_colour{255, 230, 0};
  rgb8 gripper_colour{255, 0, 255};
  double path_step_m{0.003};         ///< spacing of the path samples, metres (> 0)
  double gripper_step_m{0.002};      ///< largest spacing of the gripper face samples, metres (> 0)
  std::size_t max_samples_per_segment{100000};  ///< cap for absurdly long path segments
};

namespace detail {

/// @brief A tiny raster with bounds-checked writes only.
class canvas {
 public:
  explicit canvas(image<rgb8>& img) : img_(img) {}
  [[nodiscard]] int width() const noexcept { return img_.width(); }
  [[nodiscard]] int height() const noexcept { return img_.height(); }
  void put(int x, int y, rgb8 c) noexcept {
    if (x >= 0 && y >= 0 && x < img_.width() && y < img_.height()) img_(x, y) = c;
  }
  void blend(int x, int y, rgb8 c, double a) noexcept {
    if (!(x >= 0 && y >= 0 && x < img_.width() && y < img_.height())) return;
    rgb8& p = img_(x, y);
    auto mix = [a](std::uint8_t s, std::uint8_t d) {
      const double v = (1.0 - a) * s + a * d;
      return static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L));
    };
    p = rgb8{mix(p.r, c.r), mix(p.g, c.g), mix(p.b, c.b)};
  }

  /// @brief Integer range [lo, hi] of pixel indices covering [a, b] clipped to [0, n); false when empty.
  [[nodiscard]] static bool clip_range(double a, double b, int n, int& lo, int& hi) noexcept {
    if (!(std::isfinite(a) && std::isfinite(b)) || n <= 0) return false;
    const double l = std::max(std::ceil(a), 0.0), h = std::min(std::floor(b), static_cast<double>(n - 1));
    if (!(l <= h)) return false;
    lo = static_cast<int>(l);
    hi = static_cast<int>(h);
    return true;
  }

  /// @brief Filled disc of radius r (pixel centres within r of (u, v)). @return a pixel was on the image.
  bool disc(double u, double v, double r, rgb8 c) noexcept {
    int x0, x1, y0, y1;
    if (!clip_range(u - r, u + r, width(), x0, x1) || !clip_range(v - r, v + r, height(), y0, y1)) return false;
    bool any = false;
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const double dx = x - u, dy = y - v;
        if (dx * dx + dy * dy <= r * r) {
          put(x, y, c);
          any = true;
        }
      }
    return any;
  }

  /// @brief Square of half side h centred at the pixel containing (u, v): filled or hollow.
  void square(double u, double v, int h, rgb8 c, bool filled) noexcept {
    if (!(std::isfinite(u) && std::isfinite(v)) || h < 0) return;
    const double cu = round_half_up(u), cv = round_half_up(v);
    int x0, x1, y0, y1;
    if (!clip_range(cu - h, cu + h, width(), x0, x1) || !clip_range(cv - h, cv + h, height(), y0, y1)) return;
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const bool edge = std::abs(x - cu) == h || std::abs(y - cv) == h;
        if (filled || edge) put(x, y, c);
      }
  }

  /// @brief A one-pixel line between continuous pixel coordinates, clipped to the image
  /// first (Liang-Barsky), then stepped with a DDA. @return a pixel was on the image.
  bool line(Eigen::Vector2d a, Eigen::Vector2d b, rgb8 c) noexcept {
    if (!a.allFinite() || !b.allFinite() || width() <= 0 || height() <= 0) return false;
    const double xmin = -0.5, ymin = -0.5, xmax = width() - 0.5, ymax = height() - 0.5;
    const Eigen::Vector2d d = b - a;
    double t0 = 0.0, t1 = 1.0;
    const std::array<double, 4> p{-d.x(), d.x(), -d.y(), d.y()};
    const std::array<double, 4> q{a.x() - xmin, xmax - a.x(), a.y() - ymin, ymax - a.y()};
    for (std::size_t k = 0; k < 4; ++k) {
      if (p[k] == 0.0) {
        if (q[k] < 0.0) return false;
        continue;
      }
      const double t = q[k] / p[k];
      if (p[k] < 0.0) t0 = std::max(t0, t);
      else t1 = std::min(t1, t);
      if (t0 > t1) return false;
    }
    const Eigen::Vector2d s = a + t0 * d, e = a + t1 * d;
    const double len = std::max(std::abs(e.x() - s.x()), std::abs(e.y() - s.y()));
    const int n = static_cast<int>(std::ceil(len)) + 1;  // len <= image diagonal after clipping
    bool any = false;
    for (int i = 0; i < n; ++i) {
      const double t = n == 1 ? 0.0 : static_cast<double>(i) / (n - 1);
      const Eigen::Vector2d q2 = s + t * (e - s);
      const int x = static_cast<int>(std::floor(q2.x() + 0.5)), y = static_cast<int>(std::floor(q2.y() + 0.5));
      if (x >= 0 && y >= 0 && x < width() && y < height()) {
        put(x, y, c);
        any = true;
      }
    }
    return any;
  }

 private:
  image<rgb8>& img_;
};

/// @brief Projects world points through a camera, clipping segments at the near plane.
struct projector {
  const camera& cam;
  Eigen::Isometry3d T_camera_world;
  double near_m;

  projector(const camera& c, double near_plane_m)
      : cam(c), T_camera_world(c.T_world_camera.inverse()),
        near_m(std::isfinite(near_plane_m) && near_plane_m > 0.0 ? near_plane_m : 1e-3) {}

  [[nodiscard]] std::optional<Eigen::Vector2d> point(const Eigen::Vector3d& p_world) const {
    if (!p_world.allFinite()) return std::nullopt;
    const Eigen::Vector3d p = T_camera_world * p_world;
    if (!(p.z() >= near_m)) return std::nullopt;
    auto uv = cam.intrinsics.project(p);
    if (!uv || !uv->allFinite()) return std::nullopt;
    return uv;
  }

  /// @brief The segment's part in front of the near plane, projected; nullopt when none.
  [[nodiscard]] std::optional<std::pair<Eigen::Vector2d, Eigen::Vector2d>> segment(const Eigen::Vector3d& a_world,
                                                                                   const Eigen::Vector3d& b_world) const {
    if (!a_world.allFinite() || !b_world.allFinite()) return std::nullopt;
    Eigen::Vector3d a = T_camera_world * a_world, b = T_camera_world * b_world;
    const bool ia = a.z() >= near_m, ib = b.z() >= near_m;
    if (!ia && !ib) return std::nullopt;
    if (!ia || !ib) {
      const double t = (near_m - a.z()) / (b.z() - a.z());  // b.z() != a.z() since one is in front
      const Eigen::Vector3d m = a + t * (b - a);
      (ia ? b : a) = m;
      (ia ? b : a).z() = near_m;
    }
    auto ua = cam.intrinsics.project(a), ub = cam.intrinsics.project(b);
    if (!ua || !ub || !ua->allFinite() || !ub->allFinite()) return std::nullopt;
    return std::make_pair(*ua, *ub);
  }
};

[[nodiscard]] inline rgb8 role_colour(object_role r, const overlay_style& s) noexcept {
  switch (r) {
    case object_role::target: return s.target_colour;
    case object_role::obstacle: return s.obstacle_colour;
    case object_role::other: return s.other_colour;
  }
  return s.other_colour;
}

/// @brief A point of the drawn path: a position and, for action marks, whether it closes.
struct path_vertex {
  Eigen::Vector3d p_world{Eigen::Vector3d::Zero()};
  enum class mark : std::uint8_t { none, close, open } what{mark::none};
};

/// @brief The path to draw: the trajectory's waypoints, else the planned world path.
[[nodiscard]] inline std::vector<path_vertex> path_of(const pipeline_report& r) {
  std::vector<path_vertex> out;
  if (r.trajectory_world) {
    for (const auto& w : r.trajectory_world->waypoints) {
      path_vertex v;
      v.p_world = w.p_world;
      v.what = w.kind == waypoint_kind::close  ? path_vertex::mark::close
               : w.kind == waypoint_kind::open ? path_vertex::mark::open
                                               : path_vertex::mark::none;
      out.push_back(v);
    }
    return out;
  }
  if (!r.plan.path) return out;
  std::optional<Eigen::Vector3d> current;
  for (const auto& s : r.plan.path->path_world) {
    if (s.is_point()) {
      current = s.p_world;
      out.push_back({s.p_world, path_vertex::mark::none});
    } else if (current) {
      out.push_back({*current, s.action == gripper_action::open_gripper ? path_vertex::mark::open
                                                                        : path_vertex::mark::close});
    }
  }
  return out;
}

/// @brief The chosen grasp, when the report has a valid selection.
[[nodiscard]] inline std::optional<grasp_candidate> chosen_grasp(const pipeline_report& r) {
  if (!r.grasp.selection || r.grasp.selection->index >= r.grasp.candidates.size()) return std::nullopt;
  const grasp_candidate& c = r.grasp.candidates[r.grasp.selection->index];
  if (!c.T_world_grasp.matrix().allFinite() || !std::isfinite(c.width_m) || c.width_m < 0.0) return std::nullopt;
  return c;
}

/// @brief The 8 corners of a gripper box in the world (bit 0: +x, bit 1: +y, bit 2: +z).
[[nodiscard]] inline std::array<Eigen::Vector3d, 8> box_corners_world(const gripper_box& b,
                                                                      const Eigen::Isometry3d& T_world_grasp) {
  std::array<Eigen::Vector3d, 8> out;
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d s((k & 1) ? 1.0 : -1.0, (k & 2) ? 1.0 : -1.0, (k & 4) ? 1.0 : -1.0);
    out[static_cast<std::size_t>(k)] =
        T_world_grasp * (b.centre_grasp + b.R_grasp_box * s.cwiseProduct(b.half_extents_m));
  }
  return out;
}

}  // namespace detail

/// @brief Draws a run onto a copy of its RGB image (see the file doc).
/// @param rgb the frame's RGB view (the pixels `points_px` refer to); may be empty
/// @param cam the frame's camera (intrinsics and `T_world_camera`)
/// @param report a pipeline report, complete or failed at any stage
/// @param style colours, sizes, the gripper model, what to draw
/// @param[out] stats optional diagnostics
/// @return the overlay, of `rgb`'s size (or a grey canvas of the intrinsics' size when
///   `rgb` is empty). Never writes outside it.
/// Example: `auto png = gvla::draw_overlay(frame.rgb, frame.cam, report, {.gripper = p.settings.gripper});`
[[nodiscard]] inline image<rgb8> draw_overlay(image_view<rgb8> rgb, const camera& cam, const pipeline_report& report,
                                              const overlay_style& style = {}, overlay_stats* stats = nullptr) {
  overlay_stats st;
  image<rgb8> out;
  if (rgb.empty()) {
    const int w = std::clamp(cam.intrinsics.width, 0, max_image_side);
    const int h = std::clamp(cam.intrinsics.height, 0, max_image_side);
    out = image<rgb8>(w, h, rgb8{96, 96, 96});
  } else {
    out = image<rgb8>(rgb.width(), rgb.height());
    for (int y = 0; y < rgb.height(); ++y) std::copy_n(rgb.row(y), rgb.width(), &out(0, y));
  }
  detail::canvas cv(out);
  const detail::projector proj(cam, style.near_plane_m);

  // 1. mask tints, in the colour of the object (or segment) role.
  const double alpha = std::isfinite(style.mask_alpha) ? std::clamp(style.mask_alpha, 0.0, 1.0) : 0.0;
  if (style.draw_masks && alpha > 0.0)
    for (const auto& s : report.perception.segments) {
      if (s.mask.width() != out.width() || s.mask.height() != out.height()) continue;
      const rgb8 c = detail::role_colour(s.role, style);
      for (int y = 0; y < out.height(); ++y)
        for (int x = 0; x < out.width(); ++x)
          if (s.mask(x, y) != 0) cv.blend(x, y, c, alpha);
    }

  // 2. object points.
  const double r = std::isfinite(style.point_radius_px) ? std::clamp(style.point_radius_px, 0.0, 256.0) : 0.0;
  if (style.draw_points)
    for (const auto& o : report.lifted.objects)
      for (const auto& p : o.points_px) {
        if (!p.allFinite()) {
          ++st.points_skipped;
          continue;
        }
        cv.disc(p.x(), p.y(), r + 1.0, rgb8{20, 20, 20});
        if (cv.disc(p.x(), p.y(), r, detail::role_colour(o.role, style)))
          ++st.points_drawn;
        else
          ++st.points_skipped;
      }

  // 3. the path.
  if (style.draw_path) {
    const auto path = detail::path_of(report);
    st.path_points = path.size();
    for (std::size_t i = 0; i + 1 < path.size(); ++i)
      if (auto seg = proj.segment(path[i].p_world, path[i + 1].p_world))
        if (cv.line(seg->first, seg->second, style.path_colour)) ++st.segments_drawn;
    const int h = std::clamp(style.mark_half_px, 0, 256);
    for (const auto& v : path) {
      const auto uv = proj.point(v.p_world);
      if (!uv) {
        ++st.path_points_behind;
        continue;
      }
      if (v.what == detail::path_vertex::mark::close)
        cv.square(uv->x(), uv->y(), h, style.close_colour, true);
      else if (v.what == detail::path_vertex::mark::open)
        cv.square(uv->x(), uv->y(), h, style.open_colour, false);
      else
        cv.square(uv->x(), uv->y(), 1, style.path_colour, true);
    }
  }

  // 4. the gripper at the chosen grasp.
  if (style.draw_grasp)
    if (const auto g = detail::chosen_grasp(report)) {
      static constexpr std::array<std::array<int, 2>, 12> edges{{{0, 1}, {2, 3}, {4, 5}, {6, 7}, {0, 2}, {1, 3},
                                                                 {4, 6}, {5, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}}};
      for (const auto& b : style.gripper.boxes(g->width_m)) {
        const auto c = detail::box_corners_world(b, g->T_world_grasp);
        for (const auto& e : edges)
          if (auto seg = proj.segment(c[static_cast<std::size_t>(e[0])], c[static_cast<std::size_t>(e[1])]))
            cv.line(seg->first, seg->second, style.grasp_colour);
      }
      if (const auto tcp = proj.point(g->tcp_world())) {
        cv.line(*tcp - Eigen::Vector2d(4, 0), *tcp + Eigen::Vector2d(4, 0), style.grasp_colour);
        cv.line(*tcp - Eigen::Vector2d(0, 4), *tcp + Eigen::Vector2d(0, 4), style.grasp_colour);
      }
      st.grasp_drawn = true;
    }
  if (stats) *stats = st;
  return out;
}

/// @brief Samples the six faces of a box (grasp-frame description) into world points.
/// Each face is a grid with `ceil(side / step) + 1` samples per side, corners included, so
/// every sample lies on the face (at most 501 per side: absurd boxes get a coarser grid).
/// @pre `step_m > 0` and finite.
inline void sample_box_surface(const gripper_box& b, const Eigen::Isometry3d& T_world_grasp, double step_m,
                               std::vector<Eigen::Vector3f>& out) {
  const Eigen::Vector3d h = b.half_extents_m.cwiseMax(0.0);
  auto count = [step_m](double side) {
    const double n = std::ceil(side / step_m - 1e-9);  // 0.01 / 0.002 is 5, not 5.000000000000001
    return static_cast<int>(std::clamp(n, 1.0, 500.0)) + 1;  // bounded for absurd sizes
  };
  for (int axis = 0; axis < 3; ++axis) {
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    const int n1 = count(2.0 * h[a1]), n2 = count(2.0 * h[a2]);
    for (const double sgn : {-1.0, 1.0})
      for (int i = 0; i < n1; ++i)
        for (int j = 0; j < n2; ++j) {
          Eigen::Vector3d q;
          q[axis] = sgn * h[axis];
          q[a1] = -h[a1] + 2.0 * h[a1] * i / (n1 - 1);
          q[a2] = -h[a2] + 2.0 * h[a2] * j / (n2 - 1);
          out.push_back((T_world_grasp * (b.centre_grasp + b.R_grasp_box * q)).cast<float>());
        }
  }
}

/// @brief The scene cloud with the path and the gripper at the chosen grasp (see the file doc).
/// @param scene_world the scene cloud, world frame (e.g. `backproject(..., {.frame = cloud_frame::world})`)
/// @param report the run (its trajectory or planned path, and its chosen grasp)
/// @param gripper the gripper model (use the pipeline's `settings.gripper`)
/// @param style colours and sampling steps
/// @return a cloud with RGB on every point; `pixel_index` kept for the scene points
///   (`no_pixel` on the added ones) when the input has it.
/// @pre `scene_world.consistent()`; `style` steps finite and > 0 (else the defaults are used).
/// Example: `io::write_ply("scene.ply", gvla::scene_cloud_with_overlay(cloud, report, p.settings.gripper));`
[[nodiscard]] inline point_cloud scene_cloud_with_overlay(const point_cloud& scene_world, const pipeline_report& report,
                                                          const parallel_jaw_gripper& gripper,
                                                          const cloud_overlay_style& style = {}) {
  point_cloud out;
  const bool rgb = scene_world.has_rgb() && scene_world.rgb.size() == scene_world.xyz.size();
  const bool pix = scene_world.has_pixel_index() && scene_world.pixel_index.size() == scene_world.xyz.size();
  out.xyz.reserve(scene_world.size());
  out.rgb.reserve(scene_world.size());
  for (std::size_t i = 0; i < scene_world.size(); ++i) {
    if (!scene_world.xyz[i].allFinite()) continue;
    out.xyz.push_back(scene_world.xyz[i]);
    out.rgb.push_back(rgb ? scene_world.rgb[i] : style.scene_grey);
    if (pix) out.pixel_index.push_back(scene_world.pixel_index[i]);
  }
  // Colours (and pixel indices) for the points appended since the last call.
  auto colour_new = [&](rgb8 c) {
    out.rgb.resize(out.xyz.size(), c);
    if (pix) out.pixel_index.resize(out.xyz.size(), no_pixel);
  };

  const double path_step = std::isfinite(style.path_step_m) && style.path_step_m > 0 ? style.path_step_m : 0.003;
  const auto path = detail::path_of(report);
  for (std::size_t i = 0; i < path.size(); ++i) {
    const Eigen::Vector3d a = path[i].p_world;
    if (!a.allFinite()) continue;
    if (i + 1 == path.size() || !path[i + 1].p_world.allFinite()) {
      if (a.cast<float>().allFinite()) out.xyz.push_back(a.cast<float>());
      continue;
    }
    const Eigen::Vector3d b = path[i + 1].p_world;
    const double len = (b - a).norm();
    const double n = std::min(std::ceil(len / path_step), static_cast<double>(std::max<std::size_t>(style.max_samples_per_segment, 1)));
    const auto steps = static_cast<std::size_t>(std::max(n, 1.0));
    for (std::size_t k = 0; k < steps; ++k) {
      const Eigen::Vector3f q = (a + (b - a) * (static_cast<double>(k) / static_cast<double>(steps))).cast<float>();
      if (q.allFinite()) out.xyz.push_back(q);  // a finite double beyond float's range is skipped
    }
  }
  colour_new(style.path_colour);

  const double grip_step =
      std::isfinite(style.gripper_step_m) && style.gripper_step_m > 0 ? style.gripper_step_m : 0.002;
  if (const auto g = detail::chosen_grasp(report); g && gripper.validate() && g->width_m <= gripper.max_opening_m) {
    for (const auto& b : gripper.boxes(g->width_m)) sample_box_surface(b, g->T_world_grasp, grip_step, out.xyz);
    colour_new(style.gripper_colour);
  }
  return out;
}

}  // namespace gvla
