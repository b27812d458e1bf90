// SPDX-License-Identifier: Apache-2.0
#pragma once
// The gvla CLI's small framework: a registry of subcommands, an argument parser, and
// JSON error reporting. Each examples/cli/cmd_*.cpp registers its subcommands with a
// static `gvla::cli::registrar`.
//
// Conventions for every subcommand:
//  - `--help` prints usage to stdout and exits 0;
//  - results are JSON on stdout (exit 0);
//  - data errors are one JSON object on stderr,
//    {"error": {"category", "code", "name", "message", "offset"?, "index"?}}, exit 1;
//  - usage errors (unknown flag, missing value) are the same JSON with category
//    "gvla.cli", exit 2.

#include "gvla/core/result.hpp"
#include "gvla/text/json_reader.hpp"

#include <nlohmann/json.hpp>

#include <cerrno>
#include <cstring>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <functional>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace gvla::cli {

/// A user's argument as messages echo it: the first 40 bytes of a longer one followed by
/// "...", so an error line stays short whatever was passed; `quoted_arg` adds quotes.
[[nodiscard]] inline std::string clipped_arg(std::string_view s) {
  return std::string(s.substr(0, 40)) + (s.size() > 40 ? "..." : "");
}
[[nodiscard]] inline std::string quoted_arg(std::string_view s) { return "'" + clipped_arg(s) + "'"; }

/// Parsed command line: `--key value`, `--flag`, and positional arguments.
class args {
 public:
  /// `flags` names the options that take no value; `options`, when given, those that take
  /// one (any other name is then "unknown option", even as the last argument).
  static std::optional<args> parse(int argc, char** argv, const std::set<std::string>& flags, std::string& err,
                                   const std::set<std::string>* options = nullptr) {
    args a;
    for (int i = 0; i < argc; ++i) {
      std::string s = argv[i];
      if (s.rfind("--", 0) == 0 && s.size() > 2) {
        std::string key = s.substr(2), value;
        if (auto eq = key.find('='); eq != std::string::npos) {
          value = key.substr(eq + 1);
          key = key.substr(0, eq);
        } else if (flags.count(key) || key == "help") {
          value = "1";
        } else if (options && !options->count(key)) {
          err = "unknown option --" + clipped_arg(key);
          return std::nullopt;
        } else if (i + 1 < argc) {
          value = argv[++i];
        } else {
          err = "option --" + key + " needs a value";
          return std::nullopt;
        }
        a.options_[key] = value;
        a.all_[key].push_back(value);
      } else {
        a.positional_.push_back(s);
      }
    }
    return a;
  }
  [[nodiscard]] bool has(const std::string& k) const { return options_.count(k) != 0; }
  [[nodiscard]] std::optional<std::string> get(const std::string& k) const {
    auto it = options_.find(k);
    if (it == options_.end()) return std::nullopt;
    return it->second;
  }
  [[nodiscard]] std::string get_or(const std::string& k, std::string def) const { return get(k).value_or(def); }
  /// Numeric option; `std::nullopt` when absent; sets `bad` when present but not a number.
  template <class T>
  [[nodiscard]] std::optional<T> number(const std::string& k, bool& bad) const {
    auto s = get(k);
    if (!s) return std::nullopt;
    return number_in<T>(k, *s, bad);
  }
  /// One number of the value of option --k, e.g. an element of the list "1,2,3": read,
  /// refused and told as `number` reads, refuses and tells a whole value.
  template <class T>
  [[nodiscard]] std::optional<T> number_in(const std::string& k, std::string_view s, bool& bad) const {
    T v{};
    const char* b = s.data();
    const char* e = b + s.size();
    auto [p, ec] = std::from_chars(b, e, v);
    if (ec != std::errc() || p != e) {
      bad = true;
      if (!number_problem_.empty()) return std::nullopt;  // the first one is told
      const std::string shown = quoted_arg(s);
      if (ec == std::errc::result_out_of_range)
        number_problem_ = " (--" + k + ": " + shown + " is out of the range of " +
                          (std::is_same_v<T, float> ? "a float" : std::is_floating_point_v<T> ? "a double" : "its integer type") + ")";
      else
        number_problem_ = " (--" + k + ": " + shown + " is not " +
                          (std::is_floating_point_v<T> ? "a number" : "an integer") + ")";
      return std::nullopt;
    }
    return v;
  }
  /// Why the first numeric option that `number` refused was refused (" (--k: 'v' is not a
  /// number)"), or "" when none was: appended to the command's usage message.
  [[nodiscard]] const std::string& number_problem() const noexcept { return number_problem_; }
  /// Every value of a repeatable option, in command-line order (`get` gives the last).
  [[nodiscard]] std::vector<std::string> all(const std::string& k) const {
    auto it = all_.find(k);
    return it == all_.end() ? std::vector<std::string>{} : it->second;
  }
  [[nodiscard]] const std::vector<std::string>& positional() const { return positional_; }
  [[nodiscard]] std::vector<std::string> unknown(const std::set<std::string>& known) const {
    std::vector<std::string> u;
    for (const auto& [k, v] : options_)
      if (!known.count(k) && k != "help") u.push_back(k);
    return u;
  }

 private:
  mutable std::string number_problem_;
  std::map<std::string, std::string> options_;
  std::map<std::string, std::vector<std::string>> all_;
  std::vector<std::string> positional_;
};

/// Largest text input (stdin, --file, --path, --item, JSON files) a subcommand reads: 64 MiB.
inline constexpr std::size_t max_text_input_bytes = std::size_t{64} << 20;

/// Reads a whole input, bounded: the file at `path`, or stdin when `path` is empty or "-".
/// A regular file's size is checked before reading; pipes, FIFOs and devices (/dev/zero)
/// are read in 64 KiB chunks and refused as soon as they pass `limit`, so memory stays
/// within twice `limit` (the string's growth) whatever the input. A directory or an unreadable path is `core_errc::io_error`, a
/// longer input `core_errc::too_large` (offset = `limit`).
[[nodiscard]] inline gvla::result<std::string> read_input(const std::string& path, std::size_t limit = max_text_input_bytes) {
  const bool use_stdin = path.empty() || path == "-";
  const std::string name = use_stdin ? std::string("stdin") : "'" + path + "'";
  const int fd = use_stdin ? 0 : ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return gvla::make_error(gvla::core_errc::io_error, "cannot open " + name + ": " + std::strerror(errno));
  struct closer {
    int fd;
    bool own;
    ~closer() {
      if (own) ::close(fd);
    }
  } guard{fd, !use_stdin};
  struct stat st{};
  if (::fstat(fd, &st) != 0) return gvla::make_error(gvla::core_errc::io_error, "cannot stat " + name + ": " + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) return gvla::make_error(gvla::core_errc::io_error, name + " is a directory");
  if (S_ISREG(st.st_mode) && static_cast<std::uint64_t>(st.st_size) > limit)
    return gvla::make_error(gvla::core_errc::too_large,
                            name + " has " + std::to_string(st.st_size) + " bytes, more than the limit of " +
                                std::to_string(limit),
                            limit);
  std::string text;
  if (S_ISREG(st.st_mode)) text.reserve(static_cast<std::size_t>(st.st_size));
  char chunk[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd, chunk, sizeof chunk);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return gvla::make_error(gvla::core_errc::io_error, "cannot read " + name + ": " + std::strerror(errno));
    if (n == 0) break;
    if (text.size() + static_cast<std::size_t>(n) > limit)
      return gvla::make_error(gvla::core_errc::too_large, name + " is longer than the limit of " + std::to_string(limit) + " bytes",
                              limit);
    text.append(chunk, static_cast<std::size_t>(n));
  }
  return text;
}

/// Reads a JSON input (see `read_input`) through the bounded JSON reader.
[[nodiscard]] inline gvla::result<nlohmann::json> read_json_input(const std::string& path, const char* what,
                                                                  gvla::text::json_limits limits = {}) {
  limits.max_bytes = std::min(limits.max_bytes, max_text_input_bytes);
  auto text = read_input(path, limits.max_bytes);
  if (!text) return gvla::forward_error(std::move(text.error()));
  return gvla::text::read_json(*text, limits, what);
}

/// A subcommand. `run` gets the arguments after the subcommand's name.
struct command {
  std::string name;
  std::string summary;  ///< one line for `gvla --help`
  std::string usage;    ///< the full `--help` text
  std::set<std::string> options;  ///< options that take a value
  std::set<std::string> flags;    ///< options without a value
  std::function<int(const args&, std::ostream& out, std::ostream& err)> run;
};

inline std::vector<command>& registry() {
  static std::vector<command> r;
  return r;
}

struct registrar {
  explicit registrar(command c) { registry().push_back(std::move(c)); }
};

/// The error handler of every dump the CLI prints: invalid UTF-8 (from a model's answer, a
/// file name, a command line) becomes U+FFFD instead of an exception, so output is always
/// valid UTF-8 JSON.
inline constexpr auto replace_invalid = nlohmann::json::error_handler_t::replace;

inline nlohmann::json error_json(const gvla::error& e) {
  nlohmann::json j;
  j["category"] = e.code.category().name();
  j["code"] = e.code.value();
  j["name"] = e.code.message();
  j["message"] = e.message;
  if (e.offset) j["offset"] = *e.offset;
  if (e.index) j["index"] = *e.index;
  return nlohmann::json{{"error", j}};
}

/// Whether an error is a setting outside its domain: every gvla category names that code
/// "invalid settings" (`core_errc::invalid_settings`, `perception_errc::invalid_settings`, ...).
/// The CLI's settings come from its command line (options, `--set`), so such an error is bad
/// usage, like an option the CLI checks itself.
inline bool is_settings_error(const gvla::error& e) {
  return std::string_view(e.code.category().name()).starts_with("gvla.") && e.code.message() == "invalid settings";
}

/// Reports a library error caused by the command line (a workspace of inverted corners) as
/// JSON on `err`, with its category and code; returns exit code 2.
inline int fail_usage(std::ostream& err, const gvla::error& e) {
  err << error_json(e).dump(-1, ' ', false, replace_invalid) << "\n";
  return 2;
}

/// Reports an error as JSON on `err`; returns exit code 1 (bad data), or 2 for a setting
/// outside its domain (`is_settings_error`; the JSON keeps the library's category and code).
inline int fail(std::ostream& err, const gvla::error& e) {
  if (is_settings_error(e)) return fail_usage(err, e);
  err << error_json(e).dump(-1, ' ', false, replace_invalid) << "\n";
  return 1;
}

/// Reports a usage error as JSON on `err`; returns exit code 2.
inline int usage_error(std::ostream& err, const std::string& message) {
  nlohmann::json j{{"error", {{"category", "gvla.cli"}, {"code", 2}, {"name", "usage"}, {"message", message}}}};
  err << j.dump(-1, ' ', false, replace_invalid) << "\n";
  return 2;
}

}  // namespace gvla::cli
