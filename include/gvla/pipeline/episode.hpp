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
/// Units: metres; poses as documented in trajectory/trajectory.hpp (canonical grasp frame).
///
/// Dataset directory: `episode_000000.json`, `episode_000001.json`, ... and `index.json`
/// (`{"format": "gvla.dataset", "version": 1, "episodes": [{"file", "id", "instruction",
/// "outcome", "waypoints"}]}`), rewritten atomically (temporary file + rename) after each
/// episode, so a crash never leaves a torn index. Several processes may write one directory
/// at once (`dataset_writer`: an `flock` on `index.lock`, names chosen under it). Every
/// document is read through the bounded JSON reader (text/json_reader.hpp).

#include "gvla/core/camera.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/trajectory/trajectory.hpp"

#include "gvla/text/json_reader.hpp"

#include <nlohmann/json.hpp>

#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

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

/// @brief Largest dataset index read: 64 MiB (about 400 000 entries).
inline constexpr std::size_t max_index_bytes = 64u << 20;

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

namespace detail {

/// @brief `demonstration_from_json` without the guard against mistyped fields.
[[nodiscard]] inline result<demonstration> demonstration_from_json_unchecked(const nlohmann::json& j) {
  auto bad = [](std::string m, std::optional<std::size_t> index = {}) {
    return make_error(core_errc::bad_format, std::move(m), std::nullopt, index);
  };
  if (!j.is_object() || j.value("format", "") != "gvla.episode") return bad("not a gvla.episode document");
  if (!j.contains("version") || !j["version"].is_number_integer()) return bad("missing version");
  if (j["version"].get<std::int64_t>() > 1) return bad("episode format version " + j["version"].dump() + " is newer than 1");
  demonstration d;
  if (!j.contains("instruction") || !j["instruction"].is_string()) return bad("missing instruction");
  d.instruction = j["instruction"].get<std::string>();
  d.id = j.value("id", "");
  if (!j.contains("camera") || !j["camera"].is_object()) return bad("missing camera");
  const auto& c = j["camera"];
  for (const char* k : {"width", "height", "fx", "fy", "cx", "cy"})
    if (!c.contains(k) || !c[k].is_number()) return bad(std::string("camera.") + k + " missing or not a number");
  for (const char* k : {"width", "height"})  // checked before the conversion to int (a float cast would overflow)
    if (!c[k].is_number_integer() || c[k].get<std::int64_t>() < 1 || c[k].get<std::int64_t>() > (1 << 15))
      return bad(std::string("camera.") + k + " must be an integer in [1, 32768]");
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

}  // namespace detail

/// @brief Reads an episode document (strict: every required field, finite numbers, unit
/// quaternions to 1e-6, valid intrinsics and camera pose).
/// @return `core_errc::bad_format` with the offending field in the message (and the
/// waypoint or object in `index`); a field of the wrong type (e.g. a number where a string
/// belongs) is `bad_format` too, never an exception.
[[nodiscard]] inline result<demonstration> demonstration_from_json(const nlohmann::json& j) {
  try {
    return detail::demonstration_from_json_unchecked(j);
  } catch (const nlohmann::json::exception& e) {  // j.value(...) of a mistyped field
    std::string what = e.what();
    for (char& ch : what)
      if (static_cast<unsigned char>(ch) < 0x20 || static_cast<unsigned char>(ch) > 0x7E) ch = '?';
    return make_error(core_errc::bad_format, "an episode field has the wrong type: " + what);
  }
}

namespace detail {

/// @brief Reads a whole regular file of at most `limit` bytes (size checked before reading).
[[nodiscard]] inline result<std::string> read_small_file(const std::filesystem::path& path, std::size_t limit) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return make_error(core_errc::io_error, "cannot open " + path.string() + ": " + std::strerror(errno));
  struct closer {
    int fd;
    ~closer() { ::close(fd); }
  } guard{fd};
  struct stat st{};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode))
    return make_error(core_errc::io_error, path.string() + " is not a regular file");
  if (static_cast<std::uint64_t>(st.st_size) > limit)
    return make_error(core_errc::too_large, path.string() + " is larger than " + std::to_string(limit) + " bytes");
  std::string text(static_cast<std::size_t>(st.st_size), '\0');
  std::size_t got = 0;
  while (got < text.size()) {
    const ssize_t n = ::read(fd, text.data() + got, text.size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return make_error(core_errc::io_error, "cannot read " + path.string() + ": " + std::strerror(errno));
    if (n == 0) break;  // shrank while reading: what is there is parsed (and found truncated)
    got += static_cast<std::size_t>(n);
  }
  text.resize(got);
  return text;
}

/// @brief Writes `text` to a new file `path` and fsyncs it. @return `io_error` on failure.
[[nodiscard]] inline result<void> write_synced(const std::filesystem::path& path, const std::string& text) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return make_error(core_errc::io_error, "cannot write " + path.string() + ": " + std::strerror(errno));
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int e = errno;
      ::close(fd);
      return make_error(core_errc::io_error, "writing " + path.string() + " failed: " + std::strerror(e));
    }
    done += static_cast<std::size_t>(n);
  }
  const bool synced = ::fsync(fd) == 0;
  const bool closed = ::close(fd) == 0;
  if (!synced || !closed) return make_error(core_errc::io_error, "writing " + path.string() + " failed");
  return {};
}

/// @brief Limits of an episode document: `max_episode_bytes`, depth 16.
inline text::json_limits episode_json_limits() {
  text::json_limits lim;
  lim.max_bytes = max_episode_bytes;
  lim.max_depth = 16;
  return lim;
}

/// @brief The episodes of a dataset index document, checked (`bad_format` otherwise).
[[nodiscard]] inline result<nlohmann::json> index_entries(std::string_view text, const std::string& where) {
  text::json_limits lim;
  lim.max_bytes = max_index_bytes;
  lim.max_depth = 8;
  auto j = text::read_json(text, lim, where);
  if (!j) return forward_error(std::move(j.error()));
  const auto format = j->is_object() ? j->find("format") : j->end();
  if (format == j->end() || !format->is_string() || format->get_ref<const std::string&>() != "gvla.dataset")
    return make_error(core_errc::bad_format, where + " is not a gvla dataset index");
  auto it = j->find("episodes");
  if (it == j->end() || !it->is_array()) return make_error(core_errc::bad_format, where + " is not a gvla dataset index");
  return std::move(*it);  // moved, not copied: no recursive copy of a read tree
}

/// @brief The number in `episode_NNNNNN.json`, if `name` has that form.
[[nodiscard]] inline std::optional<std::size_t> episode_number(std::string_view name) {
  if (name.size() != 19 || name.substr(0, 8) != "episode_" || name.substr(14) != ".json") return std::nullopt;
  std::size_t v = 0;
  for (char c : name.substr(8, 6)) {
    if (c < '0' || c > '9') return std::nullopt;
    v = v * 10 + static_cast<std::size_t>(c - '0');
  }
  return v;
}

}  // namespace detail

/// @brief Writes an episode document (pretty-printed) to `path`, fsynced.
/// Invalid UTF-8 in strings (an instruction, a label) is written as U+FFFD.
/// @return `core_errc::io_error` when the file cannot be written.
[[nodiscard]] inline result<void> save_demonstration(const std::filesystem::path& path, const demonstration& d) {
  return detail::write_synced(path, to_json(d).dump(1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
}

/// @brief Reads an episode file through the bounded JSON reader.
/// @return `core_errc::io_error`, `too_large` (over `max_episode_bytes`, checked before
/// reading; or nested deeper than 16), `bad_format` (not JSON, truncated, with the byte
/// offset; or a field check of `demonstration_from_json`).
[[nodiscard]] inline result<demonstration> load_demonstration(const std::filesystem::path& path) {
  auto text = detail::read_small_file(path, max_episode_bytes);
  if (!text) return forward_error(std::move(text.error()));
  auto j = text::read_json(*text, detail::episode_json_limits(), path.string());
  if (!j) return forward_error(std::move(j.error()));
  return demonstration_from_json(*j);
}

/// @brief Writes episodes into a dataset directory with an index (see the file doc); safe
/// across threads and processes.
///
/// Several processes may write into one directory at once (N `gvla demo --out ds`):
///  - the episode is written and fsynced to a temporary file of this process
///    (`.episode.<pid>.<n>.tmp`), outside any lock;
///  - then, under an exclusive `flock` on `index.lock` (and this object's mutex), the index
///    is read afresh from disk, the episode gets the first free name
///    `episode_NNNNNN.json` (N = the index size, skipping names that exist), is renamed
///    into place, and the index is rewritten to `.index.<pid>.tmp`, fsynced and renamed
///    over `index.json`; the directory is fsynced;
///  - so the index lists exactly the episodes whose `add` completed (plus, after a kill
///    between the two renames, none of a half-added one: its file is left unlisted, and
///    its name is never reused), each pointing at its own file. `open` removes temporary
///    files of processes that no longer run.
/// POSIX only (open/flock/fsync/rename).
class dataset_writer {
 public:
  /// @brief Creates (or reuses) the directory; an existing index is checked.
  /// @return `core_errc::io_error`, or `bad_format` when an existing index.json is corrupt.
  [[nodiscard]] static result<std::unique_ptr<dataset_writer>> open(const std::filesystem::path& dir) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) return make_error(core_errc::io_error, "cannot create " + dir.string() + ": " + ec.message());
    const int fd = ::open((dir / "index.lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) return make_error(core_errc::io_error, "cannot open " + (dir / "index.lock").string() + ": " + std::strerror(errno));
    auto w = std::unique_ptr<dataset_writer>(new dataset_writer(dir, fd));
    auto locked = w->lock();
    if (!locked) return forward_error(std::move(locked.error()));
    auto n = w->read_index();
    if (!n) {
      w->unlock();
      return forward_error(std::move(n.error()));
    }
    w->count_ = n->size();
    w->remove_stale_temporaries();
    w->unlock();
    return w;
  }

  dataset_writer(const dataset_writer&) = delete;
  dataset_writer& operator=(const dataset_writer&) = delete;
  ~dataset_writer() { ::close(lock_fd_); }

  /// @brief Saves the episode under the next free `episode_NNNNNN.json` and rewrites the index.
  /// @return the file name, or `core_errc::io_error` (or `bad_format` when another writer
  /// left a corrupt index).
  [[nodiscard]] result<std::string> add(demonstration d) {
    std::scoped_lock guard(mutex_);
    const std::string tmp_name = ".episode." + std::to_string(::getpid()) + "." + std::to_string(tmp_seq_++) + ".tmp";
    const auto tmp = dir_ / tmp_name;
    const bool named = !d.id.empty();
    // The id defaults to the file's stem, known only under the lock: write after naming then.
    if (named)
      if (auto ok = save_demonstration(tmp, d); !ok) return forward_error(std::move(ok.error()));
    auto locked = lock();
    if (!locked) return forward_error(std::move(locked.error()));
    struct unlocker {
      dataset_writer* w;
      ~unlocker() { w->unlock(); }
    } release{this};
    auto entries = read_index();
    if (!entries) return forward_error(std::move(entries.error()));
    std::size_t n = entries->size();
    std::string name;
    std::error_code ec;
    for (;; ++n) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "episode_%06zu.json", n % 1000000);
      name = buf;
      if (n >= 1000000) return make_error(core_errc::too_large, "the dataset holds a million episodes");
      if (!std::filesystem::exists(dir_ / name, ec)) break;
    }
    if (!named) {
      d.id = name.substr(0, 14);
      if (auto ok = save_demonstration(tmp, d); !ok) return forward_error(std::move(ok.error()));
    }
    std::filesystem::rename(tmp, dir_ / name, ec);
    if (ec) return make_error(core_errc::io_error, "cannot rename " + tmp.string() + ": " + ec.message());
    entries->push_back({{"file", name},
                        {"id", d.id},
                        {"instruction", d.instruction},
                        {"outcome", std::string(to_string(d.outcome))},
                        {"waypoints", d.waypoints.size()}});
    nlohmann::json index{{"format", "gvla.dataset"}, {"version", 1}};
    index["episodes"] = std::move(*entries);
    const auto itmp = dir_ / (".index." + std::to_string(::getpid()) + ".tmp");
    if (auto ok = detail::write_synced(itmp, index.dump(1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");
        !ok)
      return forward_error(std::move(ok.error()));
    std::filesystem::rename(itmp, dir_ / "index.json", ec);
    if (ec) return make_error(core_errc::io_error, "cannot replace the index: " + ec.message());
    sync_dir();
    count_ = index["episodes"].size();
    return name;
  }

  /// @brief Episodes in the index after this writer's last `open` or `add` (other
  /// processes may have added more since).
  [[nodiscard]] std::size_t size() const {
    std::scoped_lock guard(mutex_);
    return count_;
  }

 private:
  dataset_writer(std::filesystem::path dir, int fd) : dir_(std::move(dir)), lock_fd_(fd) {}

  [[nodiscard]] result<void> lock() {
    while (::flock(lock_fd_, LOCK_EX) != 0)
      if (errno != EINTR) return make_error(core_errc::io_error, std::string("flock index.lock: ") + std::strerror(errno));
    return {};
  }
  void unlock() { ::flock(lock_fd_, LOCK_UN); }

  // The index on disk (empty when there is none). Called under the lock.
  [[nodiscard]] result<nlohmann::json> read_index() const {
    const auto index = dir_ / "index.json";
    std::error_code ec;
    if (!std::filesystem::exists(index, ec)) return nlohmann::json::array();
    auto text = detail::read_small_file(index, max_index_bytes);
    if (!text) return forward_error(std::move(text.error()));
    return detail::index_entries(*text, index.string());
  }

  void sync_dir() const {
    const int fd = ::open(dir_.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd >= 0) {
      ::fsync(fd);
      ::close(fd);
    }
  }

  // Temporary files (".episode.<pid>.<n>.tmp", ".index.<pid>.tmp") of dead processes.
  void remove_stale_temporaries() const {
    std::error_code ec;
    for (std::filesystem::directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string f = it->path().filename().string();
      std::string_view rest;
      if (f.rfind(".episode.", 0) == 0) rest = std::string_view(f).substr(9);
      else if (f.rfind(".index.", 0) == 0) rest = std::string_view(f).substr(7);
      else continue;
      if (f.size() < 4 || f.substr(f.size() - 4) != ".tmp") continue;
      long pid = 0;
      const auto r = std::from_chars(rest.data(), rest.data() + rest.size(), pid);
      if (r.ec != std::errc{} || pid <= 0) continue;
      if (::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) {
        std::error_code rm;
        std::filesystem::remove(it->path(), rm);
      }
    }
  }

  std::filesystem::path dir_;
  int lock_fd_{-1};
  mutable std::mutex mutex_;
  std::size_t count_{0};
  std::size_t tmp_seq_{0};
};

/// @brief Loads every episode listed in a dataset's index.
/// @return the episodes in index order, or the first error (`index` = the entry).
[[nodiscard]] inline result<std::vector<demonstration>> load_dataset(const std::filesystem::path& dir) {
  const auto index = dir / "index.json";
  auto text = detail::read_small_file(index, max_index_bytes);
  if (!text) return forward_error(std::move(text.error()));
  auto entries = detail::index_entries(*text, index.string());
  if (!entries) return forward_error(std::move(entries.error()));
  std::vector<demonstration> out;
  for (std::size_t i = 0; i < entries->size(); ++i) {
    const auto& e = (*entries)[i];
    if (!e.is_object() || !e.contains("file") || !e["file"].is_string())
      return make_error(core_errc::bad_format, "index entry without file", std::nullopt, i);
    const std::string file = e["file"].get<std::string>();
    if (file.empty() || file.find('/') != std::string::npos || file.find("..") != std::string::npos)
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
