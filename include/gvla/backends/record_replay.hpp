// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Record / replay for backends: record what a model was asked and what it
/// answered to a JSON Lines "tape", then replay the tape later without the model
/// (deterministic tests, offline debugging, sharing a failing case).
///
/// Wrappers: `recording_llm<L>` / `replaying_llm` (`llm_backend`),
/// `recording_segmenter<S>` / `replaying_segmenter` (`segmenter`),
/// `recording_proposer<P>` / `replaying_proposer` (`grasp_proposer`),
/// `recording_locator<L>` / `replaying_locator` (`object_locator`: a VLM's labelled points,
/// with its raw texts and parser warnings), `recording_predictor<P>` / `replaying_predictor`
/// (`mask_predictor`). Each recording
/// wrapper models its concept and forwards to the wrapped backend; each replaying one
/// models it too and needs no model.
///
/// Tape format: one JSON object per line, `{"v": 1, "kind": "llm" | "segmenter" |
/// "proposer" | "locator" | "predictor", "key": "<16 hex digits>", "request": {...}, "response": {...}}` or
/// `... "error": {"category", "value", "message"}` for a recorded failure (errors replay
/// as errors). The key is a 64-bit FNV-1a hash of the request (for the segmenter and the
/// locator, of the query and the image's pixels; for the predictor, of the image, the depth
/// and the prompt; for the proposer, of every cloud, point and the camera),
/// so replay matches requests by content. The n-th identical request replays the n-th
/// recording of it; a request that was never recorded (or asked more often than
/// recorded) is `backend_errc::not_recorded`.
///
/// A recorded error keeps its category when it is one of gvla's; others replay as
/// `backend_errc::internal` with the original text in the message.
///
/// Thread-safety: a tape is shared through `std::shared_ptr` and locks internally, so
/// the wrappers are as thread-safe as the wrapped backend. Recording appends one line per
/// call and flushes it (a crash loses at most the call in flight).

#include "gvla/grasp/concepts.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/perception/mask_predictor.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/text/answer.hpp"
#include "gvla/text/json_reader.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

namespace detail {

struct fnv1a {
  std::uint64_t h{1469598103934665603ull};
  void bytes(const void* p, std::size_t n) noexcept {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) {
      h ^= b[i];
      h *= 1099511628211ull;
    }
  }
  void text(std::string_view s) noexcept {
    bytes(s.data(), s.size());
    const unsigned char sep = 0xFF;
    bytes(&sep, 1);
  }
  template <class T>
  void pod(const T& v) noexcept {
    bytes(&v, sizeof(T));
  }
  [[nodiscard]] std::string hex() const {
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
    return buf;
  }
};

[[nodiscard]] inline const std::error_category* known_category(std::string_view name);

}  // namespace detail

/// @brief The largest tape `tape::load` reads, bytes (1 GiB).
inline constexpr std::uint64_t max_tape_bytes = std::uint64_t{1} << 30;

/// @brief A record/replay tape (see the file doc). Create with `tape::record_to` or
/// `tape::load`; share with `std::shared_ptr`.
class tape {
 public:
  /// @brief A tape that appends to `path` (created or truncated).
  /// @return `core_errc::io_error` when the file cannot be opened.
  [[nodiscard]] static result<std::shared_ptr<tape>> record_to(const std::string& path) {
    auto t = std::shared_ptr<tape>(new tape());
    t->out_.open(path, std::ios::binary | std::ios::trunc);
    if (!t->out_) return make_error(core_errc::io_error, "cannot open tape '" + path + "' for writing");
    return t;
  }

  /// @brief A tape in memory only (recording without a file; replay from the same object).
  [[nodiscard]] static std::shared_ptr<tape> in_memory() { return std::shared_ptr<tape>(new tape()); }

  /// @brief Loads a recorded tape for replay (at most `max_tape_bytes`, checked before reading).
  /// @return `core_errc::io_error` (cannot open or read, not a regular file), `too_large`,
  /// or `from_text`'s errors.
  [[nodiscard]] static result<std::shared_ptr<tape>> load(const std::string& path) {
    std::error_code ec;
    const auto status = std::filesystem::status(path, ec);
    if (ec || !std::filesystem::is_regular_file(status)) return make_error(core_errc::io_error, "cannot open tape '" + path + "'");
    const auto size = std::filesystem::file_size(path, ec);
    if (ec) return make_error(core_errc::io_error, "cannot read the size of tape '" + path + "'");
    if (size > max_tape_bytes)
      return make_error(core_errc::too_large, "tape '" + path + "' is larger than " + std::to_string(max_tape_bytes) + " bytes");
    std::ifstream in(path, std::ios::binary);
    if (!in) return make_error(core_errc::io_error, "cannot open tape '" + path + "'");
    std::string text(static_cast<std::size_t>(size), '\0');
    in.read(text.data(), static_cast<std::streamsize>(text.size()));
    text.resize(static_cast<std::size_t>(in.gcount()));  // a file that shrank: what is there is read
    return from_text(text);
  }

  /// @brief A tape from its text (JSON Lines). Each line is read with the bounded JSON
  /// reader and must be a record (`kind` and `key` strings, a `response` or an `error`);
  /// a torn last line (a crash mid-write: cut before its newline) is skipped.
  /// @return `core_errc::bad_format` with the line number in `index` (a line that is not
  /// JSON, with the reader's message and the offset in the line, e.g. a member name twice;
  /// a line that is not a record; a newer format version).
  [[nodiscard]] static result<std::shared_ptr<tape>> from_text(std::string_view text) {
    auto t = std::shared_ptr<tape>(new tape());
    std::size_t n = 0;
    while (!text.empty()) {
      const auto eol = text.find('\n');
      const std::string_view line = text.substr(0, eol);
      text.remove_prefix(eol == std::string_view::npos ? text.size() : eol + 1);
      ++n;
      if (line.empty()) continue;
      // A torn line (a crash mid-write) is the last one, cut before its newline: skipped.
      // A line with its newline was written whole, so a fault in it is an error.
      const bool torn = eol == std::string_view::npos;
      auto parsed = text::read_json(line, {}, "tape line");  // bounded: depth, size, values
      if (!parsed) {
        if (torn) break;
        return make_error(core_errc::bad_format, "tape line " + std::to_string(n) + ": " + parsed.error().message,
                          parsed.error().offset, n);
      }
      nlohmann::json j = std::move(*parsed);
      if (!j.is_object() || !j.contains("kind") || !j.contains("key") || !j["kind"].is_string() ||
          !j["key"].is_string() || (!j.contains("response") && !j.contains("error"))) {
        if (torn) break;
        return make_error(core_errc::bad_format,
                          "tape line " + std::to_string(n) + " is not a record (string \"kind\" and \"key\", and a \"response\" or an \"error\")",
                          std::nullopt, n);
      }
      if (j.contains("v") && (!j["v"].is_number_integer() || j["v"].get<std::int64_t>() > 1))
        return make_error(core_errc::bad_format, "tape line " + std::to_string(n) + " has a newer format version",
                          std::nullopt, n);
      t->records_[{j["kind"].get<std::string>(), j["key"].get<std::string>()}].push_back(std::move(j));
    }
    return t;
  }

  /// @brief Every recorded (kind, key) with its number of records, in order (for tools).
  [[nodiscard]] std::vector<std::pair<std::pair<std::string, std::string>, std::size_t>> keys() const {
    std::scoped_lock lock(mutex_);
    std::vector<std::pair<std::pair<std::string, std::string>, std::size_t>> out;
    for (const auto& [k, v] : records_) out.emplace_back(k, v.size());
    return out;
  }

  /// @brief Appends a record (recording tapes) and keeps it for replay from this object.
  void append(std::string_view kind, const std::string& key, nlohmann::json request, const result<nlohmann::json>& response) {
    nlohmann::json j{{"v", 1}, {"kind", std::string(kind)}, {"key", key}, {"request", std::move(request)}};
    if (response)
      j["response"] = *response;
    else
      j["error"] = {{"category", response.error().code.category().name()},
                    {"value", response.error().code.value()},
                    {"message", response.error().message}};
    std::scoped_lock lock(mutex_);
    if (out_.is_open()) {
      out_ << j.dump() << '\n';
      out_.flush();
    }
    records_[{std::string(kind), key}].push_back(std::move(j));
  }

  /// @brief The next recorded answer for (kind, key): the response, its recorded error, or
  /// `backend_errc::not_recorded`.
  [[nodiscard]] result<nlohmann::json> next(std::string_view kind, const std::string& key) {
    std::scoped_lock lock(mutex_);
    const std::pair<std::string, std::string> k{std::string(kind), key};
    auto it = records_.find(k);
    std::size_t& used = used_[k];
    if (it == records_.end() || used >= it->second.size())
      return make_error(backend_errc::not_recorded,
                        std::string(kind) + " request " + key + (it == records_.end() ? " was never recorded" : " was asked more often than recorded"));
    const nlohmann::json& j = it->second[used++];
    if (j.contains("response")) return j["response"];
    const auto e = j.find("error");  // `load` checked that a record has one of the two
    if (e == j.end() || !e->is_object() || !e->contains("category") || !(*e)["category"].is_string() ||
        !e->contains("value") || !(*e)["value"].is_number_integer() ||
        (e->contains("message") && !(*e)["message"].is_string()))
      return make_error(backend_errc::bad_response, std::string(kind) + " record " + key +
                                                        ": its error is not {category, value, message}");
    const std::string cat = (*e)["category"].get<std::string>();
    const std::int64_t v = (*e)["value"].get<std::int64_t>();
    const int value = v < 0 || v > 255 ? 0 : static_cast<int>(v);
    std::string msg = e->contains("message") ? (*e)["message"].get<std::string>() : std::string();
    if (msg.empty()) msg = "recorded " + cat + " error " + std::to_string(v) + " (no message)";
    if (const std::error_category* c = detail::known_category(cat); c != nullptr && value != 0)
      return tl::unexpected<error>(error{std::error_code(value, *c), msg});
    return make_error(backend_errc::internal, "recorded " + cat + " error " + std::to_string(v) + ": " + msg);
  }

  /// @brief Number of records (all kinds).
  [[nodiscard]] std::size_t size() const {
    std::scoped_lock lock(mutex_);
    std::size_t n = 0;
    for (const auto& [k, v] : records_) n += v.size();
    return n;
  }

 private:
  tape() = default;
  mutable std::mutex mutex_;
  std::ofstream out_;
  std::map<std::pair<std::string, std::string>, std::vector<nlohmann::json>> records_;
  std::map<std::pair<std::string, std::string>, std::size_t> used_;
};

// ---------------------------------------------------------------------------------
// Codecs
// ---------------------------------------------------------------------------------
namespace detail {

/// Runs a decoder of a recorded response; a field of the wrong type (nlohmann's `value` or
/// `get` throwing) is `backend_errc::bad_response`, not an exception out of a replay.
template <class F>
[[nodiscard]] auto guarded_decode(const char* what, F&& decode) -> decltype(decode()) {
  try {
    return decode();
  } catch (const nlohmann::json::exception& e) {
    return make_error(backend_errc::bad_response, std::string("recorded ") + what + " has a field of the wrong type: " + e.what());
  }
}

[[nodiscard]] inline nlohmann::json to_json(const completion& c) {
  return {{"text", c.text},
          {"reasoning", c.reasoning},
          {"finish", std::string(to_string(c.finish))},
          {"prompt_tokens", c.usage.prompt_tokens},
          {"completion_tokens", c.usage.completion_tokens}};
}

[[nodiscard]] inline result<completion> completion_from_json(const nlohmann::json& j) {
  return guarded_decode("completion", [&]() -> result<completion> {
    if (!j.is_object() || !j.contains("text") || !j["text"].is_string())
      return make_error(backend_errc::bad_response, "recorded completion has no text");
    completion c;
    c.text = j["text"].get<std::string>();
    c.reasoning = j.value("reasoning", "");
    const std::string f = j.value("finish", "stop");
    c.finish = f == "length" ? finish_reason::length : f == "filter" ? finish_reason::filter : f == "other" ? finish_reason::other : finish_reason::stop;
    // Integers only: value() would convert a float such as 1e30 to int64 (undefined).
    for (const auto& [name, to] : {std::pair{"prompt_tokens", &c.usage.prompt_tokens},
                                   std::pair{"completion_tokens", &c.usage.completion_tokens}}) {
      const auto it = j.find(name);
      if (it == j.end()) continue;
      if (!it->is_number_integer())
        return make_error(backend_errc::bad_response, std::string("recorded completion: ") + name + " is not an integer");
      *to = it->get<std::int64_t>();
    }
    return c;
  });
}

[[nodiscard]] inline nlohmann::json llm_request(std::span<const chat_message> msgs, const completion_options& opt) {
  nlohmann::json m = nlohmann::json::array();
  for (const auto& x : msgs) m.push_back({{"role", std::string(to_string(x.role))}, {"content", x.content}});
  nlohmann::json j{{"messages", std::move(m)}};
  if (opt.temperature) j["temperature"] = *opt.temperature;
  if (opt.max_tokens) j["max_tokens"] = *opt.max_tokens;
  if (opt.seed) j["seed"] = *opt.seed;
  if (!opt.stop.empty()) j["stop"] = opt.stop;
  if (opt.constraint.type != output_constraint::kind::none)
    j["constraint"] = {{"kind", opt.constraint.type == output_constraint::kind::gbnf ? "gbnf" : "json_schema"},
                       {"text", opt.constraint.text}};
  return j;
}

/// @brief Run-length code of a binary mask: [width, height, first value (0/1), runs...].
[[nodiscard]] inline nlohmann::json encode_mask(const image<std::uint8_t>& m) {
  nlohmann::json runs = nlohmann::json::array();
  runs.push_back(m.width());
  runs.push_back(m.height());
  const auto& px = m.storage();
  const int first = px.empty() ? 0 : (px[0] != 0);
  runs.push_back(first);
  std::size_t run = 0;
  int cur = first;
  for (const std::uint8_t v : px) {
    const int b = v != 0;
    if (b == cur) {
      ++run;
    } else {
      runs.push_back(run);
      run = 1;
      cur = b;
    }
  }
  runs.push_back(run);
  return runs;
}

[[nodiscard]] inline result<image<std::uint8_t>> decode_mask(const nlohmann::json& j) {
  if (!j.is_array() || j.size() < 4 || !j[0].is_number_integer() || !j[1].is_number_integer() || !j[2].is_number_integer())
    return make_error(backend_errc::bad_response, "recorded mask is not a run-length code");
  const auto w = j[0].get<std::int64_t>(), h = j[1].get<std::int64_t>();
  if (w < 0 || h < 0 || w > max_image_side || h > max_image_side)
    return make_error(backend_errc::bad_response, "recorded mask has an impossible size");
  image<std::uint8_t> m(static_cast<int>(w), static_cast<int>(h), 0);
  std::size_t pos = 0;
  int cur = j[2].get<int>() != 0;
  for (std::size_t i = 3; i < j.size(); ++i) {
    if (!j[i].is_number_unsigned() && !j[i].is_number_integer())
      return make_error(backend_errc::bad_response, "recorded mask run is not a number");
    const auto run = j[i].get<std::uint64_t>();
    if (run > m.storage().size() - pos) return make_error(backend_errc::bad_response, "recorded mask runs overflow the mask");
    std::fill_n(m.storage().begin() + static_cast<std::ptrdiff_t>(pos), run, static_cast<std::uint8_t>(cur));
    pos += run;
    cur ^= 1;
  }
  if (pos != m.storage().size()) return make_error(backend_errc::bad_response, "recorded mask runs do not cover the mask");
  return m;
}

[[nodiscard]] inline object_role role_from_string(std::string_view role) noexcept {
  return role == "target" ? object_role::target : role == "obstacle" ? object_role::obstacle : object_role::other;
}

[[nodiscard]] inline nlohmann::json to_json(const std::vector<object_mask>& segs) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& s : segs)
    a.push_back({{"label", s.label}, {"role", std::string(to_string(s.role))}, {"score", s.score}, {"mask", encode_mask(s.mask)}});
  return a;
}

[[nodiscard]] inline result<std::vector<object_mask>> segments_from_json(const nlohmann::json& j) {
  return guarded_decode("segments", [&]() -> result<std::vector<object_mask>> {
    if (!j.is_array()) return make_error(backend_errc::bad_response, "recorded segments are not an array");
    std::vector<object_mask> out;
    for (const auto& x : j) {
      if (!x.is_object()) return make_error(backend_errc::bad_response, "recorded segment is not an object");
      object_mask s;
      s.label = x.value("label", "");
      s.role = role_from_string(x.value("role", "other"));
      s.score = x.value("score", 1.0);
      auto m = decode_mask(x.contains("mask") ? x["mask"] : nlohmann::json());
      if (!m) return forward_error(std::move(m.error()));
      s.mask = std::move(*m);
      out.push_back(std::move(s));
    }
    return out;
  });
}

[[nodiscard]] inline nlohmann::json to_json(const std::vector<grasp_candidate>& cs) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& c : cs) {
    nlohmann::json m = nlohmann::json::array();
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 4; ++k) m.push_back(c.T_world_grasp.matrix()(r, k));
    nlohmann::json x{{"T_world_grasp", m}, {"width_m", c.width_m}, {"score", c.score}, {"depth_m", c.depth_m}};
    if (c.contact_world) x["contact_world"] = {c.contact_world->x(), c.contact_world->y(), c.contact_world->z()};
    a.push_back(std::move(x));
  }
  return a;
}

[[nodiscard]] inline result<std::vector<grasp_candidate>> candidates_from_json(const nlohmann::json& j) {
  return guarded_decode("candidates", [&]() -> result<std::vector<grasp_candidate>> {
    if (!j.is_array()) return make_error(backend_errc::bad_response, "recorded candidates are not an array");
    std::vector<grasp_candidate> out;
    for (const auto& x : j) {
      if (!x.is_object() || !x.contains("T_world_grasp") || !x["T_world_grasp"].is_array() || x["T_world_grasp"].size() != 16)
        return make_error(backend_errc::bad_response, "recorded candidate has no 4x4 pose");
      grasp_candidate c;
      for (int r = 0; r < 4; ++r)
        for (int k = 0; k < 4; ++k) c.T_world_grasp.matrix()(r, k) = x["T_world_grasp"][static_cast<std::size_t>(r * 4 + k)].get<double>();
      c.width_m = x.value("width_m", 0.0);
      c.score = x.value("score", 0.0);
      c.depth_m = x.value("depth_m", 0.0);
      if (x.contains("contact_world") && x["contact_world"].is_array() && x["contact_world"].size() == 3)
        c.contact_world = Eigen::Vector3d(x["contact_world"][0].get<double>(), x["contact_world"][1].get<double>(),
                                          x["contact_world"][2].get<double>());
      out.push_back(c);
    }
    return out;
  });
}

[[nodiscard]] inline std::string image_key(image_view<rgb8> rgb, std::string_view query) {
  fnv1a h;
  h.text(query);
  h.pod(rgb.width());
  h.pod(rgb.height());
  for (int y = 0; y < rgb.height(); ++y) h.bytes(rgb.row(y), static_cast<std::size_t>(rgb.width()) * sizeof(rgb8));
  return h.hex();
}

[[nodiscard]] inline std::string query_key(const grasp_query& q) {
  fnv1a h;
  auto cloud = [&](std::span<const Eigen::Vector3f> c) {
    h.pod(c.size());
    if (!c.empty()) h.bytes(c.data(), c.size() * sizeof(Eigen::Vector3f));
  };
  cloud(q.object_cloud_world);
  cloud(q.scene_cloud_world);
  h.pod(q.object_points_world.size());
  for (const auto& p : q.object_points_world) h.bytes(p.data(), 3 * sizeof(double));
  h.bytes(q.object_centre_world.data(), 3 * sizeof(double));
  h.bytes(q.cam.T_world_camera.matrix().data(), 16 * sizeof(double));
  const auto& K = q.cam.intrinsics;
  for (const double v : {K.fx, K.fy, K.cx, K.cy}) h.pod(v);
  h.pod(K.width);
  h.pod(K.height);
  return h.hex();
}

[[nodiscard]] inline nlohmann::json to_json(const location_answer& a) {
  nlohmann::json objs = nlohmann::json::array();
  for (const auto& o : a.objects) {
    nlohmann::json pts = nlohmann::json::array();
    nlohmann::json neg = nlohmann::json::array();
    for (const auto& p : o.points_n) pts.push_back({p.x(), p.y()});
    for (const auto& p : o.negatives_n) neg.push_back({p.x(), p.y()});
    objs.push_back({{"label", o.label},
                    {"role", std::string(to_string(o.role))},
                    {"points_n", std::move(pts)},
                    {"negatives_n", std::move(neg)}});
  }
  nlohmann::json warns = nlohmann::json::array();
  for (const auto& w : a.warnings)
    warns.push_back({{"kind", static_cast<int>(w.kind)}, {"offset", w.offset}, {"message", w.message}});
  return {{"objects", std::move(objs)}, {"warnings", std::move(warns)}, {"texts", a.texts}};
}

[[nodiscard]] inline result<location_answer> location_from_json(const nlohmann::json& j) {
  const auto bad = [](std::string what) { return make_error(backend_errc::bad_response, "recorded location answer: " + what); };
  if (!j.is_object() || !j.contains("objects") || !j["objects"].is_array()) return bad("no objects array");
  location_answer a;
  for (const auto& o : j["objects"]) {
    if (!o.is_object() || !o.contains("label") || !o["label"].is_string() || !o.contains("points_n") ||
        !o["points_n"].is_array())
      return bad("an object without label or points_n");
    located_object lo;
    lo.label = o["label"].get<std::string>();
    lo.role = role_from_string(o.contains("role") && o["role"].is_string() ? o["role"].get<std::string>() : "other");
    const auto points = [&](const nlohmann::json& arr, std::vector<Eigen::Vector2d>& to) {
      for (const auto& p : arr) {
        if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number()) return false;
        to.emplace_back(p[0].get<double>(), p[1].get<double>());
      }
      return true;
    };
    if (!points(o["points_n"], lo.points_n)) return bad("a point is not [x, y]");
    if (o.contains("negatives_n") && (!o["negatives_n"].is_array() || !points(o["negatives_n"], lo.negatives_n)))
      return bad("a negative point is not [x, y]");
    a.objects.push_back(std::move(lo));
  }
  if (j.contains("warnings") && j["warnings"].is_array())
    for (const auto& w : j["warnings"]) {
      if (!w.is_object() || !w.contains("kind") || !w["kind"].is_number_unsigned() ||
          w["kind"].get<std::uint64_t>() > static_cast<std::uint64_t>(warning_kind::unknown_key))
        return bad("a warning without a known kind");
      const auto off = w.contains("offset") && w["offset"].is_number_unsigned() ? w["offset"].get<std::size_t>() : 0;
      const std::string msg = w.contains("message") && w["message"].is_string() ? w["message"].get<std::string>() : "";
      a.warnings.push_back(parse_warning{static_cast<warning_kind>(w["kind"].get<std::uint64_t>()), off, msg});
    }
  if (j.contains("texts") && j["texts"].is_array())
    for (const auto& t : j["texts"]) {
      if (!t.is_string()) return bad("a text is not a string");
      a.texts.push_back(t.get<std::string>());
    }
  return a;
}

[[nodiscard]] inline std::string prompt_key(const mask_frame& f, const mask_prompt& q) {
  fnv1a h;
  h.text(image_key(f.rgb, "predictor"));
  h.pod(f.depth_m.width());
  h.pod(f.depth_m.height());
  for (int y = 0; y < f.depth_m.height(); ++y)
    h.bytes(f.depth_m.row(y), static_cast<std::size_t>(f.depth_m.width()) * sizeof(float));
  h.pod(q.clicks.size());
  for (const auto& c : q.clicks) {
    h.bytes(c.px.data(), 2 * sizeof(double));
    h.pod(static_cast<unsigned char>(c.positive));
  }
  h.pod(static_cast<unsigned char>(q.box.has_value()));
  if (q.box) {
    for (const int v : {q.box->x0, q.box->y0, q.box->x1, q.box->y1}) h.pod(v);
  }
  h.pod(q.previous.width());
  h.pod(q.previous.height());
  for (int y = 0; y < q.previous.height(); ++y) h.bytes(q.previous.row(y), static_cast<std::size_t>(q.previous.width()));
  h.pod(static_cast<unsigned char>(q.multimask));
  return h.hex();
}

[[nodiscard]] inline nlohmann::json to_json(const std::vector<scored_mask>& ms) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& m : ms) a.push_back({{"score", m.score}, {"mask", encode_mask(m.mask)}});
  return a;
}

[[nodiscard]] inline result<std::vector<scored_mask>> scored_masks_from_json(const nlohmann::json& j) {
  if (!j.is_array()) return make_error(backend_errc::bad_response, "recorded masks are not an array");
  std::vector<scored_mask> out;
  for (const auto& x : j) {
    if (!x.is_object()) return make_error(backend_errc::bad_response, "recorded mask is not an object");
    auto m = decode_mask(x.contains("mask") ? x["mask"] : nlohmann::json());
    if (!m) return forward_error(std::move(m.error()));
    const double score = x.contains("score") && x["score"].is_number() ? x["score"].get<double>() : 1.0;
    out.push_back(scored_mask{std::move(*m), score});
  }
  return out;
}

[[nodiscard]] inline const std::error_category* known_category(std::string_view name) {
  // The categories of the areas whose backends can be recorded.
  const std::error_category* cats[] = {
      &detail::enum_category<core_errc>::instance(), &detail::enum_category<backend_errc>::instance(),
      &detail::enum_category<perception_errc>::instance(), &detail::enum_category<grasp_errc>::instance(),
      &detail::enum_category<planning_errc>::instance(), &detail::enum_category<parse_errc>::instance()};
  for (const auto* c : cats)
    if (name == c->name()) return c;
  return nullptr;
}

}  // namespace detail

// ---------------------------------------------------------------------------------
// LLM
// ---------------------------------------------------------------------------------

/// @brief Forwards to `inner` and records every request and answer. Models `llm_backend`.
template <llm_backend L>
class recording_llm {
 public:
  L inner;
  std::shared_ptr<tape> recording;

  recording_llm(L backend, std::shared_ptr<tape> t) : inner(std::move(backend)), recording(std::move(t)) {}

  [[nodiscard]] result<completion> complete(std::span<const chat_message> msgs, const completion_options& opt) const {
    auto req = detail::llm_request(msgs, opt);
    const std::string key = [&] {
      detail::fnv1a h;
      h.text(req.dump());
      return h.hex();
    }();
    result<completion> c = inner.complete(msgs, opt);
    if (recording) {
      if (c)
        recording->append("llm", key, std::move(req), detail::to_json(*c));
      else
        recording->append("llm", key, std::move(req), tl::unexpected<error>(c.error()));
    }
    return c;
  }
};

/// @brief Replays recorded completions. Models `llm_backend`.
class replaying_llm {
 public:
  std::shared_ptr<tape> recording;
  explicit replaying_llm(std::shared_ptr<tape> t) : recording(std::move(t)) {}

  [[nodiscard]] result<completion> complete(std::span<const chat_message> msgs, const completion_options& opt) const {
    if (!recording) return make_error(backend_errc::not_recorded, "no tape");
    detail::fnv1a h;
    h.text(detail::llm_request(msgs, opt).dump());
    auto j = recording->next("llm", h.hex());
    if (!j) return forward_error(std::move(j.error()));
    return detail::completion_from_json(*j);
  }
};
static_assert(llm_backend<replaying_llm>, "replaying_llm must model gvla::llm_backend");
static_assert(llm_backend<recording_llm<replaying_llm>>, "recording_llm must model gvla::llm_backend");

// ---------------------------------------------------------------------------------
// Segmenter
// ---------------------------------------------------------------------------------

/// @brief Forwards to `inner` and records every request and answer. Models `segmenter`.
template <class S>
class recording_segmenter {
  static_assert(segmenter<S>, "recording_segmenter wraps a gvla::segmenter");

 public:
  S inner;
  std::shared_ptr<tape> recording;

  recording_segmenter(S backend, std::shared_ptr<tape> t) : inner(std::move(backend)), recording(std::move(t)) {}

  [[nodiscard]] result<std::vector<gvla::object_mask>> segment(image_view<rgb8> rgb, std::string_view query) const {
    result<std::vector<gvla::object_mask>> r = inner.segment(rgb, query);
    if (recording) {
      nlohmann::json req{{"query", std::string(query)}, {"width", rgb.width()}, {"height", rgb.height()}};
      if (r)
        recording->append("segmenter", detail::image_key(rgb, query), std::move(req), detail::to_json(*r));
      else
        recording->append("segmenter", detail::image_key(rgb, query), std::move(req), tl::unexpected<error>(r.error()));
    }
    return r;
  }
};

/// @brief Replays recorded segments (masks included). Models `segmenter`.
class replaying_segmenter {
 public:
  std::shared_ptr<tape> recording;
  explicit replaying_segmenter(std::shared_ptr<tape> t) : recording(std::move(t)) {}

  [[nodiscard]] result<std::vector<gvla::object_mask>> segment(image_view<rgb8> rgb, std::string_view query) const {
    if (!recording) return make_error(backend_errc::not_recorded, "no tape");
    auto j = recording->next("segmenter", detail::image_key(rgb, query));
    if (!j) return forward_error(std::move(j.error()));
    return detail::segments_from_json(*j);
  }
};
static_assert(segmenter<replaying_segmenter>, "replaying_segmenter must model gvla::segmenter");
static_assert(segmenter<recording_segmenter<replaying_segmenter>>, "recording_segmenter must model gvla::segmenter");

// ---------------------------------------------------------------------------------
// Grasp proposer
// ---------------------------------------------------------------------------------

/// @brief Forwards to `inner` and records every query (by content hash) and answer.
/// Models `grasp_proposer` with the wrapped proposer's convention.
template <class P>
class recording_proposer {
  static_assert(grasp_proposer<P>, "recording_proposer wraps a gvla::grasp_proposer");

 public:
  static constexpr grasp_convention convention = P::convention;
  P inner;
  std::shared_ptr<tape> recording;

  recording_proposer(P backend, std::shared_ptr<tape> t) : inner(std::move(backend)), recording(std::move(t)) {}

  [[nodiscard]] result<std::vector<grasp_candidate>> propose(const grasp_query& q) const {
    result<std::vector<grasp_candidate>> r = inner.propose(q);
    if (recording) {
      nlohmann::json req{{"object_points", q.object_cloud_world.size()}, {"scene_points", q.scene_cloud_world.size()}};
      if (r)
        recording->append("proposer", detail::query_key(q), std::move(req), detail::to_json(*r));
      else
        recording->append("proposer", detail::query_key(q), std::move(req), tl::unexpected<error>(r.error()));
    }
    return r;
  }
};

/// @brief Replays recorded candidates, in the convention `C` they were recorded in.
template <grasp_convention C = grasp_convention::canonical>
class replaying_proposer {
 public:
  static constexpr grasp_convention convention = C;
  std::shared_ptr<tape> recording;
  explicit replaying_proposer(std::shared_ptr<tape> t) : recording(std::move(t)) {}

  [[nodiscard]] result<std::vector<grasp_candidate>> propose(const grasp_query& q) const {
    if (!recording) return make_error(backend_errc::not_recorded, "no tape");
    auto j = recording->next("proposer", detail::query_key(q));
    if (!j) return forward_error(std::move(j.error()));
    return detail::candidates_from_json(*j);
  }
};
static_assert(grasp_proposer<replaying_proposer<>>, "replaying_proposer must model gvla::grasp_proposer");

// ---------------------------------------------------------------------------------
// Locator (a VLM answering labelled points) and mask predictor
// ---------------------------------------------------------------------------------

/// @brief Forwards to `inner` and records every request (the instruction and the image)
/// and answer (objects, warnings, raw texts). Models `object_locator`.
template <class L>
class recording_locator {
  static_assert(object_locator<L>, "recording_locator wraps a gvla::object_locator");

 public:
  L inner;
  std::shared_ptr<tape> recording;

  recording_locator(L backend, std::shared_ptr<tape> t) : inner(std::move(backend)), recording(std::move(t)) {}

  [[nodiscard]] result<location_answer> locate_objects(image_view<rgb8> rgb, std::string_view instruction) const {
    result<location_answer> r = inner.locate_objects(rgb, instruction);
    if (recording) {
      nlohmann::json req{{"instruction", std::string(instruction)}, {"width", rgb.width()}, {"height", rgb.height()}};
      if (r)
        recording->append("locator", detail::image_key(rgb, instruction), std::move(req), detail::to_json(*r));
      else
        recording->append("locator", detail::image_key(rgb, instruction), std::move(req), tl::unexpected<error>(r.error()));
    }
    return r;
  }
};

/// @brief Replays recorded locator answers. Models `object_locator`.
class replaying_locator {
 public:
  std::shared_ptr<tape> recording;
  explicit replaying_locator(std::shared_ptr<tape> t) : recording(std::move(t)) {}

  [[nodiscard]] result<location_answer> locate_objects(image_view<rgb8> rgb, std::string_view instruction) const {
    if (!recording) return make_error(backend_errc::not_recorded, "no tape");
    auto j = recording->next("locator", detail::image_key(rgb, instruction));
    if (!j) return forward_error(std::move(j.error()));
    return detail::location_from_json(*j);
  }
};
static_assert(object_locator<replaying_locator>, "replaying_locator must model gvla::object_locator");
static_assert(object_locator<recording_locator<replaying_locator>>, "recording_locator must model gvla::object_locator");

/// @brief Forwards to `inner` and records every prompt (by content hash of the frame and
/// the prompt) and the masks. Models `mask_predictor`.
template <class P>
class recording_predictor {
  static_assert(mask_predictor<P>, "recording_predictor wraps a gvla::mask_predictor");

 public:
  P inner;
  std::shared_ptr<tape> recording;

  recording_predictor(P backend, std::shared_ptr<tape> t) : inner(std::move(backend)), recording(std::move(t)) {}

  [[nodiscard]] result<std::vector<scored_mask>> predict(const mask_frame& f, const mask_prompt& q) const {
    result<std::vector<scored_mask>> r = inner.predict(f, q);
    if (recording) {
      nlohmann::json req{{"clicks", q.clicks.size()}, {"width", f.rgb.width()}, {"height", f.rgb.height()}};
      if (r)
        recording->append("predictor", detail::prompt_key(f, q), std::move(req), detail::to_json(*r));
      else
        recording->append("predictor", detail::prompt_key(f, q), std::move(req), tl::unexpected<error>(r.error()));
    }
    return r;
  }
};

/// @brief Replays recorded masks. Models `mask_predictor`.
class replaying_predictor {
 public:
  std::shared_ptr<tape> recording;
  explicit replaying_predictor(std::shared_ptr<tape> t) : recording(std::move(t)) {}

  [[nodiscard]] result<std::vector<scored_mask>> predict(const mask_frame& f, const mask_prompt& q) const {
    if (!recording) return make_error(backend_errc::not_recorded, "no tape");
    auto j = recording->next("predictor", detail::prompt_key(f, q));
    if (!j) return forward_error(std::move(j.error()));
    return detail::scored_masks_from_json(*j);
  }
};
static_assert(mask_predictor<replaying_predictor>, "replaying_predictor must model gvla::mask_predictor");
static_assert(mask_predictor<recording_predictor<replaying_predictor>>, "recording_predictor must model gvla::mask_predictor");

}  // namespace gvla
