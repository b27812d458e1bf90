// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Shared pieces of the JSON answer parsers (the path's `parse_path_json`, the
/// ASM's `parse_asm_json`): find the JSON document in a model's output, and the byte
/// offset of a value inside it (nlohmann::json keeps no positions), so that every error
/// points at the offending value, not at the document.
///
/// Thread-safety: pure functions.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/text/answer.hpp"
#include "gvla/text/json_reader.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cstddef>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace gvla::json_answer {

/// @brief One step of a path into a JSON document: an object key or an array index.
struct key {
  std::string_view name{};
  std::size_t index{std::string_view::npos};
  key(const char* n) : name(n) {}                // NOLINT(google-explicit-constructor): path literals
  key(const std::string& n) : name(n) {}         // NOLINT(google-explicit-constructor)
  key(std::size_t i) : index(i) {}               // NOLINT(google-explicit-constructor)
  [[nodiscard]] bool is_index() const noexcept { return index != std::string_view::npos; }
};

namespace detail {

[[nodiscard]] constexpr bool json_space(char c) noexcept { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

inline void skip_space(std::string_view t, std::size_t& p) noexcept {
  while (p < t.size() && json_space(t[p])) ++p;
}

/// @brief Moves `p` past the string starting at `p` (a '"').
inline void skip_string(std::string_view t, std::size_t& p) noexcept {
  ++p;
  while (p < t.size() && t[p] != '"') p += t[p] == '\\' ? 2 : 1;
  if (p < t.size()) ++p;
}

/// @brief Moves `p` past the value starting at `p` (the document is well-formed JSON).
GVLA_INLINE void skip_value(std::string_view t, std::size_t& p) noexcept
#if GVLA_HEADER_BODIES
{
  if (p >= t.size()) return;
  if (t[p] == '"') {
    skip_string(t, p);
    return;
  }
  if (t[p] == '[' || t[p] == '{') {
    std::size_t depth = 0;
    while (p < t.size()) {
      const char c = t[p];
      if (c == '"') {
        skip_string(t, p);
        continue;
      }
      if (c == '[' || c == '{') ++depth;
      if ((c == ']' || c == '}') && --depth == 0) {
        ++p;
        return;
      }
      ++p;
    }
    return;
  }
  while (p < t.size() && !json_space(t[p]) && t[p] != ',' && t[p] != ']' && t[p] != '}') ++p;
}
#else
;
#endif

/// @brief True when the raw key string at `p` (a '"') equals `name` (keys with escapes never match).
[[nodiscard]] inline bool key_is(std::string_view t, std::size_t p, std::string_view name) noexcept {
  return t.substr(p + 1, name.size()) == name && p + 1 + name.size() < t.size() && t[p + 1 + name.size()] == '"';
}

}  // namespace detail

/// @brief Byte offset of the value at `path` in the well-formed JSON document starting at
/// `begin` of `text`; the deepest value found when the path goes further than the document.
[[nodiscard]] GVLA_INLINE std::size_t offset_of(std::string_view text, std::size_t begin, std::initializer_list<key> path)
#if GVLA_HEADER_BODIES
{
  std::size_t p = begin;
  detail::skip_space(text, p);
  for (const key& k : path) {
    if (p >= text.size()) return std::min(begin, text.size());
    const std::size_t here = p;
    const char open = text[p];
    if ((open == '[') != k.is_index() || (open != '[' && open != '{')) return here;
    ++p;
    bool found = false;
    for (std::size_t i = 0;; ++i) {
      detail::skip_space(text, p);
      if (p >= text.size() || text[p] == ']' || text[p] == '}') break;
      if (open == '{') {
        const bool match = detail::key_is(text, p, k.name);
        detail::skip_string(text, p);
        detail::skip_space(text, p);
        if (p < text.size() && text[p] == ':') ++p;
        detail::skip_space(text, p);
        if (match) {
          found = true;
          break;
        }
      } else if (i == k.index) {
        found = true;
        break;
      }
      detail::skip_value(text, p);
      detail::skip_space(text, p);
      if (p < text.size() && text[p] == ',') ++p;
    }
    if (!found) return here;
  }
  return p;
}
#else
;
#endif

/// @brief Offset of the first number literal in `[begin, end)` too large for a double
/// (what nlohmann::json throws `out_of_range` 406 for), if any.
[[nodiscard]] GVLA_INLINE std::optional<std::size_t> first_overflowing_number(std::string_view t, std::size_t begin,
                                                                         std::size_t end)
#if GVLA_HEADER_BODIES
{
  for (std::size_t p = begin; p < end && p < t.size();) {
    const char c = t[p];
    if (c == '"') {
      detail::skip_string(t, p);
      continue;
    }
    if (c == '-' || (c >= '0' && c <= '9')) {
      const std::size_t b = p;
      while (p < end && (t[p] == '-' || t[p] == '+' || t[p] == '.' || t[p] == 'e' || t[p] == 'E' ||
                         (t[p] >= '0' && t[p] <= '9')))
        ++p;
      double v = 0;
      const auto r = std::from_chars(t.data() + b, t.data() + p, v);
      if (r.ec == std::errc::result_out_of_range) {
        // Overflow, not underflow: the decimal exponent of the leading digit is positive.
        std::size_t q = b + (t[b] == '-');
        long long e10 = -1;
        bool lead = false;
        for (; q < p && t[q] != 'e' && t[q] != 'E'; ++q) {
          if (t[q] == '.') break;
          if (t[q] != '0') lead = true;
          if (lead) ++e10;
        }
        if (const auto ex = std::string_view(t.data() + b, p - b).find_first_of("eE");
            ex != std::string_view::npos && ex + 1 < p - b) {
          long long x = 0;
          static_cast<void>(std::from_chars(t.data() + b + ex + 1 + (t[b + ex + 1] == '+'), t.data() + p, x));
          e10 += x;
        }
        if (e10 > 0) return b;
      }
      continue;
    }
    ++p;
  }
  return std::nullopt;
}
#else
;
#endif

/// @brief The first key of object `j` not in `allowed`, if any (`text::first_unknown_key`).
[[nodiscard]] inline std::optional<std::string> first_extra_key(const nlohmann::json& j,
                                                                std::initializer_list<std::string_view> allowed) {
  return text::first_unknown_key(j, allowed);
}

/// @brief Tolerant mode: warns `unknown_key` (at `at_key(name)`, the value's offset) for every member of the
/// object `j` whose name is not in `allowed`; the values are ignored.
template <class AtKey>
inline void warn_extra_keys(const nlohmann::json& j, std::initializer_list<std::string_view> allowed,
                            std::vector<parse_warning>& warnings, std::size_t cap, AtKey&& at_key) {
  if (!j.is_object()) return;
  for (const auto& [k, v] : j.items())
    if (std::find(allowed.begin(), allowed.end(), std::string_view(k)) == allowed.end())
      gvla::text::push_warning(warnings, cap, warning_kind::unknown_key, at_key(k),
                               "unknown key \"" + gvla::text::detail::printable_key(k) + "\" ignored");
}

/// @brief The JSON document inside a model's output.
///
/// Tolerant (`strict` false): after the last `</think>` (warned `reasoning_block`), with
/// whitespace and markdown fences around it dropped (warned `code_fence`). Strict: the
/// whole text is the document, with JSON whitespace (space, tab, LF, CR) around it only.
/// Checks the size and the nesting depth first (nlohmann::json recurses).
/// @param[out] base the document's first byte in `text`.
/// @return the document, or `too_large` (offset 0), `empty_answer`, `too_deep` (at the
/// bracket past `limits.max_depth`), `unexpected_character` (at the byte where the text
/// stops being JSON), `bad_number` (at a number literal too large for a double),
/// `bad_value` (at the second of two equal member names in one object).
[[nodiscard]] GVLA_INLINE result<nlohmann::json> locate(std::string_view text, const parse_limits& limits,
                                                   std::vector<parse_warning>& warnings, std::size_t& base, bool strict)
#if GVLA_HEADER_BODIES
{
  if (text.size() > limits.max_input_bytes)
    return make_error(parse_errc::too_large, "input larger than " + std::to_string(limits.max_input_bytes) + " bytes",
                      std::size_t{0});
  std::size_t b = 0, e = text.size();
  if (!strict) {
    if (auto close = gvla::text::rfind_tag(text, 0, text.size(), "think", true)) {
      b = close->pos + close->len;
      gvla::text::push_warning(warnings, limits.max_warnings, warning_kind::reasoning_block, close->pos,
                                 "reasoning dropped");
    }
    while (b < e && gvla::text::is_ascii_space(text[b])) ++b;
    while (e > b && gvla::text::is_ascii_space(text[e - 1])) --e;
    if (e - b >= 3 && text.substr(b, 3) == "```") {
      gvla::text::push_warning(warnings, limits.max_warnings, warning_kind::code_fence, b, "markdown code fence dropped");
      b += 3;
      while (b < e && text[b] != '\n' && text[b] != '{') ++b;
      if (e - b >= 3 && text.substr(e - 3, 3) == "```") e -= 3;
    }
  } else {
    while (b < e && detail::json_space(text[b])) ++b;
    while (e > b && detail::json_space(text[e - 1])) --e;
  }
  if (b >= e) return make_error(parse_errc::empty_answer, "no JSON document", b);
  if (const auto n = gvla::text::scan_json_nesting(text, b, e, limits.max_depth, false);
      n.too_deep_at != std::string_view::npos)
    return make_error(parse_errc::too_deep, "JSON nested deeper than " + std::to_string(limits.max_depth), n.too_deep_at);
  base = b;
  // One parse: the DOM builder of the bounded reader, which also stops at a repeated name.
  const std::string_view doc = text.substr(b, e - b);
  nlohmann::json j;
  const gvla::text::detail::dom_parse parsed = gvla::text::detail::parse_dom(doc, j);
  // Two values under one name: which one the model meant is unknown, so neither is taken.
  if (parsed.duplicate_at != std::string_view::npos)
    return make_error(parse_errc::bad_value,
                      "the member name \"" + gvla::text::detail::printable_key(parsed.duplicate_key) +
                          "\" appears twice in one object",
                      b + parsed.duplicate_at);
  if (!parsed.ok) {
    // Re-run with exceptions to learn the byte position (nlohmann reports it 1-based).
    try {
      const auto again = nlohmann::json::parse(text.substr(b, e - b));
      static_cast<void>(again);
    } catch (const nlohmann::json::parse_error& pe) {
      const std::size_t at = b + (pe.byte > 0 ? pe.byte - 1 : 0);
      return make_error(parse_errc::unexpected_character, "not valid JSON", std::min(at, text.size()));
    } catch (const nlohmann::json::exception&) {
      // out_of_range 406: a number literal too large for a double ("88e850").
      return make_error(parse_errc::bad_number, "a JSON number is too large for a double",
                        first_overflowing_number(text, b, e).value_or(b));
    }
    return make_error(parse_errc::unexpected_character, "not valid JSON", b);
  }
  return j;
}
#else
;
#endif

}  // namespace gvla::json_answer
