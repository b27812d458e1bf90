// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Lifting perception results to 3D scene objects: segments (mask -> well-spread
/// pixels with valid depth -> robust lookup -> world) and parsed ASM answers
/// (normalised points -> pixels -> robust lookup -> world).
///
/// Points whose depth cannot be recovered (`core_errc::no_valid_depth`, or off the image:
/// `core_errc::out_of_range`) are dropped from the object and listed in
/// `lift_result::drops`; an object that keeps fewer than `min_points` points is
/// `perception_errc::too_few_points` (index = the object). Frames: `points_camera` in the
/// optical frame, `points_world = T_world_camera * points_camera`, metres.
///
/// Thread-safety: pure functions.

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/geometry/pixel_lookup.hpp"
#include "gvla/perception/asm_parser.hpp"
#include "gvla/perception/object_mask.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <span>
#include <string>
#include <system_error>
#include <vector>

namespace gvla {

/// @brief Lift settings.
struct lift_options {
  mask_sampling_options sampling{};  ///< segments: how many pixels per mask (k, default 3) and how
  lookup_options lookup{};           ///< the robust depth lookup (window radius, min valid, depth range)
  std::size_t min_points{3};         ///< fewest lifted points an object may keep (the paper's 3), >= 1; segments need sampling.k >= it
  /// ASM answers: role of object i (`roles[i]`, each a valid `object_role`); objects beyond
  /// the vector get `object_role::target` for the first object and `object_role::other` for the rest.
  std::vector<object_role> roles{};

  /// @brief Nothing, or `perception_errc::invalid_settings` naming the first field outside
  /// its domain (the sampling and lookup options' own checks included).
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = perception_errc::invalid_settings;
    if (auto ok = nested_settings(code, "lift_options::sampling", sampling.validate()); !ok) return ok;
    if (auto ok = nested_settings(code, "lift_options::lookup", lookup.validate()); !ok) return ok;
    if (min_points < 1) return setting_error(code, "lift_options::min_points", "must be >= 1", min_points);
    for (std::size_t i = 0; i < roles.size(); ++i)
      if (roles[i] != object_role::target && roles[i] != object_role::obstacle && roles[i] != object_role::other)
        return setting_error(code, "lift_options::roles[" + std::to_string(i) + "]",
                             "must be target, obstacle or other", roles[i]);
    return {};
  }
};

/// @brief One point that could not be lifted.
struct lift_drop {
  std::size_t object{0};       ///< index of the object
  std::size_t point{0};        ///< index of the point within the object's input points
  Eigen::Vector2d px{0, 0};    ///< the pixel coordinates that failed
  std::error_code code;        ///< `core_errc::no_valid_depth` or `core_errc::out_of_range`
};

/// @brief Lifted objects and the dropped points.
struct lift_result {
  std::vector<scene_object> objects;
  std::vector<lift_drop> drops;
};

namespace detail {

template <class DepthT>
[[nodiscard]] result<void> lift_into(const depth_view<DepthT>& depth, const camera& cam, std::size_t index,
                                     std::span<const Eigen::Vector2d> px, const lift_options& opt,
                                     scene_object& obj, std::vector<lift_drop>& drops) {
  for (std::size_t j = 0; j < px.size(); ++j) {
    auto p = lookup_point(depth, cam.intrinsics, px[j], opt.lookup);
    if (!p) {
      const auto& ec = p.error().code;
      if (ec == core_errc::no_valid_depth || ec == core_errc::out_of_range) {
        drops.push_back(lift_drop{index, j, px[j], ec});
        continue;
      }
      error e = p.error();
      e.index = index;
      return forward_error(std::move(e));
    }
    obj.points_px.push_back(px[j]);
    obj.points_camera.push_back(*p);
    obj.points_world.push_back(cam.T_world_camera * *p);
  }
  if (obj.points_world.size() < opt.min_points)
    return make_error(perception_errc::too_few_points,
                      "object '" + obj.label + "' keeps " + std::to_string(obj.points_world.size()) + " of " +
                          std::to_string(px.size()) + " points with valid depth, fewer than " +
                          std::to_string(opt.min_points),
                      std::nullopt, index);
  return {};
}

}  // namespace detail

/// @brief Lifts pixel points of one object.
/// @param index the object's index, used in drops and errors.
/// @return the object, or `perception_errc::too_few_points`, or the lookup's input
/// errors (`shape_mismatch`, `invalid_argument`), or `perception_errc::invalid_settings`
/// (`opt.validate()`).
template <class DepthT>
[[nodiscard]] result<scene_object> lift_pixels(const depth_view<DepthT>& depth, const camera& cam, std::string label,
                                               object_role role, double score, std::span<const Eigen::Vector2d> px,
                                               const lift_options& opt, std::vector<lift_drop>& drops,
                                               std::size_t index = 0) {
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  scene_object obj;
  obj.label = std::move(label);
  obj.role = role;
  obj.score = score;
  if (auto ok = detail::lift_into(depth, cam, index, px, opt, obj, drops); !ok) return forward_error(ok.error());
  return obj;
}

/// @brief Segments to scene objects: `opt.sampling.k` well-spread mask pixels with valid
/// depth per segment (`sample_mask_points`), each lifted with the robust lookup.
/// @return the objects (label, role, score from the segments) and the drops, or
/// `perception_errc::too_few_points` (a mask with too few valid pixels, or too few lifted
/// points), `perception_errc::empty_mask`, `core_errc::shape_mismatch` (mask vs depth);
/// the index is the segment's; `perception_errc::invalid_settings` (`opt.validate()`).
/// Example: `auto objs = gvla::lift_segments(frame.depth, frame.cam, outcome_segments);`
template <class DepthT>
[[nodiscard]] result<lift_result> lift_segments(const depth_view<DepthT>& depth, const camera& cam,
                                                std::span<const gvla::object_mask> segments, const lift_options& opt = {}) {
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  lift_result out;
  for (std::size_t i = 0; i < segments.size(); ++i) {
    const gvla::object_mask& s = segments[i];
    if (auto ok = check_segment(s, depth.pixels()); !ok) {
      error e = ok.error();
      e.index = i;
      return forward_error(std::move(e));
    }
    auto px = sample_mask_points(depth, s.mask_view(), cam.intrinsics, opt.sampling);
    if (!px) {
      error e = px.error();
      e.index = i;
      if (e.code == core_errc::too_few_points) e.code = make_error_code(perception_errc::too_few_points);
      return forward_error(std::move(e));
    }
    std::vector<Eigen::Vector2d> uv;
    uv.reserve(px->size());
    for (const pixel& p : *px) uv.emplace_back(p.x, p.y);
    auto obj = lift_pixels(depth, cam, s.label, s.role, s.score, uv, opt, out.drops, i);
    if (!obj) return forward_error(std::move(obj.error()));
    out.objects.push_back(std::move(*obj));
  }
  return out;
}

/// @brief A parsed ASM answer to scene objects: normalised points to pixels
/// (`normalized_to_pixel`, bottom-left convention), each lifted with the robust lookup.
/// Roles come from `opt.roles` (see `lift_options`); scores are 1.
/// @return the objects in answer order and the drops, or `perception_errc::too_few_points`
/// (index = object), or the lookup's input errors, or `perception_errc::invalid_settings`
/// (`opt.validate()`).
template <class DepthT>
[[nodiscard]] result<lift_result> lift_answer(const depth_view<DepthT>& depth, const camera& cam,
                                              const asm_answer& answer, const lift_options& opt = {}) {
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  lift_result out;
  for (std::size_t i = 0; i < answer.objects.size(); ++i) {
    const asm_object& a = answer.objects[i];
    const object_role role =
        i < opt.roles.size() ? opt.roles[i] : (i == 0 ? object_role::target : object_role::other);
    const auto uv = to_pixels(a, depth.width(), depth.height());
    auto obj = lift_pixels(depth, cam, a.label, role, 1.0, uv, opt, out.drops, i);
    if (!obj) return forward_error(std::move(obj.error()));
    out.objects.push_back(std::move(*obj));
  }
  return out;
}

}  // namespace gvla
