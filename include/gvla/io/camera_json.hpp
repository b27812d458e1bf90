// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Camera JSON: intrinsics, depth scale and an optional camera pose, read and written.
///
/// The document is one JSON object:
/// ```
/// { "width": 640, "height": 480,                  // pixels, integers in [1, gvla::max_image_side]
///   "fx": 615.0, "fy": 615.0, "cx": 319.5, "cy": 239.5,   // pixels (pixel-centre convention)
///   "depth_scale": 1000.0,                        // optional: metres = stored value / depth_scale
///   "T_world_camera": [[r00, r01, r02, tx], ..., [0, 0, 0, 1]] }   // optional, 4x4 rows, metres
/// ```
/// Instead of `fx, fy, cx, cy` the file may hold `"K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`;
/// when both are present they must agree. Unknown keys are ignored (real camera files carry
/// file names and notes). A `null` optional key counts as absent.
///
/// Errors: `bad_format` (not JSON, with the byte offset; a number that overflows a double; not an object; a required key
/// missing; a value of the wrong type or shape; a non-integral width), `invalid_argument`
/// (values rejected by `pinhole::create` / `pinhole::from_K` / `make_isometry`, a depth scale
/// that is not finite and > 0, K disagreeing with fx/fy/cx/cy), `too_large` (a side above
/// `gvla::max_image_side`, a file above `max_camera_json_bytes`), `io_error` (cannot read).
///
/// Thread-safe: no shared state.

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/io/file.hpp"
#include "gvla/text/json_reader.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <string_view>

namespace gvla::io {

/// @brief Largest camera JSON file accepted: 16 MiB (`core_errc::too_large` above).
inline constexpr std::uint64_t max_camera_json_bytes = std::uint64_t{16} << 20;

/// @brief What a camera JSON holds.
struct camera_file {
  camera cam{};                       ///< intrinsics and `T_world_camera` (identity when the file has none)
  std::optional<float> depth_scale{};  ///< stored depth units per metre (1000 = millimetres); absent when the file has none
  bool has_T_world_camera{false};     ///< true when the file gave the pose
};

namespace detail {

[[nodiscard]] inline result<double> json_number(const nlohmann::json& j, const char* key) {
  if (!j.is_number()) return make_error(core_errc::bad_format, std::string("'") + key + "' must be a number");
  return j.get<double>();
}

[[nodiscard]] inline result<int> json_side(const nlohmann::json& root, const char* key) {
  const auto it = root.find(key);
  if (it == root.end() || it->is_null())
    return make_error(core_errc::bad_format, std::string("camera JSON lacks '") + key + "'");
  if (it->is_number_unsigned() || it->is_number_integer()) {
    const std::int64_t v = it->is_number_unsigned()
                               ? static_cast<std::int64_t>(std::min<std::uint64_t>(it->get<std::uint64_t>(), INT64_MAX))
                               : it->get<std::int64_t>();
    if (v > max_image_side)
      return make_error(core_errc::too_large, std::string("'") + key + "' is above gvla::max_image_side");
    if (v <= 0) return make_error(core_errc::invalid_argument, std::string("'") + key + "' must be positive");
    return static_cast<int>(v);
  }
  if (it->is_number_float()) {
    const double d = it->get<double>();
    if (!std::isfinite(d) || d != std::floor(d))
      return make_error(core_errc::bad_format, std::string("'") + key + "' must be an integer");
    if (d > max_image_side)
      return make_error(core_errc::too_large, std::string("'") + key + "' is above gvla::max_image_side");
    if (d <= 0) return make_error(core_errc::invalid_argument, std::string("'") + key + "' must be positive");
    return static_cast<int>(d);
  }
  return make_error(core_errc::bad_format, std::string("'") + key + "' must be an integer");
}

/// @brief A rows x cols nested array of numbers.
template <int Rows, int Cols>
[[nodiscard]] result<Eigen::Matrix<double, Rows, Cols>> json_matrix(const nlohmann::json& j, const char* key) {
  const std::string shape = std::to_string(Rows) + "x" + std::to_string(Cols);
  if (!j.is_array() || j.size() != static_cast<std::size_t>(Rows))
    return make_error(core_errc::bad_format, std::string("'") + key + "' must be a " + shape + " array of rows");
  Eigen::Matrix<double, Rows, Cols> m;
  for (int r = 0; r < Rows; ++r) {
    const auto& row = j[static_cast<std::size_t>(r)];
    if (!row.is_array() || row.size() != static_cast<std::size_t>(Cols))
      return make_error(core_errc::bad_format, std::string("'") + key + "' must be a " + shape + " array of rows",
                        std::nullopt, static_cast<std::size_t>(r));
    for (int c = 0; c < Cols; ++c) {
      const auto& v = row[static_cast<std::size_t>(c)];
      if (!v.is_number())
        return make_error(core_errc::bad_format, std::string("'") + key + "' holds a non-number",
                          std::nullopt, static_cast<std::size_t>(r));
      m(r, c) = v.get<double>();
    }
  }
  return m;
}

}  // namespace detail

/// @brief A rigid transform from a JSON array of 4 rows of 4 numbers (as `T_world_camera`);
/// `key` names it in messages. Errors: `bad_format` (shape, types), `invalid_argument`
/// (not rigid, see `make_isometry`).
[[nodiscard]] inline result<Eigen::Isometry3d> isometry_from_json(const nlohmann::json& j, const char* key) {
  auto T = detail::json_matrix<4, 4>(j, key);
  if (!T) return forward_error(std::move(T.error()));
  return make_isometry(*T);
}

/// @brief Reads a camera from a parsed JSON value (see the file doc for keys and errors).
[[nodiscard]] inline result<camera_file> camera_from_json(const nlohmann::json& root) {
  if (!root.is_object()) return make_error(core_errc::bad_format, "camera JSON must be an object");
  auto width = detail::json_side(root, "width");
  if (!width) return forward_error(std::move(width.error()));
  auto height = detail::json_side(root, "height");
  if (!height) return forward_error(std::move(height.error()));

  const char* names[4] = {"fx", "fy", "cx", "cy"};
  std::optional<double> v[4];
  for (int i = 0; i < 4; ++i) {
    const auto it = root.find(names[i]);
    if (it == root.end() || it->is_null()) continue;
    auto n = detail::json_number(*it, names[i]);
    if (!n) return forward_error(std::move(n.error()));
    v[i] = *n;
  }
  camera_file out;
  const auto kit = root.find("K");
  if (kit != root.end() && !kit->is_null()) {
    auto K = detail::json_matrix<3, 3>(*kit, "K");
    if (!K) return forward_error(std::move(K.error()));
    auto pin = pinhole::from_K(*K, *width, *height);
    if (!pin) return forward_error(std::move(pin.error()));
    const double from_k[4] = {pin->fx, pin->fy, pin->cx, pin->cy};
    for (int i = 0; i < 4; ++i)
      if (v[i] && !(std::abs(*v[i] - from_k[i]) <= 1e-9 * std::max(1.0, std::abs(from_k[i]))))
        return make_error(core_errc::invalid_argument, std::string("'K' disagrees with '") + names[i] + "'");
    out.cam.intrinsics = *pin;
  } else {
    for (int i = 0; i < 4; ++i)
      if (!v[i]) return make_error(core_errc::bad_format, std::string("camera JSON lacks '") + names[i] + "' (or 'K')");
    auto pin = pinhole::create(*v[0], *v[1], *v[2], *v[3], *width, *height);
    if (!pin) return forward_error(std::move(pin.error()));
    out.cam.intrinsics = *pin;
  }

  if (const auto it = root.find("depth_scale"); it != root.end() && !it->is_null()) {
    auto s = detail::json_number(*it, "depth_scale");
    if (!s) return forward_error(std::move(s.error()));
    if (!(std::isfinite(*s) && *s > 0.0 && *s <= std::numeric_limits<float>::max() &&
          static_cast<float>(*s) > 0.0f))
      return make_error(core_errc::invalid_argument, "'depth_scale' must be finite and > 0");
    out.depth_scale = static_cast<float>(*s);
  }
  if (const auto it = root.find("T_world_camera"); it != root.end() && !it->is_null()) {
    auto T = detail::json_matrix<4, 4>(*it, "T_world_camera");
    if (!T) return forward_error(std::move(T.error()));
    auto iso = make_isometry(*T);
    if (!iso) return forward_error(std::move(iso.error()));
    out.cam.T_world_camera = *iso;
    out.has_T_world_camera = true;
  }
  return out;
}

/// @brief Parses camera JSON text (see the file doc).
/// @return the camera; `bad_format` with the byte offset for a syntax error, and the errors
///         of `camera_from_json`.
/// Example: `auto cf = gvla::io::parse_camera_json(R"({"width":640,"height":480,"fx":600,"fy":600,"cx":319.5,"cy":239.5})");`
[[nodiscard]] inline result<camera_file> parse_camera_json(std::string_view text) {
  // A camera is a few dozen values: the bounded reader refuses deep or huge documents
  // before building a DOM (peak memory about 100 bytes x max_values + the text).
  text::json_limits lim;
  lim.max_bytes = static_cast<std::size_t>(max_camera_json_bytes);
  lim.max_depth = 16;
  lim.max_values = 1u << 16;
  auto parsed = text::read_json(text, lim, "camera JSON");
  if (!parsed) return forward_error(std::move(parsed.error()));
  const nlohmann::json& root = *parsed;
  return camera_from_json(root);
}

/// @brief `parse_camera_json` of the file at `path` (`io_error` when it cannot be read).
[[nodiscard]] inline result<camera_file> read_camera_json(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path, max_camera_json_bytes);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(parse_camera_json(std::string_view(reinterpret_cast<const char*>(bytes->data()), bytes->size())), path);
}

/// @brief The camera as a JSON object (the keys of the file doc; doubles printed so that they
/// read back exactly). `T_world_camera` is written when `has_T_world_camera`.
[[nodiscard]] inline nlohmann::json camera_to_json(const camera_file& c) {
  const pinhole& K = c.cam.intrinsics;
  nlohmann::json j{{"width", K.width}, {"height", K.height}, {"fx", K.fx},
                   {"fy", K.fy},       {"cx", K.cx},         {"cy", K.cy}};
  if (c.depth_scale) j["depth_scale"] = static_cast<double>(*c.depth_scale);
  if (c.has_T_world_camera) {
    nlohmann::json rows = nlohmann::json::array();
    const Eigen::Matrix4d& T = c.cam.T_world_camera.matrix();
    for (int r = 0; r < 4; ++r) rows.push_back({T(r, 0), T(r, 1), T(r, 2), T(r, 3)});
    j["T_world_camera"] = rows;
  }
  return j;
}

/// @brief Writes `camera_to_json(c)` (indented) to `path`. @return `io_error` on failure.
[[nodiscard]] inline result<void> write_camera_json(const std::filesystem::path& path, const camera_file& c) {
  return write_file_text(path, camera_to_json(c).dump(2) + "\n");
}

}  // namespace gvla::io
