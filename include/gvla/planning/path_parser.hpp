// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The 3DAgent path parser: a model's answer text to the steps of its path
/// (points in normalised workspace coordinates and gripper actions, in order), or a
/// precise error with a code and a byte offset the model can be told about.
///
/// Accepted syntax of the answer body (see `locate_answer` for what surrounds it):
/// ```
/// body   := "[" [item ("," item)*] "]"          (outer brackets missing: warning unwrapped_list)
/// item   := tuple | action
/// tuple  := "(" number "," number "," number ")" ("[x, y, z]": warning square_tuple)
/// action := "<action>" name "</action>"           (also ⟨action⟩...⟨/action⟩)
/// name   := "Open Gripper" | "Close Gripper" | "Grasp"   (any letter case and spacing)
/// ```
/// Tolerated, each with a warning at its byte offset: a reasoning block before the
/// answer (with or without `<think>`; numbers and gripper words in it never reach the
/// path), prose and code fences around the answer, several answer blocks (the last
/// wins), `⟨ans⟩`/`⟨action⟩` angle brackets, the paper's double comma
/// `(0.23, 0.24, ,0.11)`, trailing commas, `[x, y, z]` tuples, newlines anywhere
/// between tokens, full-width punctuation, U+2212 minus, integers, exponents, a
/// leading `+` or `.`, and action names in another case / with odd spacing.
///
/// Errors (`gvla::parse_errc`, offset into the original text): `no_answer_block`,
/// `unclosed_block` (an `<ans>` or `<action>` never closed), `empty_answer`,
/// `bad_tuple` (not exactly 3 numbers, a wrong or missing closing bracket),
/// `bad_number` (a token in a tuple that is not a number), `unknown_action`,
/// `unexpected_character` (anything else out of place), `unexpected_end`,
/// `too_large` (input over `limits.max_input_bytes`, default 1 MiB), `too_many_items`
/// (more than `limits.max_items` steps, default 4096).
///
/// Bounds: the parser is a single left-to-right pass with no recursion (the grammar
/// has a fixed depth of two brackets, so deep nesting is a `bad_tuple` at the third
/// bracket, never a stack), linear in the input size; the warnings list is
/// capped at `limits.max_warnings`.
///
/// Thread-safety: pure functions.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/text/answer.hpp"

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
#include <vector>

namespace gvla {

/// @brief The bounds of the canonical path answer: what `path_gbnf` admits and what
/// `parse_path` accepts in strict mode (the same definition feeds both).
struct path_form {
  std::size_t max_points{vocabulary::default_max_points};  ///< points in a path, 1..max_points (the paper: 20)
  std::size_t max_action_run{3};                           ///< actions in a row, at most
  bool reasoning{false};  ///< admit the reasoning preamble (`canonical::match_preamble`) before `<ans>`
  std::size_t max_reasoning_chars{canonical::default_max_reasoning_chars};  ///< its bound, code points

  /// @brief Nothing, or `planning_errc::invalid_settings` when no answer could meet the form
  /// (`max_points` 0). `path_gbnf` and the schema functions take a valid form (@pre).
  [[nodiscard]] result<void> validate() const {
    if (max_points < 1)
      return setting_error(planning_errc::invalid_settings, "path_form::max_points", "must be >= 1", max_points);
    return {};
  }
};

/// @brief Settings of the path parser.
struct path_parse_settings {
  parse_limits limits{};
  /// When true, the **whole text** must be a canonical answer, exactly the language of
  /// `path_gbnf(form)`; anything else is an error at the first byte that deviates:
  /// ```
  /// text  ::= [preamble] "<ans>[" steps "]</ans>"            (preamble only with form.reasoning)
  /// steps ::= item (sep item)*   with 1..form.max_points points and at most
  ///                              form.max_action_run actions in a row
  /// item  ::= "(" num sep num sep num ")" | "<action>" ("Open Gripper" | "Close Gripper" | "Grasp") "</action>"
  /// num   ::= "0." [0-9]{1,3} | "1." "0"{1,3}
  /// sep   ::= "," " "?
  /// ```
  /// No other whitespace (no tab, CR, newline, leading or trailing space), no prose, no
  /// sign, no value outside [0, 1], no fourth decimal. Codes: `value_out_of_range` (a
  /// negative number or one above 1), `bad_number` (another number shape, a fourth
  /// decimal), `too_many_items` (past max_points points or max_action_run actions in a
  /// row), `too_large` (the preamble's bound), `unexpected_end`, else
  /// `unexpected_character`; a text the tolerant parser rejects keeps its error.
  bool strict{false};
  path_form form{};  ///< the canonical form strict mode checks

  /// @brief Nothing, or `planning_errc::invalid_settings` naming the field: the limits'
  /// `max_input_bytes`, `max_depth`, `max_items` must be >= 1 (`strict` has no bad value).
  [[nodiscard]] result<void> validate() const {
    if (auto ok = form.validate(); !ok) return ok;
    return limits.validate(planning_errc::invalid_settings, "path_parse_settings::limits");
  }
};

/// @brief A parsed path answer.
struct parsed_path {
  unit_path steps;                      ///< points and actions, in answer order
  std::vector<parse_warning> warnings;  ///< every tolerated deviation, in the order found
  answer_block block{};                 ///< where the answer body was
};

namespace detail {
using text::find_tag;
using text::is_ascii_space;
using text::match_icase;

/// @brief The action named by `raw` (the text between the action tags), tolerant of
/// case and spacing; warns through `sc` at `at`.
[[nodiscard]] GVLA_INLINE std::optional<gripper_action> match_action(std::string_view raw, std::size_t at, text_scanner& sc)
#if GVLA_HEADER_BODIES
{
  // Words split on ASCII whitespace, '_' and '-'.
  std::array<std::string_view, 4> words{};
  std::size_t nw = 0;
  bool odd_space = false;
  std::size_t i = 0;
  while (i < raw.size()) {
    while (i < raw.size() && (is_ascii_space(raw[i]) || raw[i] == '_' || raw[i] == '-')) ++i;
    const std::size_t b = i;
    while (i < raw.size() && !(is_ascii_space(raw[i]) || raw[i] == '_' || raw[i] == '-')) ++i;
    if (i > b) {
      if (nw == words.size()) return std::nullopt;
      words[nw++] = raw.substr(b, i - b);
    }
  }
  if (nw == 0) return std::nullopt;
  // Canonical spacing: words separated by exactly one ' ', nothing around.
  {
    std::size_t len = nw - 1;
    for (std::size_t k = 0; k < nw; ++k) len += words[k].size();
    odd_space = len != raw.size();
    if (!odd_space)
      for (char c : raw)
        if (c != ' ' && (is_ascii_space(c) || c == '_' || c == '-')) odd_space = true;
  }
  auto lower_eq = [](std::string_view a, std::string_view b, bool& exact) {
    return match_icase(a, 0, b, exact) && a.size() == b.size();
  };
  for (std::size_t a = 0; a < vocabulary::action_names.size(); ++a) {
    const std::string_view canon = vocabulary::action_names[a];
    // Split the canonical name into its words.
    std::array<std::string_view, 2> cw{};
    std::size_t nc = 0;
    if (const auto sp = canon.find(' '); sp != std::string_view::npos) {
      cw[0] = canon.substr(0, sp);
      cw[1] = canon.substr(sp + 1);
      nc = 2;
    } else {
      cw[0] = canon;
      nc = 1;
    }
    bool exact_all = true, exact = true;
    bool hit = false, joined = false;
    if (nw == nc) {
      hit = true;
      for (std::size_t k = 0; k < nc && hit; ++k) {
        hit = lower_eq(words[k], cw[k], exact);
        exact_all = exact_all && exact;
      }
    } else if (nw == 1 && nc == 2) {
      // "CloseGripper": the words run together.
      std::string j(cw[0]);
      j += cw[1];
      hit = lower_eq(words[0], j, exact);
      exact_all = exact;
      joined = hit;
    }
    if (!hit) continue;
    if (joined) sc.warn(warning_kind::missing_whitespace, at, "action words run together");
    else if (odd_space) sc.warn(warning_kind::extra_whitespace, at, "odd spacing in the action name");
    if (!exact_all) sc.warn(warning_kind::case_normalised, at, "action name in another letter case");
    return static_cast<gripper_action>(a);
  }
  return std::nullopt;
}
#else
;
#endif

/// @brief Consumes a run of commas; returns how many. Warns `double_comma` for two or more.
GVLA_INLINE std::size_t eat_commas(text_scanner& sc)
#if GVLA_HEADER_BODIES
{
  std::size_t n = 0;
  std::size_t first = 0;
  while (true) {
    sc.skip_space();
    const std::size_t at = sc.offset();
    if (!sc.consume(',')) break;
    if (n == 0) first = at;
    ++n;
  }
  if (n > 1) sc.warn(warning_kind::double_comma, first, "repeated commas");
  return n;
}
#else
;
#endif

[[nodiscard]] GVLA_INLINE result<path_step> parse_tuple(text_scanner& sc)
#if GVLA_HEADER_BODIES
{
  sc.skip_space();
  const std::size_t open = sc.offset();
  char closer = ')';
  if (sc.consume('[')) {
    closer = ']';
    sc.warn(warning_kind::square_tuple, open, "[x, y, z] instead of (x, y, z)");
  } else {
    sc.consume('(');
  }
  std::array<double, 3> v{};
  std::size_t n = 0;
  std::size_t commas = eat_commas(sc);
  if (commas > 0) sc.warn(warning_kind::double_comma, open, "comma before the first number");
  while (true) {
    sc.skip_space();
    const std::size_t at = sc.offset();
    if (sc.consume(closer)) {
      if (commas > 0 && n > 0) sc.warn(warning_kind::trailing_comma, at, "comma before the closing bracket");
      break;
    }
    if (sc.at_end())
      return make_error(parse_errc::bad_tuple,
                        std::string("the tuple is not closed with '") + closer + "' (" + std::to_string(n) +
                            " numbers so far)",
                        open);
    if (n > 0 && commas == 0) {
      if (sc.peek_number())
        return make_error(parse_errc::bad_tuple, "expected ',' between the numbers of a tuple", at);
      return make_error(parse_errc::bad_tuple,
                        std::string("expected '") + closer + "' to close the tuple, or ',' before the next number", at);
    }
    if (!sc.peek_number()) {
      const auto p = sc.peek_punct();
      if (p && (*p == '(' || *p == ')' || *p == '[' || *p == ']' || *p == '<'))
        return make_error(parse_errc::bad_tuple, "expected a number in the tuple", at);
      return make_error(parse_errc::bad_number, "expected a number in the tuple", at);
    }
    auto x = sc.number();
    if (!x) return forward_error(x.error());
    if (n == 3) return make_error(parse_errc::bad_tuple, "a point has 3 numbers (x, y, z), this tuple has more", open);
    v[n++] = *x;
    commas = eat_commas(sc);
  }
  if (n != 3)
    return make_error(parse_errc::bad_tuple,
                      "a point has 3 numbers (x, y, z), this tuple has " + std::to_string(n), open);
  return path_step::point({v[0], v[1], v[2]}, open);
}
#else
;
#endif

[[nodiscard]] GVLA_INLINE result<path_step> parse_action(text_scanner& sc, std::string_view text, std::size_t body_end)
#if GVLA_HEADER_BODIES
{
  sc.skip_space();
  const std::size_t tag = sc.offset();
  sc.consume_tag("action", false);
  const std::size_t name_begin = sc.offset();
  const auto close = find_tag(text, name_begin, body_end, "action", true);
  if (!close) return make_error(parse_errc::unclosed_block, "<action> is never closed with </action>", tag);
  // An opening tag before the close means the first one was not closed.
  if (const auto again = find_tag(text, name_begin, close->pos, "action", false))
    return make_error(parse_errc::unclosed_block, "<action> is not closed before the next <action>", tag);
  const std::string_view raw = text.substr(name_begin, close->pos - name_begin);
  const auto a = match_action(raw, name_begin, sc);
  if (!a) {
    std::string shown(raw.substr(0, 40));
    return make_error(parse_errc::unknown_action,
                      "unknown action '" + shown + (raw.size() > 40 ? "...'" : "'") +
                          "; use Open Gripper, Close Gripper or Grasp",
                      name_begin);
  }
  sc.seek(close->pos);
  sc.consume_tag("action", true);
  return path_step::act(*a, tag);
}
#else
;
#endif

/// @brief Whether `lit` is at `s + p` within `[p, e)` (for literals of constant size the
/// compare is inlined).
[[gnu::always_inline]] inline bool at_literal(const char* s, std::size_t p, std::size_t e, std::string_view lit) noexcept {
  return e >= p && e - p >= lit.size() && std::memcmp(s + p, lit.data(), lit.size()) == 0;
}

/// @brief The canonical-form fast path over the body: ASCII punctuation and spaces,
/// numbers `-?[0-9]+.[0-9]+`, exactly named `<action>` tags. Returns false (and leaves
/// `steps` unspecified) on anything else, so the tolerant path re-parses from the start;
/// on success the result is exactly what the tolerant path gives (same `from_chars`,
/// no warnings).
[[nodiscard]] GVLA_INLINE bool parse_canonical_body(std::string_view text, std::size_t b, std::size_t e, unit_path& steps,
                                               std::size_t max_items)
#if GVLA_HEADER_BODIES
{
  const char* s = text.data();
  std::size_t p = b;
  auto skip = [&] {
    while (p < e && (s[p] == ' ' || s[p] == '\n' || s[p] == '\r' || s[p] == '\t')) ++p;
  };
  skip();
  if (p >= e || s[p] != '[') return false;
  ++p;
  skip();
  if (p < e && s[p] == ']') return false;  // empty: the tolerant path reports it
  steps.clear();
  steps.reserve(32);
  while (true) {
    skip();
    if (p >= e) return false;
    if (steps.size() >= max_items) return false;
    if (s[p] == '(') {
      const std::size_t open = p;
      ++p;
      std::array<double, 3> v{};
      for (int k = 0; k < 3; ++k) {
        skip();
        const std::size_t nb = p;
        if (p < e && s[p] == '-') ++p;
        const std::size_t ib = p;
        while (p < e && s[p] >= '0' && s[p] <= '9') ++p;
        if (p == ib || p >= e || s[p] != '.') return false;
        ++p;
        const std::size_t fb = p;
        while (p < e && s[p] >= '0' && s[p] <= '9') ++p;
        if (p == fb || p - nb > text_scanner::max_number_chars) return false;
        if (p < e && (s[p] == 'e' || s[p] == 'E' || s[p] == '.')) return false;
        double& x = v[static_cast<std::size_t>(k)];
        const std::size_t digits = (fb - 1 - ib) + (p - fb);
        if (digits <= 15) {
          // Exact fast path (Clinger): m < 10^15 < 2^53 and 10^f are exact doubles, and one
          // IEEE division is correctly rounded, so m / 10^f equals what from_chars gives.
          static constexpr double pow10[] = {1e0, 1e1, 1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                             1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15};
          std::uint64_t m = 0;
          for (std::size_t q = ib; q < fb - 1; ++q) m = m * 10 + static_cast<std::uint64_t>(s[q] - '0');
          for (std::size_t q = fb; q < p; ++q) m = m * 10 + static_cast<std::uint64_t>(s[q] - '0');
          x = static_cast<double>(m) / pow10[p - fb];
          if (nb != ib) x = -x;
        } else {
          const auto r = std::from_chars(s + nb, s + p, x, std::chars_format::general);
          if (r.ec != std::errc() || r.ptr != s + p || !std::isfinite(x)) return false;
        }
        skip();
        if (k < 2) {
          if (p >= e || s[p] != ',') return false;
          ++p;
        }
      }
      if (p >= e || s[p] != ')') return false;
      ++p;
      steps.push_back(path_step::point({v[0], v[1], v[2]}, open));
    } else if (s[p] == '<') {
      // "<action>" NAME "</action>" with fixed-size compares (the sizes are constants, so
      // no library call); the names differ in their first byte.
      const std::size_t tag = p;
      constexpr std::string_view open_tag = vocabulary::action_open, close_tag = vocabulary::action_close;
      if (!at_literal(s, p, e, open_tag)) return false;
      const std::size_t q = p + open_tag.size();
      if (q >= e) return false;
      static_assert(vocabulary::action_names.size() == 3 && vocabulary::action_names[0][0] != vocabulary::action_names[1][0] &&
                    vocabulary::action_names[0][0] != vocabulary::action_names[2][0] &&
                    vocabulary::action_names[1][0] != vocabulary::action_names[2][0]);
      std::size_t a = 0;
      while (a < vocabulary::action_names.size() && vocabulary::action_names[a][0] != s[q]) ++a;
      if (a == vocabulary::action_names.size()) return false;
      const std::string_view n = vocabulary::action_names[a];
      bool hit = false;
      switch (a) {  // one constant-size compare per name
        case 0: hit = at_literal(s, q, e, vocabulary::action_names[0]); break;
        case 1: hit = at_literal(s, q, e, vocabulary::action_names[1]); break;
        default: hit = at_literal(s, q, e, vocabulary::action_names[2]); break;
      }
      if (!hit || !at_literal(s, q + n.size(), e, close_tag)) return false;
      steps.push_back(path_step::act(static_cast<gripper_action>(a), tag));
      p = q + n.size() + close_tag.size();
    } else {
      return false;
    }
    skip();
    if (p >= e) return false;
    if (s[p] == ',') {
      ++p;
      skip();
      if (p < e && (s[p] == ',' || s[p] == ']')) return false;  // double / trailing comma: tolerant path
      continue;
    }
    if (s[p] != ']') return false;
    ++p;
    skip();
    return p == e;
  }
}
#else
;
#endif

/// @brief The strict check: is the whole `text` in the canonical form `form` (see
/// `path_parse_settings::strict`)? Returns the first deviation.
[[nodiscard]] GVLA_INLINE std::optional<canonical::mismatch> match_canonical_path(std::string_view text, const path_form& form)
#if GVLA_HEADER_BODIES
{
  using canonical::mismatch;
  std::size_t p = 0;
  if (form.reasoning)
    if (auto m = canonical::match_preamble(text, p, form.max_reasoning_chars)) return m;
  if (auto m = canonical::match_literal(text, p, std::string(vocabulary::answer_open) + "[")) return m;
  std::size_t points = 0, run = 0;
  while (true) {
    if (p >= text.size()) return mismatch{parse_errc::unexpected_end, p, "strict: the answer ends; expected a step"};
    const std::size_t item = p;
    if (text[p] == '(') {
      if (++points > form.max_points)
        return mismatch{parse_errc::too_many_items, item,
                        "strict: more than " + std::to_string(form.max_points) + " points"};
      run = 0;
      ++p;
      for (int k = 0; k < 3; ++k) {
        double v = 0;
        if (k > 0 && !canonical::match_sep(text, p))
          return mismatch{p < text.size() ? parse_errc::unexpected_character : parse_errc::unexpected_end, p,
                          "strict: expected \",\" or \", \" between the numbers"};
        if (auto m = canonical::match_decimal(text, p, v)) return m;
      }
      if (auto m = canonical::match_literal(text, p, ")")) return m;
    } else if (text[p] == '<') {
      if (++run > form.max_action_run)
        return mismatch{parse_errc::too_many_items, item,
                        "strict: more than " + std::to_string(form.max_action_run) + " actions in a row"};
      if (auto m = canonical::match_literal(text, p, vocabulary::action_open)) return m;
      bool hit = false;
      for (const std::string_view n : vocabulary::action_names)
        if (text.substr(p, n.size()) == n && text.substr(p + n.size(), vocabulary::action_close.size()) == vocabulary::action_close) {
          p += n.size() + vocabulary::action_close.size();
          hit = true;
          break;
        }
      if (!hit)
        return mismatch{parse_errc::unknown_action, p,
                        "strict: expected exactly Open Gripper, Close Gripper or Grasp, then </action>"};
    } else {
      return mismatch{parse_errc::unexpected_character, p, "strict: expected a point \"(\" or \"<action>\""};
    }
    const std::size_t sep_at = p;
    if (canonical::match_sep(text, p)) {
      if (p < text.size() && text[p] == ',')
        return mismatch{parse_errc::unexpected_character, sep_at, "strict: two commas in a row"};
      continue;
    }
    break;
  }
  if (points == 0) return mismatch{parse_errc::empty_answer, p, "strict: a path needs at least one point"};
  if (auto m = canonical::match_literal(text, p, "]" + std::string(vocabulary::answer_close))) return m;
  if (p != text.size()) return mismatch{parse_errc::unexpected_character, p, "strict: text after </ans>"};
  return std::nullopt;
}
#else
;
#endif

}  // namespace detail

/// @brief Parses a 3DAgent answer (see the file doc for the syntax, warnings and errors).
/// @param text the model's whole output (any bytes are safe).
/// @param settings limits and strictness.
/// @return the steps and warnings, or the first error with its byte offset into `text`;
/// `planning_errc::invalid_settings` for settings that fail `settings.validate()`.
/// Example: `auto p = gvla::parse_path("<ans>[(0.1, 0.2, 0.3), <action>Grasp</action>]</ans>");`
[[nodiscard]] GVLA_INLINE result<parsed_path> parse_path(std::string_view text, const path_parse_settings& settings = {})
#if GVLA_HEADER_BODIES
{
  if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
  parsed_path out;
  auto block = locate_answer(text, out.warnings, settings.limits);
  if (!block) return forward_error(block.error());
  out.block = *block;
  auto strict_check = [&]() -> std::optional<error> {
    if (!settings.strict) return std::nullopt;
    if (auto m = detail::match_canonical_path(text, settings.form))
      return error{make_error_code(m->code), std::move(m->message), m->offset};
    return std::nullopt;
  };
  if (detail::parse_canonical_body(text, block->begin, block->end, out.steps, settings.limits.max_items)) {
    if (auto e = strict_check()) return forward_error(std::move(*e));
    return out;
  }
  out.steps.clear();
  const std::size_t cap = settings.limits.max_warnings;
  text_scanner sc(text, block->begin, block->end, out.warnings, cap);
  sc.skip_space();
  const std::size_t list_at = sc.offset();
  bool wrapped = false;
  if (sc.consume('[')) {
    // "[0.1, 0.2, 0.3], ..." is an unwrapped list whose first item is a square tuple.
    if (sc.peek_number()) sc.seek(list_at);
    else wrapped = true;
  }
  if (!wrapped) sc.warn(warning_kind::unwrapped_list, list_at, "the steps are not enclosed in [ ]");
  std::size_t commas = detail::eat_commas(sc);
  if (commas > 0) sc.warn(warning_kind::double_comma, list_at, "comma before the first step");
  bool closed = false;
  while (true) {
    sc.skip_space();
    const std::size_t at = sc.offset();
    if (wrapped && sc.consume(']')) {
      if (commas > 0 && !out.steps.empty()) sc.warn(warning_kind::trailing_comma, at, "comma before ']'");
      closed = true;
      break;
    }
    if (sc.at_end()) {
      if (wrapped) return make_error(parse_errc::unexpected_end, "the list of steps is not closed with ']'", sc.offset());
      break;
    }
    if (!out.steps.empty() && commas == 0)
      return make_error(parse_errc::unexpected_character, "expected ',' between steps", at);
    if (out.steps.size() >= settings.limits.max_items)
      return make_error(parse_errc::too_many_items,
                        "more than " + std::to_string(settings.limits.max_items) + " steps", at);
    const auto p = sc.peek_punct();
    result<path_step> step = make_error(parse_errc::unexpected_character, "", at);
    if (p && (*p == '(' || *p == '[')) {
      step = detail::parse_tuple(sc);
    } else if (text::tag_at(text.substr(0, block->end), at, "action", false)) {
      step = detail::parse_action(sc, text, block->end);
    } else if (text::tag_at(text.substr(0, block->end), at, "action", true)) {
      return make_error(parse_errc::unexpected_character, "</action> without <action>", at);
    } else {
      return make_error(parse_errc::unexpected_character,
                        "expected a point (x, y, z) or <action>...</action>", at);
    }
    if (!step) return forward_error(step.error());
    out.steps.push_back(*step);
    commas = detail::eat_commas(sc);
  }
  if (closed && !sc.at_end())
    return make_error(parse_errc::unexpected_character, "text after the closing ']' of the steps", sc.offset());
  if (out.steps.empty()) return make_error(parse_errc::empty_answer, "the answer holds no step", block->begin);
  if (auto e = strict_check()) return forward_error(std::move(*e));
  return out;
}
#else
;
#endif

/// @brief Parses a completion's answer. When the backend returned the reasoning apart
/// (`c.reasoning`), only `c.text` is read, so the reasoning can never leak into the
/// path; a reasoning block inside `c.text` is dropped as usual.
[[nodiscard]] inline result<parsed_path> parse_path(const completion& c, const path_parse_settings& settings = {}) {
  return parse_path(std::string_view(c.text), settings);
}

}  // namespace gvla
