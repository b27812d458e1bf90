// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Shared text utilities for the parsers of model answers (the ASM answer, the
/// 3DAgent path, the judge and the knowledge extractor): the `gvla.parse` error codes,
/// warnings for tolerated deviations, input limits, `locate_answer` (find the answer
/// body inside what a model really emits) and `text_scanner` (a tolerant,
/// locale-free tokenizer over that body).
///
/// All offsets are **byte offsets into the original text** handed to
/// `locate_answer` / the parser, never into a copy.
///
/// What a model emits, and what `locate_answer` does with it:
/// ```
/// text      := [reasoning] prose* block prose*
/// reasoning := ["<think>"] any* "</think>"        (dropped; the LAST "</think>" ends it)
/// block     := open body close                   (the LAST open tag after the reasoning wins)
/// open      := "<ans>"  | "\u27E8ans\u27E9"        (case-insensitive; "<ANS>" warns case_normalised)
/// close     := "</ans>" | "\u27E8/ans\u27E9"
/// body      := [fence-line] any* [fence]          (markdown ``` fences inside or around are dropped)
/// ```
/// Thread-safety: everything here is a pure function of its arguments, or (the
/// scanner) an object that one thread uses at a time. No global mutable state.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"

#include <algorithm>
#include <bit>
#include <array>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace gvla {

/// @brief Codes of every parser of model / user text (category "gvla.parse").
enum class parse_errc : std::uint8_t {
  no_answer_block = 1,   ///< no `<ans>` (or `⟨ans⟩`) tag after the reasoning block
  unclosed_block,        ///< an `<ans>` with no closing tag (offset at the `<ans>`), or an unterminated quote
  empty_answer,          ///< the answer body holds nothing (or an empty list)
  bad_tuple,             ///< a point tuple with the wrong arity, or mismatched / missing brackets
  bad_number,            ///< a number that does not parse (or overflows a double, or is absurdly long)
  unknown_action,        ///< an action word the parser does not know (path answers)
  missing_label,         ///< an object without its label
  value_out_of_range,    ///< a number outside its documented domain (e.g. a coordinate outside [0, 1])
  unexpected_character,  ///< a character the grammar does not allow here
  unexpected_end,        ///< the body ends in the middle of a construct
  too_large,             ///< the input is larger than `parse_limits::max_input_bytes` (or a token too long)
  too_deep,              ///< nesting deeper than `parse_limits::max_depth`
  too_many_items,        ///< more items than `parse_limits::max_items`
  missing_field,         ///< a required field / part is missing (e.g. an object without points)
  bad_value,             ///< a value of the right syntax but an unacceptable meaning
};

[[nodiscard]] constexpr const char* category_name(parse_errc) noexcept { return "gvla.parse"; }

[[nodiscard]] constexpr std::string_view describe(parse_errc e) noexcept {
  switch (e) {
    case parse_errc::no_answer_block: return "no answer block";
    case parse_errc::unclosed_block: return "unclosed block";
    case parse_errc::empty_answer: return "empty answer";
    case parse_errc::bad_tuple: return "bad tuple";
    case parse_errc::bad_number: return "bad number";
    case parse_errc::unknown_action: return "unknown action";
    case parse_errc::missing_label: return "missing label";
    case parse_errc::value_out_of_range: return "value out of range";
    case parse_errc::unexpected_character: return "unexpected character";
    case parse_errc::unexpected_end: return "unexpected end";
    case parse_errc::too_large: return "input too large";
    case parse_errc::too_deep: return "nesting too deep";
    case parse_errc::too_many_items: return "too many items";
    case parse_errc::missing_field: return "missing field";
    case parse_errc::bad_value: return "bad value";
  }
  return "unknown parse error";
}

[[nodiscard]] inline std::error_code make_error_code(parse_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<parse_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::parse_errc> : std::true_type {};

namespace gvla {

/// @brief One kind of tolerated deviation from the canonical answer syntax.
enum class warning_kind : std::uint8_t {
  reasoning_block,        ///< a `<think>...</think>` block before the answer was dropped
  unopened_think,         ///< a `</think>` without its `<think>`: everything before it was dropped
  code_fence,             ///< markdown ``` fences around or inside the answer were dropped
  prose_around_answer,    ///< text other than whitespace before / after the answer block
  several_answer_blocks,  ///< more than one answer block: the last one was used
  angle_bracket_tags,     ///< the paper's `⟨ans⟩ ... ⟨/ans⟩` (U+27E8 / U+27E9) tags
  trailing_comma,         ///< a comma before a closing bracket
  double_comma,           ///< two or more commas in a row
  square_tuple,           ///< `[x, y]` instead of `(x, y)`
  integer_value,          ///< a number without a fraction (`1` for `1.0`)
  leading_dot,            ///< a number such as `.5`
  fullwidth_punctuation,  ///< full-width punctuation / digits / space (U+FF01..U+FF5E, U+3000)
  unicode_minus,          ///< U+2212 MINUS SIGN for `-`
  exponent,               ///< a number with an exponent (`2.5e-1`)
  missing_whitespace,     ///< parser-specific: words run together where a space was expected
  extra_whitespace,       ///< parser-specific: whitespace where none is expected, or U+00A0
  quoted_label,           ///< a label in quotes (`"red cube"`, `'cube'`, curly quotes)
  case_normalised,        ///< a tag or keyword in another letter case (`<ANS>`, `close gripper`)
  plus_sign,              ///< a number with a leading `+`
  unwrapped_list,         ///< the outer list brackets are missing
  trailing_dot,           ///< a number such as `5.`
  unknown_key,            ///< JSON answers: a member the format does not name, ignored
};

[[nodiscard]] constexpr std::string_view to_string(warning_kind k) noexcept {
  switch (k) {
    case warning_kind::reasoning_block: return "reasoning_block";
    case warning_kind::unopened_think: return "unopened_think";
    case warning_kind::code_fence: return "code_fence";
    case warning_kind::prose_around_answer: return "prose_around_answer";
    case warning_kind::several_answer_blocks: return "several_answer_blocks";
    case warning_kind::angle_bracket_tags: return "angle_bracket_tags";
    case warning_kind::trailing_comma: return "trailing_comma";
    case warning_kind::double_comma: return "double_comma";
    case warning_kind::square_tuple: return "square_tuple";
    case warning_kind::integer_value: return "integer_value";
    case warning_kind::leading_dot: return "leading_dot";
    case warning_kind::fullwidth_punctuation: return "fullwidth_punctuation";
    case warning_kind::unicode_minus: return "unicode_minus";
    case warning_kind::exponent: return "exponent";
    case warning_kind::missing_whitespace: return "missing_whitespace";
    case warning_kind::extra_whitespace: return "extra_whitespace";
    case warning_kind::quoted_label: return "quoted_label";
    case warning_kind::case_normalised: return "case_normalised";
    case warning_kind::plus_sign: return "plus_sign";
    case warning_kind::unwrapped_list: return "unwrapped_list";
    case warning_kind::trailing_dot: return "trailing_dot";
    case warning_kind::unknown_key: return "unknown_key";
  }
  return "unknown";
}

/// @brief One tolerated deviation, at a byte offset into the original text.
struct parse_warning {
  warning_kind kind{};
  std::size_t offset{0};
  std::string message;
  friend bool operator==(const parse_warning&, const parse_warning&) = default;
};

/// @brief Bounds on what a parser accepts; beyond them it returns `too_large`,
/// `too_deep` or `too_many_items` instead of working without bound.
struct parse_limits {
  std::size_t max_input_bytes{1u << 20};  ///< whole text, bytes (`too_large`)
  std::size_t max_depth{8};               ///< bracket nesting (`too_deep`)
  std::size_t max_items{4096};            ///< items (points, objects, steps) in one answer (`too_many_items`)
  std::size_t max_warnings{256};          ///< warnings kept; further ones are counted in no list (dropped); any value (0 = keep none)

  /// @brief Nothing, or `code` naming the first field outside its domain as
  /// "<owner>.max_depth ..." (`max_input_bytes`, `max_depth`, `max_items` >= 1). The owner
  /// (e.g. "path_parse_settings::limits") calls it from its own `validate()`.
  template <class E, std::enable_if_t<std::is_error_code_enum_v<E>, int> = 0>
  [[nodiscard]] result<void> validate(E code, std::string_view owner) const {
    const std::string o(owner);
    if (max_input_bytes < 1) return setting_error(code, o + ".max_input_bytes", "must be >= 1", max_input_bytes);
    if (max_depth < 1) return setting_error(code, o + ".max_depth", "must be >= 1", max_depth);
    if (max_items < 1) return setting_error(code, o + ".max_items", "must be >= 1", max_items);
    return {};
  }
};

/// @brief Where the answer body lies: `text.substr(begin, end - begin)`.
struct answer_block {
  std::size_t begin{0};
  std::size_t end{0};
  friend bool operator==(const answer_block&, const answer_block&) = default;
};

/// The building blocks of the answer parsers, public for the parsers of every area (the
/// judge, the extractor, the grammars): tag search, whitespace, JSON nesting, warnings.
namespace text {

inline constexpr std::string_view lang_open = "\xE2\x9F\xA8";   // U+27E8
inline constexpr std::string_view lang_close = "\xE2\x9F\xA9";  // U+27E9

[[nodiscard]] constexpr char ascii_lower(char c) noexcept {
  return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c;
}

/// @brief Case-insensitive (ASCII) match of `word` at `pos`; sets `exact` false on a case difference.
[[nodiscard]] constexpr bool match_icase(std::string_view text, std::size_t pos, std::string_view word,
                                         bool& exact) noexcept {
  if (pos > text.size() || text.size() - pos < word.size()) return false;
  bool same = true;
  for (std::size_t i = 0; i < word.size(); ++i) {
    const char c = text[pos + i];
    if (ascii_lower(c) != ascii_lower(word[i])) return false;
    if (c != word[i]) same = false;
  }
  exact = same;
  return true;
}

/// @brief A tag found in the text: `<name>`, `</name>`, `⟨name⟩`, `⟨/name⟩`.
struct tag_match {
  std::size_t pos{0};
  std::size_t len{0};
  bool angle{false};  ///< the U+27E8 / U+27E9 form
  bool exact{true};   ///< same letter case as asked
};

/// @brief The tag `name` (opening or closing) starting exactly at `pos`, if any.
[[nodiscard]] constexpr std::optional<tag_match> tag_at(std::string_view text, std::size_t pos, std::string_view name,
                                                        bool closing) noexcept {
  bool angle = false;
  std::size_t p = pos;
  if (p < text.size() && text[p] == '<') {
    ++p;
  } else if (text.substr(p, lang_open.size()) == lang_open) {
    angle = true;
    p += lang_open.size();
  } else {
    return std::nullopt;
  }
  if (closing) {
    if (p >= text.size() || text[p] != '/') return std::nullopt;
    ++p;
  }
  bool exact = true;
  if (!match_icase(text, p, name, exact)) return std::nullopt;
  p += name.size();
  if (p < text.size() && text[p] == '>') {
    ++p;
  } else if (text.substr(p, lang_close.size()) == lang_close) {
    angle = true;
    p += lang_close.size();
  } else {
    return std::nullopt;
  }
  return tag_match{pos, p - pos, angle, exact};
}

/// @brief First byte in [at, to) that can start a tag ('<', or 0xE2, the lead byte of
/// U+27E8), or `to`. Both bytes are looked for in one pass (16 bytes a step with SSE2).
[[nodiscard]] GVLA_INLINE std::size_t next_tag_byte(const char* s, std::size_t at, std::size_t to) noexcept
#if GVLA_HEADER_BODIES
{
#if defined(__SSE2__)
  const __m128i lt = _mm_set1_epi8('<'), e2 = _mm_set1_epi8(static_cast<char>(0xE2));
  for (; at + 16 <= to; at += 16) {
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(s + at));
    const auto m = static_cast<unsigned>(_mm_movemask_epi8(_mm_or_si128(_mm_cmpeq_epi8(v, lt), _mm_cmpeq_epi8(v, e2))));
    if (m != 0) return at + static_cast<std::size_t>(std::countr_zero(m));
  }
#endif
  for (; at < to; ++at)
    if (s[at] == '<' || s[at] == '\xE2') return at;
  return to;
}
#else
;
#endif

/// @brief Last byte in [from, below) that can start a tag, or `std::string_view::npos`.
[[nodiscard]] GVLA_INLINE std::size_t prev_tag_byte(const char* s, std::size_t from, std::size_t below) noexcept
#if GVLA_HEADER_BODIES
{
  std::size_t end = below;  // candidates are in [from, end)
#if defined(__SSE2__)
  const __m128i lt = _mm_set1_epi8('<'), e2 = _mm_set1_epi8(static_cast<char>(0xE2));
  for (; end >= from + 16; end -= 16) {
    const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(s + end - 16));
    const auto m = static_cast<unsigned>(_mm_movemask_epi8(_mm_or_si128(_mm_cmpeq_epi8(v, lt), _mm_cmpeq_epi8(v, e2))));
    if (m != 0) return end - 16 + static_cast<std::size_t>(31 - std::countl_zero(m));
  }
#endif
  while (end > from) {
    --end;
    if (s[end] == '<' || s[end] == '\xE2') return end;
  }
  return std::string_view::npos;
}
#else
;
#endif

/// @brief First tag `name` at or after `from` and before `to`.
[[nodiscard]] constexpr std::optional<tag_match> find_tag(std::string_view text, std::size_t from, std::size_t to,
                                                          std::string_view name, bool closing) noexcept {
  if (std::is_constant_evaluated()) {
    for (std::size_t p = from; p < to; ++p) {
      const char c = text[p];
      if (c != '<' && c != '\xE2') continue;
      if (auto t = tag_at(text, p, name, closing); t && t->pos + t->len <= to) return t;
    }
    return std::nullopt;
  }
  // The same search, one pass over the bytes that can start a tag ('<' or 0xE2).
  for (std::size_t p = next_tag_byte(text.data(), from, to); p < to; p = next_tag_byte(text.data(), p + 1, to))
    if (auto t = tag_at(text, p, name, closing); t && t->pos + t->len <= to) return t;
  return std::nullopt;
}

/// @brief Last tag `name` that starts in [from, to) and ends by `to`.
[[nodiscard]] constexpr std::optional<tag_match> rfind_tag(std::string_view text, std::size_t from, std::size_t to,
                                                           std::string_view name, bool closing) noexcept {
  if (!std::is_constant_evaluated()) {
    // The same search, one backward pass over the bytes that can start a tag.
    for (std::size_t p = prev_tag_byte(text.data(), from, to); p != std::string_view::npos;
         p = prev_tag_byte(text.data(), from, p))
      if (auto t = tag_at(text, p, name, closing); t && t->pos + t->len <= to) return t;
    return std::nullopt;
  }
  for (std::size_t p = to; p > from;) {
    --p;
    const char c = text[p];
    if (c != '<' && c != '\xE2') continue;
    if (auto t = tag_at(text, p, name, closing); t && t->pos + t->len <= to) return t;
  }
  return std::nullopt;
}

[[nodiscard]] constexpr bool is_ascii_space(char c) noexcept {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
}

/// @brief Classifies the text in [from, to) outside the answer block: true when it is
/// only whitespace and markdown fence lines; sets `fence` when a fence was seen and
/// `prose_at` to the first other character.
constexpr void classify_outside(std::string_view text, std::size_t from, std::size_t to, bool& fence,
                                std::optional<std::size_t>& prose_at) noexcept {
  std::size_t p = from;
  while (p < to) {
    const char c = text[p];
    if (is_ascii_space(c)) {
      ++p;
      continue;
    }
    if (to - p >= 3 && text.substr(p, 3) == "```") {
      fence = true;
      p += 3;
      // A language word right after an opening fence ("```json") belongs to the fence.
      while (p < to && !is_ascii_space(text[p]) && text[p] != '<' && text[p] != '`' &&
             text[p] != '\xE2')
        ++p;
      continue;
    }
    if (!prose_at) prose_at = p;
    return;
  }
}

/// @brief What `scan_json_nesting` found.
struct json_nesting {
  std::size_t close = std::string_view::npos;        ///< the bracket that brings the depth back to 0
  std::size_t too_deep_at = std::string_view::npos;  ///< the opening bracket past `max_depth`
  std::size_t stray_close = std::string_view::npos;  ///< a closing bracket at depth 0
};

/// @brief Walks `[from, to)` counting `[`/`{` nesting outside JSON strings (escapes
/// honoured), so that nlohmann::json, which recurses, only sees bounded documents.
/// With `stop_at_balance`, stops at the first bracket that closes the outermost one
/// (`close`); otherwise scans the whole range. Stops at the first bracket past
/// `max_depth` or, with `stop_at_balance`, at a stray closing bracket. Bracket kinds
/// are not paired: the JSON parser reports mismatches with their offset.
[[nodiscard]] constexpr json_nesting scan_json_nesting(std::string_view t, std::size_t from, std::size_t to,
                                                       std::size_t max_depth, bool stop_at_balance) noexcept {
  json_nesting out;
  std::size_t depth = 0;
  bool in_str = false, esc = false;
  for (std::size_t i = from; i < to && i < t.size(); ++i) {
    const char c = t[i];
    if (in_str) {
      if (esc) esc = false;
      else if (c == '\\') esc = true;
      else if (c == '"') in_str = false;
      continue;
    }
    if (c == '"') {
      in_str = true;
    } else if (c == '{' || c == '[') {
      if (++depth > max_depth) {
        out.too_deep_at = i;
        return out;
      }
    } else if (c == '}' || c == ']') {
      if (depth == 0) {
        if (stop_at_balance) {
          out.stray_close = i;
          return out;
        }
        continue;
      }
      if (--depth == 0 && stop_at_balance) {
        out.close = i;
        return out;
      }
    }
  }
  return out;
}

inline void push_warning(std::vector<parse_warning>& w, std::size_t cap, warning_kind k, std::size_t off,
                         std::string msg) {
  if (w.size() < cap) w.push_back(parse_warning{k, off, std::move(msg)});
}

/// @brief Drops a reasoning block: returns where the answer starts (after the LAST
/// `</think>`, everything before it dropped), with a `reasoning_block` warning (or
/// `unopened_think` when no `<think>` precedes it); `parse_errc::unclosed_block` (offset
/// at the tag) when a `<think>` after it never closes; `too_large` (offset 0) beyond
/// `limits.max_input_bytes`. The one reasoning rule of every parser of model answers.
[[nodiscard]] GVLA_INLINE result<std::size_t> skip_reasoning(std::string_view text, std::vector<parse_warning>& w,
                                                        const parse_limits& limits)
#if GVLA_HEADER_BODIES
{
  if (text.size() > limits.max_input_bytes)
    return make_error(parse_errc::too_large,
                      "input is " + std::to_string(text.size()) + " bytes, the limit is " +
                          std::to_string(limits.max_input_bytes),
                      std::size_t{0});
  std::size_t start = 0;
  if (auto close = rfind_tag(text, 0, text.size(), "think", true)) {
    start = close->pos + close->len;
    if (auto open = find_tag(text, 0, close->pos, "think", false))
      push_warning(w, limits.max_warnings, warning_kind::reasoning_block, open->pos,
                   "dropped a reasoning block of " + std::to_string(start - open->pos) + " bytes");
    else
      push_warning(w, limits.max_warnings, warning_kind::unopened_think, close->pos,
                   "dropped " + std::to_string(close->pos) + " bytes before a </think> without <think>");
  }
  if (auto open = find_tag(text, start, text.size(), "think", false))
    return make_error(parse_errc::unclosed_block, "a <think> block is never closed (truncated output?)", open->pos);
  return start;
}
#else
;
#endif

/// @brief The tags `locate_answer` needs, found in one forward pass over the text: the
/// last `</think>` and the first `<think>` (the reasoning rule of `skip_reasoning`), and
/// after that `</think>` (or from the start): the first `<think>` (an unclosed block), the
/// number of `<ans>` tags, the last one and the first `</ans>` after it. The same tags as
/// the separate `find_tag` / `rfind_tag` searches: tags never overlap (each starts with
/// `<` or U+27E8 and holds neither inside), so "before a tag" and "ends before it" agree.
struct answer_tags {
  std::optional<tag_match> last_think_close;
  std::optional<tag_match> first_think_open;  ///< anywhere in the text
  std::optional<tag_match> think_open;        ///< the first after `last_think_close`
  std::size_t ans_opens{0};                   ///< after `last_think_close`
  std::optional<tag_match> last_ans_open;     ///< after `last_think_close`
  std::optional<tag_match> close_after_last;  ///< the first `</ans>` after `last_ans_open`
};

[[nodiscard]] GVLA_INLINE answer_tags scan_answer_tags(std::string_view text) noexcept
#if GVLA_HEADER_BODIES
{
  answer_tags out;
  const std::size_t to = text.size();
  for (std::size_t p = next_tag_byte(text.data(), 0, to); p < to; p = next_tag_byte(text.data(), p + 1, to)) {
    std::size_t q = p + (text[p] == '<' ? 1 : lang_open.size());
    if (q >= to) continue;
    const bool closing = text[q] == '/';
    q += closing ? 1 : 0;
    if (q >= to) continue;
    const char c = ascii_lower(text[q]);
    std::optional<tag_match> t;
    if (c == 't') {
      t = tag_at(text, p, "think", closing);
      if (!t) continue;
      if (closing) {  // everything so far is reasoning
        out.last_think_close = t;
        out.think_open.reset();
        out.ans_opens = 0;
        out.last_ans_open.reset();
        out.close_after_last.reset();
      } else {
        if (!out.first_think_open) out.first_think_open = t;
        if (!out.think_open) out.think_open = t;
      }
    } else if (c == 'a') {
      t = tag_at(text, p, "ans", closing);
      if (!t) continue;
      if (!closing) {
        ++out.ans_opens;
        out.last_ans_open = t;
        out.close_after_last.reset();
      } else if (out.last_ans_open && !out.close_after_last) {
        out.close_after_last = t;
      }
    } else {
      continue;
    }
    p = t->pos + t->len - 1;  // a tag's bytes hold no other tag start
  }
  return out;
}
#else
;
#endif

/// @brief One line of a text: `[begin, end)` without the newline (and a final `\r`).
struct line_span {
  std::size_t begin;
  std::size_t end;
};

/// @brief The lines of `[from, to)` (`\n` or `\r\n` separated).
[[nodiscard]] GVLA_INLINE std::vector<line_span> split_lines(std::string_view text, std::size_t from, std::size_t to)
#if GVLA_HEADER_BODIES
{
  std::vector<line_span> lines;
  std::size_t p = from;
  while (p < to) {
    std::size_t e = p;
    while (e < to && text[e] != '\n') ++e;
    std::size_t ee = e;
    if (ee > p && text[ee - 1] == '\r') --ee;
    lines.push_back({p, ee});
    p = e + 1;
  }
  return lines;
}
#else
;
#endif

/// @brief Skips ASCII whitespace and U+00A0 / U+3000 in `[p, to)`.
[[nodiscard]] GVLA_INLINE std::size_t skip_space(std::string_view t, std::size_t p, std::size_t to) noexcept
#if GVLA_HEADER_BODIES
{
  while (p < to) {
    if (is_ascii_space(t[p])) ++p;
    else if (to - p >= 2 && t.substr(p, 2) == "\xC2\xA0") p += 2;
    else if (to - p >= 3 && t.substr(p, 3) == "\xE3\x80\x80") p += 3;
    else break;
  }
  return p;
}
#else
;
#endif

/// @brief Trims whitespace and markdown emphasis (`*`, `_`, backticks) at both ends of `[b, e)`.
[[nodiscard]] GVLA_INLINE std::pair<std::size_t, std::size_t> trim_decor(std::string_view t, std::size_t b, std::size_t e) noexcept
#if GVLA_HEADER_BODIES
{
  for (;;) {
    b = skip_space(t, b, e);
    if (b < e && (t[b] == '*' || t[b] == '_' || t[b] == '`')) {
      ++b;
      continue;
    }
    break;
  }
  while (e > b && (is_ascii_space(t[e - 1]) || t[e - 1] == '*' || t[e - 1] == '_' || t[e - 1] == '`')) --e;
  return {b, e};
}
#else
;
#endif

/// @brief Matches `label` (ASCII case-insensitive) at `p`, then optional emphasis, then `:`
/// or U+FF1A; returns the position after the colon. `exact` is false on a case difference.
[[nodiscard]] GVLA_INLINE std::optional<std::size_t> match_label(std::string_view t, std::size_t p, std::size_t to,
                                                            std::string_view label, bool& exact) noexcept
#if GVLA_HEADER_BODIES
{
  if (!match_icase(t.substr(0, to), p, label, exact)) return std::nullopt;
  std::size_t q = p + label.size();
  while (q < to && (t[q] == '*' || t[q] == '_' || t[q] == ' ')) ++q;
  if (q < to && t[q] == ':') return q + 1;
  if (to - q >= 3 && t.substr(q, 3) == "\xEF\xBC\x9A") return q + 3;
  return std::nullopt;
}
#else
;
#endif

/// @brief The matching `}` of the `{` at `p` (outside JSON strings), or npos.
[[nodiscard]] constexpr std::size_t match_brace(std::string_view t, std::size_t p, std::size_t to,
                                                std::size_t max_depth) noexcept {
  const json_nesting n = scan_json_nesting(t, p, to, max_depth, true);
  return n.close != std::string_view::npos && t[n.close] == '}' ? n.close : std::string_view::npos;
}

}  // namespace text

/// @brief Finds the answer body in a model's text.
///
/// Drops a reasoning block (everything up to the LAST `</think>`, with or without an
/// opening `<think>`), takes the LAST `<ans>` (or `⟨ans⟩`, any letter case) after it and
/// the first closing `</ans>` / `⟨/ans⟩` after that, and drops markdown code fences
/// just inside the tags. Every tolerated deviation is appended to `warnings`.
///
/// @param[in] text the model's whole output (UTF-8; any bytes are safe).
/// @param[out] warnings appended to (not cleared), at most `limits.max_warnings` in total.
/// @param[in] limits only `max_input_bytes` and `max_warnings` are used here.
/// @return the body's byte range in `text`, or
///  - `parse_errc::too_large` (offset 0) when `text` is longer than `limits.max_input_bytes`;
///  - `parse_errc::no_answer_block` when there is no opening tag after the reasoning
///    (offset: where the search started), also when a `<think>` is never closed;
///  - `parse_errc::unclosed_block` when the last opening tag has no closing tag (offset at that tag).
///
/// Example: `locate_answer("<think>hm</think> Sure: <ans>[1]</ans>", w)` gives the range of `[1]`,
/// with warnings `reasoning_block` and `prose_around_answer`.
[[nodiscard]] GVLA_INLINE result<answer_block> locate_answer(std::string_view text, std::vector<parse_warning>& warnings,
                                                        const parse_limits& limits = {})
#if GVLA_HEADER_BODIES
{
  const std::size_t cap = limits.max_warnings;
  if (text.size() > limits.max_input_bytes)
    return make_error(parse_errc::too_large,
                      "input is " + std::to_string(text.size()) + " bytes, the limit is " +
                          std::to_string(limits.max_input_bytes),
                      std::size_t{0});
  // skip_reasoning's rules and the answer tags, from one pass over the text.
  const text::answer_tags tags = text::scan_answer_tags(text);
  std::size_t start = 0;
  if (const auto& close = tags.last_think_close) {
    start = close->pos + close->len;
    const auto& open = tags.first_think_open;
    if (open && open->pos < close->pos)
      text::push_warning(warnings, cap, warning_kind::reasoning_block, open->pos,
                         "dropped a reasoning block of " + std::to_string(start - open->pos) + " bytes");
    else
      text::push_warning(warnings, cap, warning_kind::unopened_think, close->pos,
                         "dropped " + std::to_string(close->pos) + " bytes before a </think> without <think>");
  }
  if (tags.think_open)  // an unclosed <think>: no answer block can follow
    return make_error(parse_errc::no_answer_block, "a <think> block is never closed (truncated output?)",
                      tags.think_open->pos);

  const auto open = tags.last_ans_open;
  if (!open) return make_error(parse_errc::no_answer_block, "no <ans> tag in the answer", start);
  if (tags.ans_opens > 1)
    text::push_warning(warnings, cap, warning_kind::several_answer_blocks, open->pos,
                         "several <ans> blocks; the last one is used");
  const std::size_t body_begin = open->pos + open->len;
  const auto close = tags.close_after_last;
  if (!close) return make_error(parse_errc::unclosed_block, "<ans> is never closed", open->pos);
  if (open->angle || close->angle)
    text::push_warning(warnings, cap, warning_kind::angle_bracket_tags, open->angle ? open->pos : close->pos,
                         "the U+27E8/U+27E9 angle-bracket form of the tags");
  if (!open->exact || !close->exact)
    text::push_warning(warnings, cap, warning_kind::case_normalised, open->exact ? close->pos : open->pos,
                         "answer tag in another letter case");

  // Text around the block: fences are fine (warned), anything else is prose.
  bool fence = false;
  std::optional<std::size_t> prose_at;
  text::classify_outside(text, start, open->pos, fence, prose_at);
  const std::optional<std::size_t> prose_before = prose_at;
  text::classify_outside(text, close->pos + close->len, text.size(), fence, prose_at);
  if (prose_at)
    text::push_warning(warnings, cap, warning_kind::prose_around_answer, *prose_at,
                         prose_before ? "text before the answer block" : "text after the answer block");
  std::optional<std::size_t> fence_at;
  if (fence) fence_at = open->pos;

  // Fences inside the tags: "<ans>```json\n[...]\n```</ans>".
  std::size_t b = body_begin, e = close->pos;
  while (b < e && text::is_ascii_space(text[b])) ++b;
  if (e - b >= 3 && text.substr(b, 3) == "```") {
    if (!fence_at) fence_at = b;
    b += 3;
    while (b < e && text[b] != '\n' && !text::is_ascii_space(text[b]) && text[b] != '[' && text[b] != '(') ++b;
  } else {
    b = body_begin;
  }
  std::size_t t = e;
  while (t > b && text::is_ascii_space(text[t - 1])) --t;
  if (t - b >= 3 && text.substr(t - 3, 3) == "```") {
    if (!fence_at) fence_at = t - 3;
    e = t - 3;
  }
  if (fence_at) text::push_warning(warnings, cap, warning_kind::code_fence, *fence_at, "markdown code fence dropped");
  return answer_block{b, e};
}
#else
;
#endif

/// @brief A tolerant scanner over `[begin, end)` of `text` (the answer body).
///
/// Whitespace between tokens (ASCII, U+3000 ideographic space, U+00A0 no-break space)
/// is skipped by every token function. Punctuation matches its full-width variant
/// (U+FF01..U+FF5E, e.g. U+FF0C comma, U+FF08/U+FF09 parens, U+FF3B/U+FF3D brackets).
/// Numbers are parsed with `std::from_chars` (locale-free) on an ASCII copy of the
/// token, so a leading `+`, a leading `.5`, a trailing `5.`, exponents, U+2212 minus and
/// full-width digits are accepted; `nan`, `inf`, hex and tokens longer than
/// `max_number_chars` are `bad_number`.
///
/// Every tolerated deviation is appended to the caller's `warnings` (at most
/// `max_warnings` in total) with its byte offset into `text`. The scanner does not own
/// `text` or `warnings`; both must outlive it. Not thread-safe (one parse, one thread).
class text_scanner {
 public:
  /// @brief Longest number token accepted, in characters.
  static constexpr std::size_t max_number_chars = 64;

  /// @pre `begin <= end <= text.size()`.
  text_scanner(std::string_view text, std::size_t begin, std::size_t end, std::vector<parse_warning>& warnings,
               std::size_t max_warnings = parse_limits{}.max_warnings) noexcept
      : text_(text), pos_(begin), end_(end), warnings_(&warnings), max_warnings_(max_warnings) {}

  /// @brief Current byte offset into the original text.
  [[nodiscard]] std::size_t offset() const noexcept { return pos_; }
  /// @brief End of the scanned range.
  [[nodiscard]] std::size_t end() const noexcept { return end_; }
  /// @brief The whole original text.
  [[nodiscard]] std::string_view text() const noexcept { return text_; }
  /// @brief Moves to `pos`. @pre `pos <= end()`.
  void seek(std::size_t pos) noexcept { pos_ = pos < end_ ? pos : end_; }
  /// @brief The remaining raw bytes (no whitespace skipped).
  [[nodiscard]] std::string_view rest() const noexcept { return text_.substr(pos_, end_ - pos_); }

  /// @brief True when only whitespace is left (skips it).
  [[nodiscard]] bool at_end() {
    skip_space();
    return pos_ >= end_;
  }

  /// @brief Skips whitespace; returns true when any was skipped. Warns on U+3000 / U+00A0.
  bool skip_space() {
    const std::size_t start = pos_;
    while (pos_ < end_) {
      const char c = text_[pos_];
      if (text::is_ascii_space(c)) {
        ++pos_;
      } else if (c == '\xE3' && raw_is(pos_, "\xE3\x80\x80")) {
        warn(warning_kind::fullwidth_punctuation, pos_, "U+3000 ideographic space");
        pos_ += 3;
      } else if (c == '\xC2' && raw_is(pos_, "\xC2\xA0")) {
        warn(warning_kind::extra_whitespace, pos_, "U+00A0 no-break space");
        pos_ += 2;
      } else {
        break;
      }
    }
    return pos_ != start;
  }

  /// @brief The ASCII punctuation at the current position (after whitespace), mapping
  /// full-width forms, with its byte length; `nullopt` at the end or on other bytes.
  [[nodiscard]] std::optional<char> peek_punct(std::size_t* len = nullptr) {
    skip_space();
    if (pos_ >= end_) return std::nullopt;
    const char c = text_[pos_];
    if (static_cast<unsigned char>(c) < 0x80) {
      if (len) *len = 1;
      return c;
    }
    if (auto f = fullwidth_at(pos_)) {
      if (len) *len = 3;
      return *f;
    }
    return std::nullopt;
  }

  /// @brief True when the next token is `ascii_punct` (or its full-width variant); consumes nothing.
  [[nodiscard]] bool peek(char ascii_punct) {
    const auto c = peek_punct();
    return c && *c == ascii_punct;
  }

  /// @brief Consumes `ascii_punct` (or its full-width variant, with a warning) when it is next.
  bool consume(char ascii_punct) {
    std::size_t len = 0;
    const auto c = peek_punct(&len);
    if (!c || *c != ascii_punct) return false;
    if (len == 3) warn(warning_kind::fullwidth_punctuation, pos_, std::string("full-width '") + ascii_punct + "'");
    pos_ += len;
    return true;
  }

  /// @brief Consumes the tag `<name>` / `</name>` (also `⟨name⟩`, any letter case) when next.
  bool consume_tag(std::string_view name, bool closing) {
    skip_space();
    const auto t = text::tag_at(text_.substr(0, end_), pos_, name, closing);
    if (!t) return false;
    if (t->angle) warn(warning_kind::angle_bracket_tags, pos_, "U+27E8/U+27E9 tag");
    if (!t->exact) warn(warning_kind::case_normalised, pos_, "tag in another letter case");
    pos_ += t->len;
    return true;
  }

  /// @brief True when a number may start here (sign, digit or '.'), after whitespace.
  [[nodiscard]] bool peek_number() {
    skip_space();
    if (pos_ >= end_) return false;
    const char c = text_[pos_];
    if ((c >= '0' && c <= '9') || c == '.' || c == '+' || c == '-') return true;
    if (raw_is(pos_, "\xE2\x88\x92")) return true;
    if (auto f = fullwidth_at(pos_)) return (*f >= '0' && *f <= '9') || *f == '.' || *f == '+' || *f == '-';
    return false;
  }

  /// @brief Parses a number (see the class doc for the accepted forms).
  /// @return the value, or `parse_errc::bad_number` (offset at the token; `unexpected_end`
  /// when nothing is left).
  [[nodiscard]] result<double> number() {
    skip_space();
    const std::size_t start = pos_;
    if (pos_ >= end_) return make_error(parse_errc::unexpected_end, "expected a number", pos_);
    std::array<char, max_number_chars + 1> buf{};
    std::size_t n = 0;
    bool digits_int = false, digits_frac = false, dot = false, expo = false;
    auto put = [&](char c) {
      if (n < buf.size()) buf[n] = c;
      ++n;
    };
    // Reads one logical character (ASCII, full-width, U+2212) into `c`, returning its byte length.
    auto look = [&](std::size_t p, char& c) -> std::size_t {
      if (p >= end_) return 0;
      const char r = text_[p];
      if (static_cast<unsigned char>(r) < 0x80) {
        c = r;
        return 1;
      }
      if (raw_is(p, "\xE2\x88\x92")) {
        c = '\x01';  // U+2212, handled as '-'
        return 3;
      }
      if (auto f = fullwidth_at(p); f && ((*f >= '0' && *f <= '9') || *f == '.' || *f == '+' || *f == '-' ||
                                          *f == 'e' || *f == 'E')) {
        c = static_cast<char>(*f | '\x80');  // marked full-width; unmarked below
        return 3;
      }
      return 0;
    };
    auto plain = [](char c) { return static_cast<char>(c & '\x7F'); };
    char c = 0;
    std::size_t len = look(pos_, c);
    bool fullwidth_seen = false;
    auto note_fw = [&](std::size_t l) {
      if (l == 3 && c != '\x01') fullwidth_seen = true;
    };
    // sign
    if (len && (plain(c) == '+' || plain(c) == '-' || c == '\x01')) {
      if (c == '\x01') {
        warn(warning_kind::unicode_minus, pos_, "U+2212 minus sign");
        put('-');
      } else if (plain(c) == '+') {
        warn(warning_kind::plus_sign, pos_, "leading '+'");
      } else {
        put('-');
      }
      note_fw(len);
      pos_ += len;
      len = look(pos_, c);
    }
    while (len && plain(c) >= '0' && plain(c) <= '9') {
      note_fw(len);
      put(plain(c));
      digits_int = true;
      pos_ += len;
      len = look(pos_, c);
    }
    if (len && plain(c) == '.') {
      note_fw(len);
      dot = true;
      const std::size_t dot_at = pos_;
      put('.');
      pos_ += len;
      len = look(pos_, c);
      while (len && plain(c) >= '0' && plain(c) <= '9') {
        note_fw(len);
        put(plain(c));
        digits_frac = true;
        pos_ += len;
        len = look(pos_, c);
      }
      if (!digits_int && digits_frac) warn(warning_kind::leading_dot, start, "number with a leading '.'");
      if (digits_int && !digits_frac) warn(warning_kind::trailing_dot, dot_at, "number with a trailing '.'");
    }
    if (!digits_int && !digits_frac) {
      pos_ = start;
      return make_error(parse_errc::bad_number, "expected a number", start);
    }
    if (len && (plain(c) == 'e' || plain(c) == 'E')) {
      // An exponent only when digits follow ("2e-3"); otherwise the 'e' is not ours.
      std::size_t q = pos_ + len;
      char d = 0;
      std::size_t l2 = look(q, d);
      std::string sign;
      if (l2 && (plain(d) == '+' || plain(d) == '-' || d == '\x01')) {
        sign = (plain(d) == '+') ? "+" : "-";
        q += l2;
        l2 = look(q, d);
      }
      if (l2 && plain(d) >= '0' && plain(d) <= '9') {
        expo = true;
        warn(warning_kind::exponent, pos_, "number with an exponent");
        note_fw(len);
        put('e');
        if (sign == "-") put('-');
        pos_ = q;
        len = l2;
        c = d;
        while (len && plain(c) >= '0' && plain(c) <= '9') {
          note_fw(len);
          put(plain(c));
          pos_ += len;
          len = look(pos_, c);
        }
      }
    }
    if (len && ((plain(c) >= 'a' && plain(c) <= 'z') || (plain(c) >= 'A' && plain(c) <= 'Z') || plain(c) == '_' ||
                plain(c) == '.')) {
      const std::size_t at = pos_;
      pos_ = start;
      return make_error(parse_errc::bad_number, "unexpected character in a number", at);
    }
    if (n > max_number_chars) {
      pos_ = start;
      return make_error(parse_errc::bad_number, "number longer than 64 characters", start);
    }
    if (fullwidth_seen) warn(warning_kind::fullwidth_punctuation, start, "full-width characters in a number");
    if (!dot && !expo) warn(warning_kind::integer_value, start, "integer where a decimal was expected");
    double v = 0.0;
    const auto [ptr, ec] = std::from_chars(buf.data(), buf.data() + n, v, std::chars_format::general);
    if (ec != std::errc() || ptr != buf.data() + n || !std::isfinite(v)) {
      pos_ = start;
      return make_error(parse_errc::bad_number, "number does not fit a double", start);
    }
    return v;
  }

  /// @brief Parses a quoted string when one is next: `"..."`, `'...'`, `“...”`, `‘...’`
  /// (backslash escapes `\"`, `\'`, `\\`). Returns `nullopt` when no quote is next.
  /// @return the unescaped content, or `parse_errc::unclosed_block` (offset at the opening
  /// quote) when it never closes, or `too_large` when longer than `max_chars`.
  [[nodiscard]] std::optional<result<std::string>> quoted(std::size_t max_chars = 1024) {
    skip_space();
    if (pos_ >= end_) return std::nullopt;
    const std::size_t start = pos_;
    std::string_view close;
    std::size_t open_len = 1;
    if (text_[pos_] == '"') {
      close = "\"";
    } else if (text_[pos_] == '\'') {
      close = "'";
    } else if (raw_is(pos_, "\xE2\x80\x9C")) {  // U+201C -> U+201D
      close = "\xE2\x80\x9D";
      open_len = 3;
    } else if (raw_is(pos_, "\xE2\x80\x98")) {  // U+2018 -> U+2019
      close = "\xE2\x80\x99";
      open_len = 3;
    } else {
      return std::nullopt;
    }
    std::string out;
    std::size_t p = pos_ + open_len;
    while (p < end_) {
      if (text_[p] == '\\' && p + 1 < end_) {
        out.push_back(text_[p + 1]);
        p += 2;
      } else if (raw_is(p, close)) {
        pos_ = p + close.size();
        return result<std::string>(std::move(out));
      } else {
        out.push_back(text_[p]);
        ++p;
      }
      if (out.size() > max_chars)
        return result<std::string>(make_error(parse_errc::too_large, "quoted string too long", start));
    }
    return result<std::string>(make_error(parse_errc::unclosed_block, "quote never closed", start));
  }

  /// @brief Appends a warning (respecting the cap).
  void warn(warning_kind kind, std::size_t offset, std::string message) {
    text::push_warning(*warnings_, max_warnings_, kind, offset, std::move(message));
  }

  /// @brief True when the raw bytes at `p` are `s`.
  [[nodiscard]] bool raw_is(std::size_t p, std::string_view s) const noexcept {
    return p <= end_ && end_ - p >= s.size() && text_.substr(p, s.size()) == s;
  }

  /// @brief The ASCII character of the full-width form (U+FF01..U+FF5E) at `p`, if any.
  [[nodiscard]] std::optional<char> fullwidth_at(std::size_t p) const noexcept {
    if (p > end_ || end_ - p < 3) return std::nullopt;
    const auto b0 = static_cast<unsigned char>(text_[p]);
    const auto b1 = static_cast<unsigned char>(text_[p + 1]);
    const auto b2 = static_cast<unsigned char>(text_[p + 2]);
    if (b0 != 0xEF) return std::nullopt;
    // U+FF01..U+FF3F = EF BC 81..BF; U+FF40..U+FF5E = EF BD 80..9E.
    if (b1 == 0xBC && b2 >= 0x81 && b2 <= 0xBF) return static_cast<char>(0x21 + (b2 - 0x81));
    if (b1 == 0xBD && b2 >= 0x80 && b2 <= 0x9E) return static_cast<char>(0x60 + (b2 - 0x80));
    return std::nullopt;
  }

 private:
  std::string_view text_;
  std::size_t pos_{0};
  std::size_t end_{0};
  std::vector<parse_warning>* warnings_;
  std::size_t max_warnings_;
};

/// @brief The pieces of the canonical answer forms shared by the path and the ASM
/// grammars and by their strict parsers (one definition, so a grammar and its strict
/// parser cannot drift apart).
///
/// ```
/// decimal   ::= "0." [0-9]{1,3} | "1." "0"{1,3}          (a number in [0, 1], 1 to 3 decimals)
/// sep       ::= "," " "?                                   (between items)
/// preamble  ::= "<think>"? [^<]{0,N} "</think>" "\n"{0,2}  (the reasoning variants only)
/// ```
/// The preamble's opening tag is optional because many reasoning chat templates
/// (DeepSeek-R1 and its distillations, QwQ) open `<think>` in the prompt, so the model's
/// own output starts inside the thought. The thought may hold any character but `<`,
/// counted in Unicode code points as llama.cpp counts them (the text must be valid UTF-8).
namespace canonical {

/// @brief Most decimals of a canonical number.
inline constexpr std::size_t max_decimals = 3;
/// @brief Default bound on the reasoning preamble, in code points.
inline constexpr std::size_t default_max_reasoning_chars = 8192;

/// @brief `s` as a GBNF string literal (`"`, `\` escaped; the vocabulary has no control characters).
[[nodiscard]] GVLA_INLINE std::string gbnf_literal(std::string_view s)
#if GVLA_HEADER_BODIES
{
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}
#else
;
#endif

/// @brief The GBNF rules `num`, `sep` (and, with `max_reasoning_chars`, `think`), one per line.
[[nodiscard]] GVLA_INLINE std::string gbnf_common_rules(std::optional<std::size_t> max_reasoning_chars)
#if GVLA_HEADER_BODIES
{
  std::string g;
  g += "num ::= \"0.\" [0-9]{1," + std::to_string(max_decimals) + "} | \"1.\" \"0\"{1," + std::to_string(max_decimals) + "}\n";
  g += "sep ::= \",\" \" \"?\n";
  if (max_reasoning_chars)
    g += "think ::= \"<think>\"? [^<]{0," + std::to_string(*max_reasoning_chars) + "} \"</think>\" \"\\n\"{0,2}\n";
  return g;
}
#else
;
#endif

/// @brief What a strict matcher found wrong, at a byte offset.
struct mismatch {
  parse_errc code{parse_errc::unexpected_character};
  std::size_t offset{0};
  std::string message;
};

/// @brief Matches a canonical decimal at `p`; on success moves `p` past it and stores the value.
[[nodiscard]] GVLA_INLINE std::optional<mismatch> match_decimal(std::string_view t, std::size_t& p, double& value)
#if GVLA_HEADER_BODIES
{
  const std::size_t b = p;
  auto digit = [&](std::size_t q) { return q < t.size() && t[q] >= '0' && t[q] <= '9'; };
  if (!digit(p) && !(p < t.size() && (t[p] == '-' || t[p] == '+' || t[p] == '.')))
    return mismatch{parse_errc::bad_number, b, "strict: expected a number 0.d to 0.ddd or 1.0 to 1.000"};
  // Classify the token as the tolerant reader would see it, for a precise message.
  std::size_t q = p;
  if (t[q] == '-' || t[q] == '+') ++q;
  std::size_t int_digits = 0, frac_digits = 0;
  while (digit(q)) ++q, ++int_digits;
  const bool dot = q < t.size() && t[q] == '.';
  if (dot) {
    ++q;
    while (digit(q)) ++q, ++frac_digits;
  }
  const bool signed_ = t[p] == '-' || t[p] == '+';
  const bool shape_ok = !signed_ && int_digits == 1 && dot && frac_digits >= 1;
  if (!shape_ok) {
    if (signed_ && t[p] == '-')
      return mismatch{parse_errc::value_out_of_range, b, "strict: a negative number (the range is [0, 1])"};
    return mismatch{parse_errc::bad_number, b, "strict: a number must be written 0.d to 0.ddd or 1.0 to 1.000"};
  }
  if (frac_digits > max_decimals)
    return mismatch{parse_errc::bad_number, b, "strict: more than 3 decimals"};
  if (t[p] != '0') {
    bool zeros = t[p] == '1';
    for (std::size_t k = p + 2; k < q; ++k) zeros = zeros && t[k] == '0';
    if (!zeros) return mismatch{parse_errc::value_out_of_range, b, "strict: a number above 1 (the range is [0, 1])"};
  }
  std::uint32_t m = 0;
  for (std::size_t k = p + 2; k < q; ++k) m = m * 10 + static_cast<std::uint32_t>(t[k] - '0');
  static constexpr double pow10[] = {1e0, 1e1, 1e2, 1e3};
  value = t[p] == '1' ? 1.0 : static_cast<double>(m) / pow10[frac_digits];
  p = q;
  return std::nullopt;
}
#else
;
#endif

/// @brief Matches `sep` at `p` (moves past it); false when no comma is there.
[[nodiscard]] constexpr bool match_sep(std::string_view t, std::size_t& p) noexcept {
  if (p >= t.size() || t[p] != ',') return false;
  ++p;
  if (p < t.size() && t[p] == ' ') ++p;
  return true;
}

/// @brief Matches the literal `lit` at `p` (moves past it), or a mismatch at the first differing byte.
[[nodiscard]] GVLA_INLINE std::optional<mismatch> match_literal(std::string_view t, std::size_t& p, std::string_view lit)
#if GVLA_HEADER_BODIES
{
  for (std::size_t k = 0; k < lit.size(); ++k) {
    if (p + k >= t.size())
      return mismatch{parse_errc::unexpected_end, t.size(), "strict: the answer ends; expected \"" + std::string(lit) + "\""};
    if (t[p + k] != lit[k])
      return mismatch{parse_errc::unexpected_character, p + k, "strict: expected \"" + std::string(lit) + "\""};
  }
  p += lit.size();
  return std::nullopt;
}
#else
;
#endif

/// @brief Matches the reasoning preamble at `p` when the text has one (a `</think>`
/// anywhere); moves `p` past it. No `</think>`: nothing to match, `p` unchanged.
[[nodiscard]] GVLA_INLINE std::optional<mismatch> match_preamble(std::string_view t, std::size_t& p, std::size_t max_chars)
#if GVLA_HEADER_BODIES
{
  constexpr std::string_view open = "<think>", close = "</think>";
  std::size_t q = p;
  if (t.substr(q, open.size()) == open) q += open.size();
  else if (t.find(close, p) == std::string_view::npos) return std::nullopt;
  std::size_t chars = 0;
  while (q < t.size() && t[q] != '<') {
    const auto c = static_cast<unsigned char>(t[q]);
    std::size_t len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
    bool ok = len > 0 && q + len <= t.size();
    for (std::size_t k = 1; ok && k < len; ++k) ok = (static_cast<unsigned char>(t[q + k]) & 0xC0) == 0x80;
    if (ok && len > 1) {  // no overlong forms, surrogates or values past U+10FFFF
      std::uint32_t cp = c & (0xFFu >> (len + 1));
      for (std::size_t k = 1; k < len; ++k) cp = (cp << 6) | (static_cast<unsigned char>(t[q + k]) & 0x3Fu);
      static constexpr std::uint32_t least[] = {0, 0, 0x80, 0x800, 0x10000};
      ok = cp >= least[len] && cp <= 0x10FFFF && !(cp >= 0xD800 && cp <= 0xDFFF);
    }
    if (!ok) return mismatch{parse_errc::unexpected_character, q, "strict: the reasoning is not valid UTF-8"};
    if (++chars > max_chars)
      return mismatch{parse_errc::too_large, q,
                      "strict: reasoning longer than " + std::to_string(max_chars) + " characters"};
    q += len;
  }
  if (auto m = match_literal(t, q, close)) {
    m->message = "strict: the reasoning may hold no '<' and must end with </think>";
    return m;
  }
  for (int k = 0; k < 2 && q < t.size() && t[q] == '\n'; ++k) ++q;
  p = q;
  return std::nullopt;
}
#else
;
#endif

}  // namespace canonical

}  // namespace gvla
