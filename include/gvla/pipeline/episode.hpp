// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Demonstration export: one episode as JSON (instruction, camera, the 6-DoF
/// waypoints and gripper states, the objects, the outcome), its loader, and a dataset
/// directory of episodes with an index — the data for behaviour cloning (the paper trains
/// RVT-2 on such demonstrations).
///
/// Episode document (format version 1):
/// ```
/// {"format": "gvla.episode", "version": 1, "id": "...", "instruction": "...",
///  "camera": {"width", "height", "fx", "fy", "cx", "cy", "T_world_camera": [4 rows of 4]},
///  "objects": [{"label", "role", "points_px": [[u, v]...], "points_world": [[x, y, z]...]}],
///  "waypoints": [{"p_world": [x, y, z], "q_world_tcp": [w, x, y, z], "gripper": "open"|"closed",
///                 "kind": "path"|"pre_grasp"|"grasp"|"close"|"open"}],
///  "outcome": "success"|"failure"|"unknown", "outcome_reason": "...", "seed": N?}
/// ```
/// Units: metres; poses as documented in pipeline/trajectory.hpp (canonical grasp frame).
///
/// Dataset directory: `episode_000000.json`, `episode_000001.json`, ... and `index.json`
/// (`{"format": "gvla.dataset", "version": 1, "episodes": [{"file", "id", "instruction",
/// "outcome", "waypoints"}]}`), rewritten atomically (temporary file + rename) after each
/// episode, so a crash never leaves a torn index.

#include "gvla/core/camera.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/trajectory/trajectory.hpp"

#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace gvla {

enum class episode_outcome : std::uint8_t { unknown, success, failure };

[[nodiscard]] constexpr std::string_view to_string(episode_outcome o) noexcept {
  switch (o) {
    case episode_outcome::unknown: return "unknown";
    case episode_outcome::success: return "success";
    case episode_outcome::failure: return "failure";
  }
  return "unknown";
}

/// @brief One demonstration.
struct demonstration {
  std::string id;
  std::string instruction;
  camera cam{};
  std::vector<scene_object> objects;
  std::vector<ee_waypoint> waypoints;
  episode_outcome outcome{episode_outcome::unknown};
  std::string outcome_reason;
  std::optional<std::uint64_t> seed{};
};

/// @brief Largest episode document accepted by the loader, bytes.
inline constexpr std::size_t max_episode_bytes = 64u << 20;

namespace detail {

[[nodiscard]] inline nlohmann::json vec_json(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

[[nodiscard]] inline result<Eigen::Vector3d> vec_from(const nlohmann::json& j, const char* what) {
  if (!j.is_array() || j.size() != 3 || !j[0].is_number() || !j[1].is_number() || !j[2].is_number())
    return make_error(core_errc::bad_format, std::string(what) + " must be an array of 3 numbers");
  Eigen::Vector3d v(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
  if (!v.allFinite()) return make_error(core_errc::bad_format, std::string(what) + " is not finite");
  return v;
}

}  // namespace detail

/// @brief The episode document of a demonstration.
[[nodiscard]] inline nlohmann::json to_json(const demonstration& d) {
  nlohmann::json T = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (int c = 0; c < 4; ++c) row.push_back(d.cam.T_world_camera.matrix()(r, c));
    T.push_back(row);
  }
  const auto& K = d.cam.intrinsics;
  nlohmann::json j{{"format", "gvla.episode"},
                   {"version", 1},
                   {"id", d.id},
                   {"instruction", d.instruction},
                   {"camera",
                    {{"width", K.width}, {"height", K.height}, {"fx", K.fx}, {"fy", K.fy}, {"cx", K.cx}, {"cy", K.cy},
                     {"T_world_camera", T}}},
                   {"outcome", std::string(to_string(d.outcome))},
                   {"outcome_reason", d.outcome_reason}};
  if (d.seed) j["seed"] = *d.seed;
  nlohmann::json objs = nlohmann::json::array();
  for (const auto& o : d.objects) {
    nlohmann::json px = nlohmann::json::array(), pw = nlohmann::json::array();
    for (const auto& p : o.points_px) px.push_back({p.x(), p.y()});
    for (const auto& p : o.points_world) pw.push_back(detail::vec_json(p));
    objs.push_back({{"label", o.label}, {"role", std::string(to_string(o.role))}, {"points_px", px}, {"points_world", pw}});
  }
  j["objects"] = std::move(objs);
  nlohmann::json wps = nlohmann::json::array();
  for (const auto& w : d.waypoints) {
    const auto& q = w.q_world_tcp;
    wps.push_back({{"p_world", detail::vec_json(w.p_world)},
                   {"q_world_tcp", {q.w(), q.x(), q.y(), q.z()}},
                   {"gripper", w.gripper_closed ? "closed" : "open"},
                   {"kind", std::string(to_string(w.kind))}});
  }
  j["waypoints"] = std::move(wps);
  return j;
}

/// @brief Reads an episode document (strict: every required field, finite numbers, unit
/// quaternions to 1e-6, valid intrinsics and camera pose).
/// @return `core_errc::bad_format` with the offending field in the message (and the
/// waypoint or object in `index`).
[[nodiscard]] inline result<demonstration> demonstration_from_json(const nlohmann::json& j) {
  auto bad = [](std::string m, std::optional<std::size_t> index = {}) {
    return make_error(core_errc::bad_format, std::move(m), std::nullopt, index);
  };
  if (!j.is_object() || j.value("format", "") != "gvla.episode") return bad("not a gvla.episode document");
  if (!j.contains("version") || !j["version"].is_number_integer()) return bad("missing version");
  if (j["version"].get<int>() > 1) return bad("episode format version " + j["version"].dump() + " is newer than 1");
  demonstration d;
  if (!j.contains("instruction") || !j["instruction"].is_string()) return bad("missing instruction");
  d.instruction = j["instruction"].get<std::string>();
  d.id = j.value("id", "");
  if (!j.contains("camera") || !j["camera"].is_object()) return bad("missing camera");
  const auto& c = j["camera"];
  for (const char* k : {"width", "height", "fx", "fy", "cx", "cy"})
    if (!c.contains(k) || !c[k].is_number()) return bad(std::string("camera.") + k + " missing or not a number");
  auto K = pinhole::create(c["fx"].get<double>(), c["fy"].get<double>(), c["cx"].get<double>(), c["cy"].get<double>(),
                           c["width"].get<int>(), c["height"].get<int>());
  if (!K) return bad("camera: " + K.error().message);
  d.cam.intrinsics = *K;
  if (!c.contains("T_world_camera") || !c["T_world_camera"].is_array() || c["T_world_camera"].size() != 4)
    return bad("camera.T_world_camera must be 4 rows");
  Eigen::Matrix4d T;
  for (int r = 0; r < 4; ++r) {
    const auto& row = c["T_world_camera"][static_cast<std::size_t>(r)];
    if (!row.is_array() || row.size() != 4) return bad("camera.T_world_camera must be 4 x 4");
    for (int k = 0; k < 4; ++k) {
      if (!row[static_cast<std::size_t>(k)].is_number()) return bad("camera.T_world_camera has a non-number");
      T(r, k) = row[static_cast<std::size_t>(k)].get<double>();
    }
  }
  auto iso = make_isometry(T);
  if (!iso) return bad("camera.T_world_camera: " + iso.error().message);
  d.cam.T_world_camera = *iso;
  const std::string outcome = j.value("outcome", "unknown");
  if (outcome == "success")
    d.outcome = episode_outcome::success;
  else if (outcome == "failure")
    d.outcome = episode_outcome::failure;
  else if (outcome == "unknown")
    d.outcome = episode_outcome::unknown;
  else
    return bad("outcome must be success, failure or unknown");
  d.outcome_reason = j.value("outcome_reason", "");
  if (j.contains("seed") && j["seed"].is_number_unsigned()) d.seed = j["seed"].get<std::uint64_t>();
  if (!j.contains("objects") || !j["objects"].is_array()) return bad("missing objects");
  for (std::size_t i = 0; i < j["objects"].size(); ++i) {
    const auto& o = j["objects"][i];
    if (!o.is_object() || !o.contains("label") || !o["label"].is_string()) return bad("object without label", i);
    scene_object so;
    so.label = o["label"].get<std::string>();
    const std::string role = o.value("role", "other");
    so.role = role == "target" ? object_role::target : role == "obstacle" ? object_role::obstacle : object_role::other;
    if (o.contains("points_px") && o["points_px"].is_array())
      for (const auto& p : o["points_px"]) {
        if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number()) return bad("object point_px is not [u, v]", i);
        so.points_px.emplace_back(p[0].get<double>(), p[1].get<double>());
      }
    if (o.contains("points_world") && o["points_world"].is_array())
      for (const auto& p : o["points_world"]) {
        auto v = detail::vec_from(p, "object points_world entry");
        if (!v) return bad(v.error().message, i);
        so.points_world.push_back(*v);
      }
    d.objects.push_back(std::move(so));
  }
  if (!j.contains("waypoints") || !j["waypoints"].is_array()) return bad("missing waypoints");
  for (std::size_t i = 0; i < j["waypoints"].size(); ++i) {
    const auto& w = j["waypoints"][i];
    if (!w.is_object()) return bad("waypoint is not an object", i);
    ee_waypoint e;
    auto p = detail::vec_from(w.contains("p_world") ? w["p_world"] : nlohmann::json(), "waypoint p_world");
    if (!p) return bad(p.error().message, i);
    e.p_world = *p;
    if (!w.contains("q_world_tcp") || !w["q_world_tcp"].is_array() || w["q_world_tcp"].size() != 4)
      return bad("waypoint q_world_tcp must be [w, x, y, z]", i);
    for (std::size_t k = 0; k < 4; ++k)
      if (!w["q_world_tcp"][k].is_number()) return bad("waypoint q_world_tcp has a non-number", i);
    e.q_world_tcp = Eigen::Quaterniond(w["q_world_tcp"][0].get<double>(), w["q_world_tcp"][1].get<double>(),
                                       w["q_world_tcp"][2].get<double>(), w["q_world_tcp"][3].get<double>());
    if (!e.q_world_tcp.coeffs().allFinite() || std::abs(e.q_world_tcp.norm() - 1.0) > 1e-6)
      return bad("waypoint q_world_tcp is not a unit quaternion", i);
    e.q_world_tcp.normalize();
    const std::string g = w.value("gripper", "");
    if (g != "open" && g != "closed") return bad("waypoint gripper must be open or closed", i);
    e.gripper_closed = g == "closed";
    const std::string k = w.value("kind", "path");
    if (k == "path") e.kind = waypoint_kind::path;
    else if (k == "pre_grasp") e.kind = waypoint_kind::pre_grasp;
    else if (k == "grasp") e.kind = waypoint_kind::grasp;
    else if (k == "close") e.kind = waypoint_kind::close;
    else if (k == "open") e.kind = waypoint_kind::open;
    else return bad("waypoint kind '" + k + "' is unknown", i);
    d.waypoints.push_back(e);
  }
  return d;
}

/// @brief Writes an episode document (pretty-printed) to `path`.
/// @return `core_errc::io_error` when the file cannot be written.
[[nodiscard]] inline result<void> save_demonstration(const std::filesystem::path& path, const demonstration& d) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return make_error(core_errc::io_error, "cannot write " + path.string());
  out << to_json(d).dump(1) << '\n';
  out.flush();
  if (!out) return make_error(core_errc::io_error, "writing " + path.string() + " failed");
  return {};
}

/// @brief Reads an episode file.
/// @return `core_errc::io_error`, `too_large` (over `max_episode_bytes`), `bad_format` (not JSON,
/// truncated, or a field check of `demonstration_from_json`).
[[nodiscard]] inline result<demonstration> load_demonstration(const std::filesystem::path& path) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) return make_error(core_errc::io_error, "cannot read " + path.string() + ": " + ec.message());
  if (size > max_episode_bytes) return make_error(core_errc::too_large, path.string() + " is larger than the episode limit");
  std::ifstream in(path, std::ios::binary);
  if (!in) return make_error(core_errc::io_error, "cannot open " + path.string());
  std::stringstream ss;
  ss << in.rdbuf();
  const auto j = nlohmann::json::parse(ss.str(), nullptr, false);
  if (j.is_discarded()) return make_error(core_errc::bad_format, path.string() + " is not JSON (truncated?)");
  return demonstration_from_json(j);
}

/// @brief Writes episodes into a dataset directory with an index (see the file doc).
/// Thread-safe: `add` may be called from several threads.
class dataset_writer {
 public:
  /// @brief Creates (or reuses) the directory; an existing index is read and extended.
  /// @return `core_errc::io_error`, or `bad_format` when an existing index.json is corrupt.
  [[nodiscard]] static result<std::unique_ptr<dataset_writer>> open(const std::filesystem::path& dir) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) return make_error(core_errc::io_error, "cannot create " + dir.string() + ": " + ec.message());
    auto w = std::unique_ptr<dataset_writer>(new dataset_writer(dir));
    const auto index = dir / "index.json";
    if (std::filesystem::exists(index)) {
      std::ifstream in(index, std::ios::binary);
      std::stringstream ss;
      ss << in.rdbuf();
      auto j = nlohmann::json::parse(ss.str(), nullptr, false);
      if (j.is_discarded() || !j.is_object() || !j.contains("episodes") || !j["episodes"].is_array())
        return make_error(core_errc::bad_format, index.string() + " is not a gvla dataset index");
      w->entries_ = j["episodes"];
    }
    return w;
  }

  /// @brief Saves the episode as the next `episode_NNNNNN.json` and rewrites the index.
  /// @return the file name, or `core_errc::io_error`.
  [[nodiscard]] result<std::string> add(demonstration d) {
    std::scoped_lock lock(mutex_);
    char name[64];
    std::snprintf(name, sizeof name, "episode_%06zu.json", entries_.size());
    if (d.id.empty()) d.id = std::string(name, 14);
    if (auto ok = save_demonstration(dir_ / name, d); !ok) return forward_error(std::move(ok.error()));
    entries_.push_back({{"file", name},
                        {"id", d.id},
                        {"instruction", d.instruction},
                        {"outcome", std::string(to_string(d.outcome))},
                        {"waypoints", d.waypoints.size()}});
    const nlohmann::json index{{"format", "gvla.dataset"}, {"version", 1}, {"episodes", entries_}};
    const auto tmp = dir_ / "index.json.tmp";
    {
      std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
      if (!out) return make_error(core_errc::io_error, "cannot write " + tmp.string());
      out << index.dump(1) << '\n';
      if (!out.flush()) return make_error(core_errc::io_error, "writing " + tmp.string() + " failed");
    }
    std::error_code ec;
    std::filesystem::rename(tmp, dir_ / "index.json", ec);
    if (ec) return make_error(core_errc::io_error, "cannot replace the index: " + ec.message());
    return std::string(name);
  }

  [[nodiscard]] std::size_t size() const {
    std::scoped_lock lock(mutex_);
    return entries_.size();
  }

 private:
  explicit dataset_writer(std::filesystem::path dir) : dir_(std::move(dir)), entries_(nlohmann::json::array()) {}
  std::filesystem::path dir_;
  mutable std::mutex mutex_;
  nlohmann::json entries_;
};

/// @brief Loads every episode listed in a dataset's index.
/// @return the episodes in index order, or the first error (`index` = the entry).
[[nodiscard]] inline result<std::vector<demonstration>> load_dataset(const std::filesystem::path& dir) {
  const auto index = dir / "index.json";
  std::ifstream in(index, std::ios::binary);
  if (!in) return make_error(core_errc::io_error, "cannot open " + index.string());
  std::stringstream ss;
  ss << in.rdbuf();
  const auto j = nlohmann::json::parse(ss.str(), nullptr, false);
  if (j.is_discarded() || !j.is_object() || j.value("format", "") != "gvla.dataset" || !j.contains("episodes") ||
      !j["episodes"].is_array())
    return make_error(core_errc::bad_format, index.string() + " is not a gvla dataset index");
  std::vector<demonstration> out;
  for (std::size_t i = 0; i < j["episodes"].size(); ++i) {
    const auto& e = j["episodes"][i];
    if (!e.is_object() || !e.contains("file") || !e["file"].is_string())
      return make_error(core_errc::bad_format, "index entry without file", std::nullopt, i);
    const std::string file = e["file"].get<std::string>();
    if (file.find('/') != std::string::npos || file.find("..") != std::string::npos)
      return make_error(core_errc::bad_format, "index entry names a file outside the dataset", std::nullopt, i);
    auto d = load_demonstration(dir / file);
    if (!d) {
      error err = std::move(d.error());
      err.index = i;
      return forward_error(std::move(err));
    }
    out.push_back(std::move(*d));
  }
  return out;
}

}  // namespace gvla
