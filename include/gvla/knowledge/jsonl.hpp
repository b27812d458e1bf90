// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Crash-safe persistence of knowledge items as JSON Lines.
///
/// One item per line, each line a JSON object with a format version `"v"`:
/// ```
/// {"v":1,"id":"9f0c...","title":"...","description":"...","content":"...","outcome":"success",
///  "task":"...","tags":["..."],"created_unix_ms":1700000000000,"rev":0,"embedding":[...]}
/// ```
/// Writing is append-only: each append takes an advisory `flock` on the file (so two
/// processes never interleave lines), repairs a torn tail left by a crashed writer
/// (truncates back to the last newline, so a new line never glues onto it), issues one
/// `write` for the whole line (or batch of lines), and `fsync`s (configurable). A line
/// is complete only with its final `'\n'`; the writer never leaves a complete-looking
/// line without it, so a last line without a newline is torn by definition.
///
/// Reading tolerates what crashes and hand edits leave: a torn last line is reported
/// and skipped; a corrupt line in the middle is reported with its line number and the
/// rest still load (or, strict mode, the load fails with that error); a line written by
/// a newer format version fails the load (`unsupported_version`), in every mode.
///
/// POSIX only (open/flock/pwrite/fsync).

#include "gvla/knowledge/item.hpp"
#include "gvla/text/json_reader.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <mutex>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

namespace gvla {

/// @brief The format version this code writes, and the newest it reads.
inline constexpr int knowledge_format_version = 1;

/// @brief When appends reach the disk.
enum class fsync_mode : unsigned char {
  each_write,  ///< every `append` call (one item, or one batch) ends with an fsync
  none,        ///< leave it to the OS (call `jsonl_file::sync()` when it matters)
};

/// @brief Settings of the JSONL store.
struct jsonl_options {
  fsync_mode sync{fsync_mode::each_write};  ///< `each_write` or `none`
  bool store_embeddings{true};          ///< write the (normalised) embedding on each line
  bool strict{false};                   ///< on load, a corrupt line fails the load
  std::size_t max_line_bytes{1u << 22}; ///< longer lines are corrupt (too_large), bytes, >= 1
  std::size_t max_file_bytes{std::size_t{1} << 32};  ///< larger files are refused, bytes, >= 1
  std::size_t max_depth{4};             ///< JSON nesting limit per line, >= 2 (items need 2)
  item_limits limits{};                 ///< field limits checked on every loaded line (see `item_limits::validate`)
  /// Replaces `::fsync` on the write side (fault injection in tests); null = `::fsync`.
  int (*fsync_fn)(int fd){nullptr};

  /// @brief Nothing, or `knowledge_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = knowledge_errc::invalid_settings;
    if (sync != fsync_mode::each_write && sync != fsync_mode::none)
      return setting_error(code, "jsonl_options::sync", "must be each_write or none", sync);
    if (max_line_bytes < 1) return setting_error(code, "jsonl_options::max_line_bytes", "must be >= 1", max_line_bytes);
    if (max_file_bytes < 1) return setting_error(code, "jsonl_options::max_file_bytes", "must be >= 1", max_file_bytes);
    if (max_depth < 2) return setting_error(code, "jsonl_options::max_depth", "must be >= 2", max_depth);
    return limits.validate("jsonl_options::limits");
  }
};

/// @brief What a load found.
struct load_report {
  std::vector<knowledge_item> items;  ///< complete, valid items in file order (a later revision replaces)
  std::vector<error> issues;          ///< skipped lines: code, message, `index` = line number (1-based), `offset` = byte offset of the line
  std::size_t lines{0};               ///< lines seen (including the torn one)
  bool torn_tail{false};              ///< the file ended inside a line
  std::size_t valid_bytes{0};         ///< offset just past the last complete line
};

namespace detail {

/// @brief Nesting depth of a JSON text, counting brackets outside strings (a cheap guard
/// before handing the text to the parser).
[[nodiscard]] inline std::size_t json_depth(std::string_view s) noexcept {
  std::size_t depth = 0, max_depth = 0;
  bool in_string = false, escape = false;
  for (char c : s) {
    if (in_string) {
      if (escape) escape = false;
      else if (c == '\\') escape = true;
      else if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') in_string = true;
    else if (c == '[' || c == '{') max_depth = std::max(max_depth, ++depth);
    else if ((c == ']' || c == '}') && depth > 0) --depth;
  }
  return max_depth;
}

[[nodiscard]] inline std::string errno_text(std::string_view what, int err) {
  return std::string(what) + ": " + std::strerror(err);
}

/// `io_error` unless `fd` is a regular file: a bank is a file, and a FIFO or a device
/// (/dev/zero) would block or never end.
[[nodiscard]] inline result<void> require_regular_file(int fd, const std::string& path) {
  struct ::stat st {};
  if (::fstat(fd, &st) != 0) return make_error(knowledge_errc::io_error, errno_text("fstat " + path, errno));
  if (!S_ISREG(st.st_mode)) return make_error(knowledge_errc::io_error, "'" + path + "' is not a regular file");
  return {};
}

}  // namespace detail

/// @brief Serialises one item as one JSON line, with the final `'\n'`.
/// @pre `validate_item(item)` holds (valid UTF-8); invalid bytes would be replaced by U+FFFD.
[[nodiscard]] inline std::string item_to_json_line(const knowledge_item& item, bool with_embedding = true) {
  nlohmann::json j;
  j["v"] = knowledge_format_version;
  j["id"] = item.id;
  j["title"] = item.title;
  j["description"] = item.description;
  j["content"] = item.content;
  j["outcome"] = std::string(to_string(item.source_outcome));
  j["task"] = item.source_task;
  j["tags"] = item.tags;
  j["created_unix_ms"] = item.created_unix_ms;
  j["rev"] = item.revision;
  if (with_embedding && !item.embedding.empty()) {
    nlohmann::json e = nlohmann::json::array();
    for (float v : item.embedding) e.push_back(static_cast<double>(v));
    j["embedding"] = std::move(e);
  }
  std::string s = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  s.push_back('\n');
  return s;
}

/// @brief Parses one line (without its newline) into an item.
/// @return the item; `unsupported_version` when `"v"` is newer than
/// `knowledge_format_version`; `too_large` for a line beyond the limits; `corrupt_line`
/// for anything else (not JSON, a member name twice, a missing or mistyped field, a bad value). Errors carry
/// `offset` relative to the line when known.
/// `batch`, when given, receives the line's `"batch": [k, n]` marker (item k of an n-item
/// batch; {0, 0} when the line has none or a malformed one).
[[nodiscard]] inline result<knowledge_item> item_from_json_line(std::string_view line, const jsonl_options& opt = {},
                                                                std::pair<std::size_t, std::size_t>* batch = nullptr) {
  using nlohmann::json;
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  if (line.size() > opt.max_line_bytes)
    return make_error(knowledge_errc::too_large, "line is " + std::to_string(line.size()) + " bytes");
  if (detail::json_depth(line) > opt.max_depth) return make_error(knowledge_errc::corrupt_line, "nesting too deep");
  json j;
  const text::detail::dom_parse parsed = text::detail::parse_dom(line, j);
  if (parsed.duplicate_at != std::string_view::npos)
    return make_error(knowledge_errc::corrupt_line,
                      "the member name \"" + text::detail::printable_key(parsed.duplicate_key) + "\" appears twice",
                      parsed.duplicate_at);
  if (!parsed.ok) return make_error(knowledge_errc::corrupt_line, "not a JSON document");
  if (!j.is_object()) return make_error(knowledge_errc::corrupt_line, "not a JSON object");
  const auto v = j.find("v");
  if (v == j.end() || !v->is_number_integer()) return make_error(knowledge_errc::corrupt_line, "no integer format version \"v\"");
  const auto version = v->get<std::int64_t>();
  if (version > knowledge_format_version)
    return make_error(knowledge_errc::unsupported_version,
                      "written by format version " + std::to_string(version) + "; this build reads up to " +
                          std::to_string(knowledge_format_version));
  if (version < 1) return make_error(knowledge_errc::corrupt_line, "format version " + std::to_string(version) + " is not valid");
  if (batch) {
    *batch = {0, 0};
    if (const auto b = j.find("batch"); b != j.end() && b->is_array() && b->size() == 2 && (*b)[0].is_number_unsigned() &&
                                        (*b)[1].is_number_unsigned()) {
      const auto k = (*b)[0].get<std::uint64_t>(), n = (*b)[1].get<std::uint64_t>();
      if (n >= 2 && k < n) *batch = {static_cast<std::size_t>(k), static_cast<std::size_t>(n)};
    }
  }
  knowledge_item it;
  const auto str = [&](const char* key, std::string& out, bool required) -> result<void> {
    const auto f = j.find(key);
    if (f == j.end()) {
      if (required) return make_error(knowledge_errc::corrupt_line, std::string("missing field \"") + key + "\"");
      return {};
    }
    if (!f->is_string()) return make_error(knowledge_errc::corrupt_line, std::string("field \"") + key + "\" is not a string");
    out = f->get<std::string>();
    return {};
  };
  if (auto r = str("id", it.id, true); !r) return forward_error(r.error());
  if (it.id.empty()) return make_error(knowledge_errc::corrupt_line, "empty id");
  if (auto r = str("title", it.title, true); !r) return forward_error(r.error());
  if (auto r = str("description", it.description, false); !r) return forward_error(r.error());
  if (auto r = str("content", it.content, true); !r) return forward_error(r.error());
  if (auto r = str("task", it.source_task, false); !r) return forward_error(r.error());
  std::string oc;
  if (auto r = str("outcome", oc, true); !r) return forward_error(r.error());
  if (oc == "success") it.source_outcome = outcome::success;
  else if (oc == "failure") it.source_outcome = outcome::failure;
  else return make_error(knowledge_errc::corrupt_line, "outcome must be \"success\" or \"failure\"");
  if (const auto f = j.find("tags"); f != j.end()) {
    if (!f->is_array()) return make_error(knowledge_errc::corrupt_line, "tags is not an array");
    for (const auto& t : *f) {
      if (!t.is_string()) return make_error(knowledge_errc::corrupt_line, "a tag is not a string");
      it.tags.push_back(t.get<std::string>());
    }
  }
  if (const auto f = j.find("created_unix_ms"); f != j.end()) {
    if (!f->is_number_integer()) return make_error(knowledge_errc::corrupt_line, "created_unix_ms is not an integer");
    // Milliseconds since 1970 in an int64: a larger value would wrap (a negative one is read
    // as stored).
    if (f->is_number_unsigned() && f->get<std::uint64_t>() > static_cast<std::uint64_t>(INT64_MAX))
      return make_error(knowledge_errc::corrupt_line, "created_unix_ms is above 2^63 - 1");
    it.created_unix_ms = f->get<std::int64_t>();
  }
  if (const auto f = j.find("rev"); f != j.end()) {
    if (!f->is_number_unsigned() || f->get<std::uint64_t>() > 0xffffffffull)
      return make_error(knowledge_errc::corrupt_line, "rev is not a 32-bit unsigned integer");
    it.revision = static_cast<std::uint32_t>(f->get<std::uint64_t>());
  }
  if (const auto f = j.find("embedding"); f != j.end()) {
    if (!f->is_array()) return make_error(knowledge_errc::corrupt_line, "embedding is not an array");
    it.embedding.reserve(f->size());
    for (const auto& x : *f) {
      if (!x.is_number()) return make_error(knowledge_errc::corrupt_line, "embedding holds a non-number");
      const double d = x.get<double>();
      if (!(d >= -3.4e38 && d <= 3.4e38)) return make_error(knowledge_errc::corrupt_line, "embedding value out of float range");
      it.embedding.push_back(static_cast<float>(d));
    }
  }
  if (auto r = validate_item(it, opt.limits); !r)
    return make_error(knowledge_errc::corrupt_line, r.error().message);
  return it;
}

/// @brief Parses a whole JSONL document (the bytes of a file).
///
/// Blank lines are skipped silently. A non-empty last segment without `'\n'` is a torn
/// line: reported (`torn_line`) and skipped, in every mode. A line that repeats an id
/// replaces the earlier item when its `rev` is higher, else it is reported
/// (`duplicate_id`) and skipped.
/// @return the report; or the first issue when `opt.strict` (torn tail excepted); or
/// `unsupported_version` (always fatal) with `index` = line number.
[[nodiscard]] inline result<load_report> parse_jsonl(std::string_view text, const jsonl_options& opt = {}) {
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  load_report rep;
  std::unordered_map<std::string, std::size_t> by_id;
  struct grouped {
    knowledge_item item;
    std::size_t line_no, line_begin;
  };
  std::vector<grouped> group;  // the lines of an unfinished batch
  std::size_t group_n = 0, group_begin = 0;
  const auto publish = [&](knowledge_item&& item, std::size_t line_no, std::size_t line_begin) -> result<void> {
    if (auto f = by_id.find(item.id); f != by_id.end()) {
      knowledge_item& old = rep.items[f->second];
      if (item.revision > old.revision) {
        old = std::move(item);
        return {};
      }
      error e{make_error_code(knowledge_errc::duplicate_id),
              "line " + std::to_string(line_no) + ": id " + item.id + " repeats (revision " +
                  std::to_string(item.revision) + " <= " + std::to_string(old.revision) + "), skipped",
              line_begin, line_no};
      if (opt.strict) return forward_error(std::move(e));
      rep.issues.push_back(std::move(e));
      return {};
    }
    by_id.emplace(item.id, rep.items.size());
    rep.items.push_back(std::move(item));
    return {};
  };
  // A batch cut short in the middle of the file (hand edits): its lines are reported.
  const auto drop_group = [&]() -> result<void> {
    if (group.empty()) return {};
    error e{make_error_code(knowledge_errc::corrupt_line),
            "line " + std::to_string(group.front().line_no) + ": a batch of " + std::to_string(group_n) + " items has only " +
                std::to_string(group.size()) + " lines, skipped",
            group.front().line_begin, group.front().line_no};
    group.clear();
    if (opt.strict) return forward_error(std::move(e));
    rep.issues.push_back(std::move(e));
    return {};
  };
  std::size_t pos = 0;
  std::size_t line_no = 0;
  while (pos < text.size()) {
    const std::size_t nl = text.find('\n', pos);
    ++line_no;
    ++rep.lines;
    // A last line without its newline is an interrupted write, unless it is a whole, valid
    // item (a file written by hand or by another tool): that one is read (and a writer that
    // opens the file adds the newline).
    if (nl == std::string_view::npos && !item_from_json_line(text.substr(pos), opt)) {
      rep.torn_tail = true;
      rep.issues.push_back(error{make_error_code(knowledge_errc::torn_line),
                                 "the last line has no newline (" + std::to_string(text.size() - pos) +
                                     " bytes): an interrupted write, skipped",
                                 pos, line_no});
      break;
    }
    const std::size_t line_end = nl == std::string_view::npos ? text.size() : nl;
    std::string_view line = text.substr(pos, line_end - pos);
    const std::size_t line_begin = pos;
    pos = nl == std::string_view::npos ? text.size() : nl + 1;
    if (group.empty()) rep.valid_bytes = pos;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.find_first_not_of(" \t") == std::string_view::npos) continue;
    std::pair<std::size_t, std::size_t> batch{0, 0};
    auto it = item_from_json_line(line, opt, &batch);
    if (!it) {
      if (auto d = drop_group(); !d) return forward_error(std::move(d.error()));
      rep.valid_bytes = pos;
      error e = std::move(it.error());
      e.message = "line " + std::to_string(line_no) + ": " + e.message;
      e.offset = line_begin;
      e.index = line_no;
      if (e.code == knowledge_errc::unsupported_version || opt.strict) return forward_error(std::move(e));
      rep.issues.push_back(std::move(e));
      continue;
    }
    if (batch.second != 0) {  // one line of an n-item batch: published when all n are there
      if (batch.first != group.size() || (!group.empty() && batch.second != group_n)) {
        if (auto d = drop_group(); !d) return forward_error(std::move(d.error()));
        if (batch.first != 0) {
          error e{make_error_code(knowledge_errc::corrupt_line),
                  "line " + std::to_string(line_no) + ": a batch line out of order, skipped", line_begin, line_no};
          if (opt.strict) return forward_error(std::move(e));
          rep.issues.push_back(std::move(e));
          rep.valid_bytes = pos;
          continue;
        }
      }
      if (group.empty()) {
        group_n = batch.second;
        group_begin = line_begin;
      }
      group.push_back(grouped{std::move(*it), line_no, line_begin});
      if (group.size() < group_n) continue;
      for (auto& g : group)
        if (auto r = publish(std::move(g.item), g.line_no, g.line_begin); !r) return forward_error(std::move(r.error()));
      group.clear();
      rep.valid_bytes = pos;
      continue;
    }
    if (auto d = drop_group(); !d) return forward_error(std::move(d.error()));
    rep.valid_bytes = pos;
    if (auto r = publish(std::move(*it), line_no, line_begin); !r) return forward_error(std::move(r.error()));
  }
  if (!group.empty()) {  // the file ends inside a batch: a crash mid-write; none of it counts
    rep.torn_tail = true;
    rep.valid_bytes = group_begin;
    rep.issues.push_back(error{make_error_code(knowledge_errc::torn_line),
                               "the file ends inside a batch of " + std::to_string(group_n) + " items (" +
                                   std::to_string(group.size()) + " lines written): an interrupted write, skipped",
                               group.front().line_begin, group.front().line_no});
  }
  return rep;
}

namespace detail {

/// @brief Reads a whole file. A missing file is `io_error` (ENOENT in the message).
[[nodiscard]] inline result<std::string> read_file_bytes(const std::string& path, std::size_t max_bytes) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return make_error(knowledge_errc::io_error, errno_text("open " + path, errno));
  struct ::stat st {};
  if (::fstat(fd, &st) != 0) {
    const int e = errno;
    ::close(fd);
    return make_error(knowledge_errc::io_error, errno_text("fstat " + path, e));
  }
  if (static_cast<std::uint64_t>(st.st_size) > max_bytes) {
    ::close(fd);
    return make_error(knowledge_errc::too_large, path + " is " + std::to_string(st.st_size) + " bytes");
  }
  std::string data;
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      ::close(fd);
      return make_error(knowledge_errc::io_error, errno_text("read " + path, e));
    }
    if (n == 0) break;
    data.append(buf, static_cast<std::size_t>(n));
    if (data.size() > max_bytes) {
      ::close(fd);
      return make_error(knowledge_errc::too_large, path + " grew beyond the limit while reading");
    }
  }
  ::close(fd);
  return data;
}

}  // namespace detail

/// @brief Loads a JSONL file (see `parse_jsonl`). Takes a shared `flock` while reading,
/// so it never sees a line another process is writing.
/// @return the report; `io_error` when the file cannot be read (missing included).
[[nodiscard]] inline result<load_report> load_jsonl(const std::string& path, const jsonl_options& opt = {}) {
  if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);  // a FIFO does not block the open
  if (fd < 0) return make_error(knowledge_errc::io_error, detail::errno_text("open " + path, errno));
  if (auto ok = detail::require_regular_file(fd, path); !ok) {
    ::close(fd);
    return forward_error(std::move(ok.error()));
  }
  while (::flock(fd, LOCK_SH) != 0 && errno == EINTR) {
  }
  auto bytes = detail::read_file_bytes(path, opt.max_file_bytes);
  ::close(fd);  // releases the lock
  if (!bytes) return forward_error(std::move(bytes.error()));
  return parse_jsonl(*bytes, opt);
}

/// @brief An append-only JSONL file: the write side of the store.
///
/// Thread-safe (an internal mutex serialises appends of this object) and process-safe
/// (an exclusive `flock` around each append). Move-only; closes the file on destruction.
///
/// Example:
/// ```
/// auto f = gvla::jsonl_file::open("bank.jsonl").value();
/// if (auto r = f.append(items); !r) { /* r.error().code == knowledge_errc::io_error */ }
/// ```
class jsonl_file {
 public:
  jsonl_file() = default;
  jsonl_file(const jsonl_file&) = delete;
  jsonl_file& operator=(const jsonl_file&) = delete;
  jsonl_file(jsonl_file&& o) noexcept
      : fd_(std::exchange(o.fd_, -1)), path_(std::move(o.path_)), opt_(o.opt_), repaired_bytes_(o.repaired_bytes_) {}
  jsonl_file& operator=(jsonl_file&& o) noexcept {
    if (this != &o) {
      close();
      fd_ = std::exchange(o.fd_, -1);
      path_ = std::move(o.path_);
      opt_ = o.opt_;
      repaired_bytes_ = o.repaired_bytes_;
    }
    return *this;
  }
  ~jsonl_file() { close(); }

  /// @brief Opens (creating, mode 0644) `path` for appending, and repairs a torn tail.
  /// @return the file, or `io_error`, or `invalid_settings` (`opt.validate()`).
  [[nodiscard]] static result<jsonl_file> open(const std::string& path, const jsonl_options& opt = {}) {
    if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
    jsonl_file f;
    // O_NONBLOCK: a FIFO without a reader fails at once instead of blocking (no effect on
    // a regular file); anything but a regular file is refused.
    f.fd_ = ::open(path.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC | O_NONBLOCK, 0644);
    if (f.fd_ < 0) return make_error(knowledge_errc::io_error, detail::errno_text("open " + path, errno));
    if (auto ok = detail::require_regular_file(f.fd_, path); !ok) return forward_error(std::move(ok.error()));
    struct ::stat st {};
    if (::fstat(f.fd_, &st) == 0 && static_cast<std::uint64_t>(st.st_size) > opt.max_file_bytes)
      return make_error(knowledge_errc::too_large, "'" + path + "' is " + std::to_string(st.st_size) +
                                                       " bytes, more than jsonl_options::max_file_bytes");
    f.path_ = path;
    f.opt_ = opt;
    if (auto r = f.append_bytes({}); !r) return forward_error(std::move(r.error()));
    return f;
  }

  [[nodiscard]] bool is_open() const noexcept { return fd_ >= 0; }
  [[nodiscard]] const std::string& path() const noexcept { return path_; }

  /// @brief Appends items, one line each, in one `write`, then fsyncs (per `sync` mode).
  /// @pre each item passes `validate_item`
  /// @return nothing; or `io_error` (the file is truncated back, so no partial line stays).
  /// Several items are one batch: each line carries `"batch": [k, n]`, and a batch whose n
  /// lines are not all in the file (a crash mid-write) is dropped whole, by the reader and
  /// by the next writer's tail repair, so a batch persists all or nothing.
  [[nodiscard]] result<void> append(std::span<const knowledge_item> items) {
    std::string buf;
    for (std::size_t k = 0; k < items.size(); ++k) {
      std::string line = item_to_json_line(items[k], opt_.store_embeddings);
      if (items.size() > 1)  // before the closing "}\n"
        line.insert(line.size() - 2, ",\"batch\":[" + std::to_string(k) + "," + std::to_string(items.size()) + "]");
      buf += line;
    }
    return append_bytes(buf);
  }

  /// @brief Bytes the last tail repair dropped (a torn line or an unfinished batch left by
  /// an interrupted writer); 0 when the tail was clean.
  [[nodiscard]] std::uint64_t repaired_bytes() const noexcept { return repaired_bytes_; }

  /// @brief Appends pre-serialised complete lines (each ending in `'\n'`).
  [[nodiscard]] result<void> append_bytes(std::string_view lines) {
    std::scoped_lock lock(mutex_);
    if (fd_ < 0) return make_error(knowledge_errc::io_error, "file is not open");
    while (::flock(fd_, LOCK_EX) != 0) {
      if (errno != EINTR) return make_error(knowledge_errc::io_error, detail::errno_text("flock " + path_, errno));
    }
    auto r = locked_append(lines);
    ::flock(fd_, LOCK_UN);
    return r;
  }

  /// @brief fsyncs the file.
  [[nodiscard]] result<void> sync() {
    std::scoped_lock lock(mutex_);
    if (fd_ < 0) return make_error(knowledge_errc::io_error, "file is not open");
    if (do_fsync() != 0) return make_error(knowledge_errc::io_error, detail::errno_text("fsync " + path_, errno));
    return {};
  }

 private:
  void close() noexcept {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

  // Truncates a torn tail (bytes after the last '\n') left by an interrupted writer.
  [[nodiscard]] result<void> repair_tail() {
    struct ::stat st {};
    if (::fstat(fd_, &st) != 0) return make_error(knowledge_errc::io_error, detail::errno_text("fstat " + path_, errno));
    off_t end = st.st_size;
    if (end == 0) return {};
    const int rfd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);  // fd_ is write-only
    if (rfd < 0) return make_error(knowledge_errc::io_error, detail::errno_text("open " + path_, errno));
    char last = 0;
    if (::pread(rfd, &last, 1, end - 1) != 1) {
      const int e = errno;
      ::close(rfd);
      return make_error(knowledge_errc::io_error, detail::errno_text("pread " + path_, e));
    }
    if (last == '\n') {
      ::close(rfd);
      return {};
    }
    off_t keep = 0;
    char buf[4096];
    off_t at = end;
    // Back to the last newline, but no further than a line may be long.
    while (at > 0 && keep == 0 && end - at <= static_cast<off_t>(opt_.max_line_bytes)) {
      const off_t from = at > static_cast<off_t>(sizeof buf) ? at - static_cast<off_t>(sizeof buf) : 0;
      const auto len = static_cast<std::size_t>(at - from);
      if (::pread(rfd, buf, len, from) != static_cast<ssize_t>(len)) {
        const int e = errno;
        ::close(rfd);
        return make_error(knowledge_errc::io_error, detail::errno_text("pread " + path_, e));
      }
      for (std::size_t i = len; i-- > 0;)
        if (buf[i] == '\n') {
          keep = from + static_cast<off_t>(i) + 1;
          break;
        }
      at = from;
    }
    // More bytes after the last newline than a line may hold: not a line this store wrote
    // and a crash cut, but a file of something else. Refused, and left as it is.
    if ((keep == 0 && at > 0) || end - keep > static_cast<off_t>(opt_.max_line_bytes)) {
      ::close(rfd);
      return make_error(knowledge_errc::corrupt_line, "'" + path_ + "' ends in more than jsonl_options::max_line_bytes "
                                                          "bytes without a newline: not a torn line, not repaired");
    }
    // A last line that is a whole, valid item and lacks only its newline (a file written by
    // hand or by another tool) is kept: the newline is added. Anything else is torn.
    {
      std::string tail(static_cast<std::size_t>(end - keep), '\0');
      const bool read = ::pread(rfd, tail.data(), tail.size(), keep) == static_cast<ssize_t>(tail.size());
      if (read && item_from_json_line(tail, opt_)) {
        ::close(rfd);
        if (::write(fd_, "\n", 1) != 1) return make_error(knowledge_errc::io_error, detail::errno_text("write " + path_, errno));  // O_APPEND: at the end
        return {};
      }
    }
    ::close(rfd);
    if (::ftruncate(fd_, keep) != 0) return make_error(knowledge_errc::io_error, detail::errno_text("ftruncate " + path_, errno));
    repaired_bytes_ += static_cast<std::uint64_t>(end - keep);
    return {};
  }

  // Truncates an unfinished batch at the end of the file (its last line has "batch": [k, n]
  // with k < n - 1). Reads the file: done only when the last line carries a batch marker.
  [[nodiscard]] result<void> repair_batch() {
    struct ::stat st {};
    if (::fstat(fd_, &st) != 0) return make_error(knowledge_errc::io_error, detail::errno_text("fstat " + path_, errno));
    if (st.st_size == 0) return {};
    const off_t end = st.st_size;
    const int rfd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
    if (rfd < 0) return make_error(knowledge_errc::io_error, detail::errno_text("open " + path_, errno));
    // The marker is written last on its line: the file's last 96 bytes show it.
    const off_t from = end > 96 ? end - 96 : 0;
    std::string tail(static_cast<std::size_t>(end - from), '\0');
    const bool ok = ::pread(rfd, tail.data(), tail.size(), from) == static_cast<ssize_t>(tail.size());
    ::close(rfd);
    if (!ok) return make_error(knowledge_errc::io_error, detail::errno_text("pread " + path_, errno));
    const auto at = tail.rfind("\"batch\":[");
    if (at == std::string::npos || tail.find('\n', at) + 1 != tail.size()) return {};
    std::size_t k = 0, n = 0;
    const char* p = tail.data() + at + 9;
    const char* e = tail.data() + tail.size();
    auto r1 = std::from_chars(p, e, k);
    if (r1.ec == std::errc{} && r1.ptr < e && *r1.ptr == ',') {
      auto r2 = std::from_chars(r1.ptr + 1, e, n);
      if (r2.ec == std::errc{} && n >= 2 && k + 1 == n) return {};  // the batch's last line: complete
    }
    auto bytes = detail::read_file_bytes(path_, opt_.max_file_bytes);
    if (!bytes) return forward_error(std::move(bytes.error()));
    jsonl_options lenient = opt_;
    lenient.strict = false;
    auto rep = parse_jsonl(*bytes, lenient);
    if (!rep || rep->valid_bytes >= bytes->size()) return {};
    if (::ftruncate(fd_, static_cast<off_t>(rep->valid_bytes)) != 0)
      return make_error(knowledge_errc::io_error, detail::errno_text("ftruncate " + path_, errno));
    repaired_bytes_ += bytes->size() - rep->valid_bytes;
    return {};
  }

  int do_fsync() { return opt_.fsync_fn ? opt_.fsync_fn(fd_) : ::fsync(fd_); }

  [[nodiscard]] result<void> locked_append(std::string_view lines) {
    repaired_bytes_ = 0;
    if (auto r = repair_tail(); !r) return r;
    if (auto r = repair_batch(); !r) return r;
    if (lines.empty()) return {};
    struct ::stat st {};
    if (::fstat(fd_, &st) != 0) return make_error(knowledge_errc::io_error, detail::errno_text("fstat " + path_, errno));
    const off_t before = st.st_size;
    std::size_t done = 0;
    while (done < lines.size()) {
      const ssize_t n = ::write(fd_, lines.data() + done, lines.size() - done);
      if (n < 0) {
        if (errno == EINTR) continue;
        const int e = errno;
        [[maybe_unused]] const int t = ::ftruncate(fd_, before);
        return make_error(knowledge_errc::io_error, detail::errno_text("write " + path_, e));
      }
      done += static_cast<std::size_t>(n);
    }
    if (opt_.sync == fsync_mode::each_write && do_fsync() != 0) {
      // Not known to be on disk: take the lines back, so that a retry is not a duplicate.
      const int e = errno;
      const bool undone = ::ftruncate(fd_, before) == 0;
      return make_error(knowledge_errc::io_error,
                        detail::errno_text("fsync " + path_, e) +
                            (undone ? "; the lines were removed again" : "; the lines may remain (truncate failed)"));
    }
    return {};
  }

  int fd_{-1};
  std::string path_;
  jsonl_options opt_{};
  std::uint64_t repaired_bytes_{0};
  std::mutex mutex_;
};

}  // namespace gvla
