// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Obstacles JSON: boxes and cylinders in the world frame, read into an `obstacle_set`.
///
/// The document is one JSON object (both keys optional, each an array when present):
/// ```
/// { "boxes":     [{"T_world_box": 4x4 rows, "half_extents": [x, y, z], "name"?: "shelf"}],
///   "cylinders": [{"T_world_cylinder": 4x4 rows, "radius": r, "half_height": h, "name"?: "can"}] }
/// ```
/// Metres. The file is a safety input, so nothing in it passes unnoticed: a key the format
/// does not name (a misspelt `"box"`, a camera JSON given by mistake), a document with
/// neither `boxes` nor `cylinders`, and a `name` that is not a string are `bad_format`
/// (`{"boxes": []}` is an empty set, on purpose). A pose must be
/// finite with an orthonormal, right-handed rotation to within 1e-3 (`make_isometry`), a
/// translation within 1e6 m and a last row (0, 0, 0, 1); it is kept as written (nothing is
/// re-orthonormalised), so `make_obstacle_set` then refuses a rotation more than 1e-6 from
/// orthonormal (`obstacle_set::add_box`'s own check).
///
/// Reading is two steps: `parse_obstacles_json` (text -> `obstacles_file`, no FCL object is
/// made) and `make_obstacle_set` (-> FCL shapes, which checks the sizes). `read_obstacle_set`
/// does both.
///
/// Errors (`index` = the obstacle's position in the file, boxes first, then cylinders,
/// counting on: the first cylinder after two boxes is index 2):
///  - `core_errc::too_large` (with `offset`): larger than `max_obstacles_json_bytes`, nested
///    deeper than 16 levels or more than 1 Mi values, checked by the bounded JSON reader
///    before any DOM is built;
///  - `core_errc::bad_format`: not JSON (with `offset`: a syntax error, a number beyond a
///    double such as 1e400, NaN), not an object, an unknown key (the message names it; in
///    an obstacle, with its `index`), neither `boxes` nor `cylinders`, `boxes` /
///    `cylinders` not arrays, an obstacle that is not an object, a missing or malformed
///    pose, `half_extents` not 3 numbers, a cylinder without numeric `radius` and
///    `half_height`, a `name` that is not a string;
///  - `core_errc::invalid_argument`: a pose rejected by `make_isometry`;
///  - `collision_errc::invalid_shape` / `invalid_pose` (from `make_obstacle_set`): a size
///    not finite and > 0, a rotation more than 1e-6 from orthonormal.
///
/// Thread-safe: no shared state.

#include "gvla/collision/obstacles.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/result.hpp"
#include "gvla/text/json_reader.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief Largest obstacles JSON text accepted: 16 MiB (`core_errc::too_large` above).
inline constexpr std::size_t max_obstacles_json_bytes = std::size_t{16} << 20;

/// @brief A box of an obstacles file (see `obstacle_set::add_box`).
struct obstacle_box_spec {
  Eigen::Isometry3d T_world_box{Eigen::Isometry3d::Identity()};
  Eigen::Vector3d half_extents{Eigen::Vector3d::Zero()};
  std::string name;
};

/// @brief A cylinder of an obstacles file (see `obstacle_set::add_cylinder`).
struct obstacle_cylinder_spec {
  Eigen::Isometry3d T_world_cylinder{Eigen::Isometry3d::Identity()};
  double radius_m{0.0};
  double half_height_m{0.0};
  std::string name;
};

/// @brief What an obstacles JSON holds, in file order. Sizes are not yet checked.
struct obstacles_file {
  std::vector<obstacle_box_spec> boxes;
  std::vector<obstacle_cylinder_spec> cylinders;
};

/// @brief The bounds of an obstacles read: `max_obstacles_json_bytes`, depth 16, 1 Mi values.
[[nodiscard]] inline text::json_limits obstacles_json_limits() {
  text::json_limits lim;
  lim.max_bytes = max_obstacles_json_bytes;
  lim.max_depth = 16;
  lim.max_values = std::size_t{1} << 20;
  return lim;
}

namespace detail {

[[nodiscard]] inline error obstacle_error(core_errc code, std::string message, std::size_t index) {
  return error{make_error_code(code), std::move(message), std::nullopt, index};
}

/// @brief `o[key]`: a 4x4 array of numbers accepted by `make_isometry`.
[[nodiscard]] inline result<Eigen::Isometry3d> obstacle_pose(const nlohmann::json& o, const char* key, std::size_t index) {
  const auto it = o.find(key);
  if (it == o.end()) return forward_error(obstacle_error(core_errc::bad_format, std::string("missing \"") + key + "\"", index));
  const nlohmann::json& j = *it;
  const auto bad = [&] {
    return forward_error(obstacle_error(core_errc::bad_format, std::string(key) + ": a pose is a 4x4 array of rows of numbers", index));
  };
  if (!j.is_array() || j.size() != 4) return bad();
  Eigen::Matrix4d T;
  for (std::size_t r = 0; r < 4; ++r) {
    const nlohmann::json& row = j[r];
    if (!row.is_array() || row.size() != 4) return bad();
    for (std::size_t c = 0; c < 4; ++c) {
      if (!row[c].is_number()) return bad();
      T(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = row[c].get<double>();
    }
  }
  auto iso = make_isometry(T);
  if (!iso) return forward_error(error{iso.error().code, std::string(key) + ": " + iso.error().message, std::nullopt, index});
  return iso;
}

/// @brief An obstacle's keys other than its pose and sizes: an unknown key or a `name`
/// that is not a string is `bad_format`; the name (empty when absent) otherwise.
[[nodiscard]] inline result<std::string> obstacle_name(const nlohmann::json& o, std::initializer_list<std::string_view> keys,
                                                       const char* what, std::size_t index) {
  if (auto k = text::first_unknown_key(o, keys))
    return forward_error(obstacle_error(core_errc::bad_format,
                                        std::string(what) + " has an unknown key \"" + text::detail::printable_key(*k) + "\"", index));
  const auto it = o.find("name");
  if (it == o.end()) return std::string();
  if (!it->is_string()) return forward_error(obstacle_error(core_errc::bad_format, "\"name\" must be a string", index));
  return it->get<std::string>();
}

}  // namespace detail

/// @brief Reads obstacles from a parsed JSON value (see the file doc for keys and errors).
[[nodiscard]] inline result<obstacles_file> obstacles_from_json(const nlohmann::json& j) {
  if (!j.is_object()) return make_error(core_errc::bad_format, "obstacles JSON is not an object");
  if (auto k = text::first_unknown_key(j, {"boxes", "cylinders"}))
    return make_error(core_errc::bad_format,
                      "obstacles JSON has an unknown key \"" + text::detail::printable_key(*k) + "\" (the keys are \"boxes\" and \"cylinders\")");
  const auto boxes = j.find("boxes");
  const auto cylinders = j.find("cylinders");
  if (boxes == j.end() && cylinders == j.end())
    return make_error(core_errc::bad_format, "obstacles JSON has neither \"boxes\" nor \"cylinders\"");
  if ((boxes != j.end() && !boxes->is_array()) || (cylinders != j.end() && !cylinders->is_array()))
    return make_error(core_errc::bad_format, "\"boxes\" and \"cylinders\" must be arrays");
  obstacles_file out;
  std::size_t i = 0;
  if (boxes != j.end()) {
    out.boxes.reserve(boxes->size());
    for (const nlohmann::json& b : *boxes) {
      if (!b.is_object()) return forward_error(detail::obstacle_error(core_errc::bad_format, "a box is an object", i));
      auto T = detail::obstacle_pose(b, "T_world_box", i);
      if (!T) return forward_error(std::move(T.error()));
      const auto h = b.find("half_extents");
      if (h == b.end() || !h->is_array() || h->size() != 3 || !(*h)[0].is_number() || !(*h)[1].is_number() ||
          !(*h)[2].is_number())
        return forward_error(detail::obstacle_error(core_errc::bad_format, "\"half_extents\" must be 3 numbers", i));
      auto name = detail::obstacle_name(b, {"T_world_box", "half_extents", "name"}, "a box", i);
      if (!name) return forward_error(std::move(name.error()));
      out.boxes.push_back({*T, {(*h)[0].get<double>(), (*h)[1].get<double>(), (*h)[2].get<double>()}, std::move(*name)});
      ++i;
    }
  }
  if (cylinders != j.end()) {
    out.cylinders.reserve(cylinders->size());
    for (const nlohmann::json& c : *cylinders) {
      if (!c.is_object()) return forward_error(detail::obstacle_error(core_errc::bad_format, "a cylinder is an object", i));
      auto T = detail::obstacle_pose(c, "T_world_cylinder", i);
      if (!T) return forward_error(std::move(T.error()));
      const auto r = c.find("radius");
      const auto h = c.find("half_height");
      if (r == c.end() || h == c.end() || !r->is_number() || !h->is_number())
        return forward_error(detail::obstacle_error(core_errc::bad_format, "a cylinder needs numeric radius and half_height", i));
      auto name = detail::obstacle_name(c, {"T_world_cylinder", "radius", "half_height", "name"}, "a cylinder", i);
      if (!name) return forward_error(std::move(name.error()));
      out.cylinders.push_back({*T, r->get<double>(), h->get<double>(), std::move(*name)});
      ++i;
    }
  }
  return out;
}

/// @brief Parses obstacles JSON text (see the file doc) through the bounded JSON reader.
/// @return the obstacles; `too_large` / `bad_format` with the byte offset for a text that is
///         too big, too deep or not JSON, and the errors of `obstacles_from_json`.
/// Example: `auto f = gvla::parse_obstacles_json(R"({"boxes": [{"T_world_box": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], "half_extents": [0.1, 0.1, 0.1]}]})");`
[[nodiscard]] inline result<obstacles_file> parse_obstacles_json(std::string_view text) {
  auto parsed = text::read_json(text, obstacles_json_limits(), "obstacles JSON");
  if (!parsed) return forward_error(std::move(parsed.error()));
  return obstacles_from_json(*parsed);
}

/// @brief The FCL obstacle set of `f` (boxes, then cylinders, in file order).
/// @return the set, or `collision_errc::invalid_shape` / `invalid_pose` with `index` as in the file doc.
[[nodiscard]] inline result<obstacle_set> make_obstacle_set(const obstacles_file& f) {
  obstacle_set set;
  std::size_t i = 0;
  const auto at = [&i](const error& e) { return forward_error(error{e.code, e.message, std::nullopt, i}); };
  for (const obstacle_box_spec& b : f.boxes) {
    if (auto r = set.add_box(b.T_world_box, b.half_extents, b.name); !r) return at(r.error());
    ++i;
  }
  for (const obstacle_cylinder_spec& c : f.cylinders) {
    if (auto r = set.add_cylinder(c.T_world_cylinder, c.radius_m, c.half_height_m, c.name); !r) return at(r.error());
    ++i;
  }
  return set;
}

/// @brief `parse_obstacles_json` then `make_obstacle_set`.
[[nodiscard]] inline result<obstacle_set> read_obstacle_set(std::string_view text) {
  auto f = parse_obstacles_json(text);
  if (!f) return forward_error(std::move(f.error()));
  return make_obstacle_set(*f);
}

}  // namespace gvla
