// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The one bounded JSON reader: every JSON document gvla reads (files, stdin, HTTP
/// bodies, bank lines, camera, obstacle, candidate, episode and index files) goes through
/// `read_json`, which checks size, nesting and value count before any DOM is built.
///
/// How it reads (all linear in the input, no recursion on the input):
///  1. the size is checked against `json_limits::max_bytes`;
///  2. one scan over the bytes (strings skipped) counts the nesting depth and the values
///     (an upper bound: one per `,`, `[`, `{`, plus one) and stops at the first byte that
///     exceeds `max_depth` or `max_values`;
///  3. nlohmann's SAX parser (iterative) feeds a DOM builder kept here, which records the
///     byte offset of a syntax error instead of throwing.
///
/// Errors (all with `offset`, the byte offset into `text`):
///  - `core_errc::too_large`: larger than `max_bytes` (offset = `max_bytes`), nested
///    deeper than `max_depth` or more than `max_values` values (offset = the bracket or
///    comma that went over);
///  - `core_errc::bad_format`: not valid JSON (syntax, invalid UTF-8, a number that
///    overflows a double, trailing text), or a member name twice in one object (RFC 8259
///    leaves such a document's meaning open; taking the last value would silently drop the
///    first, so it is refused, with the offset of the second name); the message is
///    printable ASCII.
///
/// Bounds, chosen the way SQLite bounds its JSON functions (a fixed depth limit, sizes
/// limited by the caller): the defaults allow 64 MiB, depth 256 (gvla's documents nest
/// fewer than 10 levels; 256 keeps any later recursive copy or dump of the tree within a
/// few hundred KiB of stack, sanitizers included) and 4 Mi values. The DOM costs at most
/// about 100 bytes per value (an object member: tree node, key, value), so the peak memory
/// of a read is bounded by `max_values` x 100 bytes + the input, whatever the text.
/// Readers with smaller documents pass smaller limits (each documents its own).
///
/// Thread-safety: pure functions.

#include "gvla/core/result.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>
#include <utility>
#include <string_view>
#include <vector>

namespace gvla::text {

/// @brief Bounds of one JSON read. Every field is a hard limit (exceeding it is `too_large`).
struct json_limits {
  std::size_t max_bytes{std::size_t{64} << 20};  ///< bytes of text
  std::size_t max_depth{256};                    ///< nesting of arrays and objects (the root value is depth 1)
  std::size_t max_values{std::size_t{4} << 20};  ///< values of any kind (upper bound counted by the scan)
};

namespace detail {

/// @brief Builds the DOM from nlohmann's SAX events (no recursion: a stack of open containers).
class json_dom_builder {
 public:
  using json = nlohmann::json;
  explicit json_dom_builder(json& root) : root_(root) {}

  bool null() { return put(json(nullptr)); }
  bool boolean(bool v) { return put(json(v)); }
  bool number_integer(json::number_integer_t v) { return put(json(v)); }
  bool number_unsigned(json::number_unsigned_t v) { return put(json(v)); }
  bool number_float(json::number_float_t v, const json::string_t&) { return put(json(v)); }
  bool string(json::string_t& v) { return put(json(std::move(v))); }
  bool binary(json::binary_t& v) { return put(json::binary(std::move(v))); }
  bool start_object(std::size_t) {
    json* p = place(json(json::value_t::object));
    stack_.push_back(p);
    return true;
  }
  bool key(json::string_t& k) {
    ++keys_;
    auto [it, inserted] = stack_.back()->get_ref<json::object_t&>().try_emplace(k);
    if (!inserted) {  // a name twice in one object: refused, not last-wins
      duplicate_key = std::move(k);
      duplicate_ordinal = keys_;
      return false;
    }
    member_ = &it->second;
    return true;
  }
  bool end_object() {
    stack_.pop_back();
    return true;
  }
  bool start_array(std::size_t) {
    json* p = place(json(json::value_t::array));
    stack_.push_back(p);
    return true;
  }
  bool end_array() {
    stack_.pop_back();
    return true;
  }
  bool parse_error(std::size_t position, const std::string&, const nlohmann::json::exception& ex) {
    error_offset = position > 0 ? position - 1 : 0;
    error_message = ex.what();
    for (char& ch : error_message)
      if (static_cast<unsigned char>(ch) < 0x20 || static_cast<unsigned char>(ch) > 0x7E) ch = '?';
    return false;
  }

  std::size_t error_offset{0};
  std::string error_message;
  std::string duplicate_key;         ///< the repeated member name, when the parse stopped at one
  std::size_t duplicate_ordinal{0};  ///< its key's ordinal among all keys of the text (1-based); 0: none

 private:
  bool put(json&& v) {
    place(std::move(v));
    return true;
  }
  json* place(json&& v) {
    if (stack_.empty()) {
      root_ = std::move(v);
      return &root_;
    }
    json& top = *stack_.back();
    if (top.is_array()) {
      top.get_ref<json::array_t&>().push_back(std::move(v));
      return &top.get_ref<json::array_t&>().back();
    }
    *member_ = std::move(v);
    return member_;
  }

  json& root_;
  std::vector<json*> stack_;
  json* member_{nullptr};
  std::size_t keys_{0};
};

/// @brief The byte offset of the `n`-th (1-based) member name of a JSON text that is valid
/// up to it: the `n`-th string followed (after whitespace) by a colon. `npos` if none.
[[nodiscard]] inline std::size_t nth_key_offset(std::string_view text, std::size_t n) noexcept {
  std::size_t seen = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] != '"') continue;
    const std::size_t start = i;
    for (++i; i < text.size() && text[i] != '"'; ++i)
      if (text[i] == '\\') ++i;
    std::size_t j = i + 1;
    while (j < text.size() && (text[j] == ' ' || text[j] == '\t' || text[j] == '\n' || text[j] == '\r')) ++j;
    if (j < text.size() && text[j] == ':' && ++seen == n) return start;
  }
  return std::string_view::npos;
}

/// @brief The outcome of `parse_dom`.
struct dom_parse {
  bool ok{false};                                  ///< the text is one valid document with unique names
  std::size_t duplicate_at{std::string_view::npos};  ///< else: the byte offset of a repeated name, or npos
  std::string duplicate_key;                       ///< that name
  std::size_t error_offset{0};                     ///< else: the syntax error's byte offset
  std::string error_message;                       ///< and its message (printable ASCII)
};

/// @brief nlohmann's strict SAX parse of `text` into `out` through `json_dom_builder` (no
/// recursion; a member name twice in one object stops it). No bounds are checked here.
inline dom_parse parse_dom(std::string_view text, nlohmann::json& out) {
  json_dom_builder sax(out);
  dom_parse r;
  r.ok = nlohmann::json::sax_parse(text.begin(), text.end(), &sax, nlohmann::json::input_format_t::json,
                                   /*strict=*/true);
  if (r.ok) return r;
  if (sax.duplicate_ordinal > 0) {
    const std::size_t at = nth_key_offset(text, sax.duplicate_ordinal);
    r.duplicate_at = at == std::string_view::npos ? 0 : at;
    r.duplicate_key = std::move(sax.duplicate_key);
  } else {
    r.error_offset = sax.error_offset;
    r.error_message = std::move(sax.error_message);
  }
  return r;
}

/// @brief A member name as it may appear in a message: printable ASCII, at most 64 bytes.
[[nodiscard]] inline std::string printable_key(std::string_view k) {
  std::string out;
  for (const char ch : k.substr(0, 64))
    out.push_back(static_cast<unsigned char>(ch) < 0x20 || static_cast<unsigned char>(ch) > 0x7E ? '?' : ch);
  if (k.size() > 64) out += "...";
  return out;
}

}  // namespace detail

/// @brief Checks `text` against the depth and value limits without parsing it (step 2 of
/// the file doc). @return `too_large` with the offset of the first byte over a limit.
[[nodiscard]] inline result<void> scan_json_bounds(std::string_view text, const json_limits& limits = {}) {
  if (text.size() > limits.max_bytes)
    return make_error(core_errc::too_large,
                      "JSON text of " + std::to_string(text.size()) + " bytes is larger than the limit of " +
                          std::to_string(limits.max_bytes) + " bytes",
                      limits.max_bytes);
  std::size_t depth = 0, values = 1;
  bool in_string = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\') ++i;
      else if (c == '"') in_string = false;
      continue;
    }
    switch (c) {
      case '"': in_string = true; break;
      case '[':
      case '{':
        if (++depth > limits.max_depth)
          return make_error(core_errc::too_large,
                            "JSON nested deeper than the limit of " + std::to_string(limits.max_depth) + " levels", i);
        [[fallthrough]];
      case ',':
        if (++values > limits.max_values)
          return make_error(core_errc::too_large,
                            "JSON with more than the limit of " + std::to_string(limits.max_values) + " values", i);
        break;
      case ']':
      case '}':
        if (depth > 0) --depth;
        break;
      default: break;
    }
  }
  return {};
}

/// @brief Parses one JSON document within `limits` (see the file doc).
/// @param[in] text the whole document (leading and trailing whitespace allowed).
/// @param[in] limits the bounds; the defaults are documented on `json_limits`.
/// @param[in] what names the document in messages ("camera JSON", "HTTP body", ...).
/// @return the DOM; `too_large` or `bad_format` with the byte offset.
/// Example: `auto j = gvla::text::read_json(R"({"a": [1, 2]})"); if (j) use((*j)["a"]);`
[[nodiscard]] inline result<nlohmann::json> read_json(std::string_view text, const json_limits& limits = {},
                                                      std::string_view what = "JSON") {
  if (auto b = scan_json_bounds(text, limits); !b) {
    b.error().message = std::string(what) + ": " + b.error().message;
    return forward_error(std::move(b.error()));
  }
  nlohmann::json root;
  const detail::dom_parse r = detail::parse_dom(text, root);
  if (r.duplicate_at != std::string_view::npos)
    return make_error(core_errc::bad_format,
                      std::string(what) + ": the member name \"" + detail::printable_key(r.duplicate_key) +
                          "\" appears twice in one object (names must be unique)",
                      r.duplicate_at);
  if (!r.ok)
    return make_error(core_errc::bad_format, std::string(what) + " is not valid JSON: " + r.error_message, r.error_offset);
  return root;
}

/// @brief The first member name that appears twice in one object of a valid JSON text, and
/// the byte offset of its second occurrence; `std::nullopt` when every object's names are
/// unique (or the text is not valid JSON: check validity first). For parsers that read
/// JSON with nlohmann directly and must not take the last of two values silently.
[[nodiscard]] inline std::optional<std::pair<std::size_t, std::string>> first_duplicate_member(std::string_view text) {
  nlohmann::json root;
  detail::dom_parse r = detail::parse_dom(text, root);
  if (r.duplicate_at == std::string_view::npos) return std::nullopt;
  return std::pair<std::size_t, std::string>{r.duplicate_at, std::move(r.duplicate_key)};
}

/// @brief `read_json` over bytes.
[[nodiscard]] inline result<nlohmann::json> read_json(const std::vector<std::uint8_t>& bytes,
                                                      const json_limits& limits = {}, std::string_view what = "JSON") {
  return read_json(std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()), limits, what);
}

/// @brief The first member name of the object `j` that is not in `allowed` (in the
/// object's order); none when every name is allowed or `j` is not an object. For readers
/// of files whose misspelt keys must not pass unnoticed (obstacles, grasp candidates).
[[nodiscard]] inline std::optional<std::string> first_unknown_key(const nlohmann::json& j,
                                                                  std::initializer_list<std::string_view> allowed) {
  if (!j.is_object()) return std::nullopt;
  for (const auto& [k, v] : j.items())
    if (std::find(allowed.begin(), allowed.end(), std::string_view(k)) == allowed.end()) return k;
  return std::nullopt;
}

}  // namespace gvla::text
