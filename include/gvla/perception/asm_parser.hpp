// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The ASM answer parser: `<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)], ...]</ans>`
/// to labelled objects with normalised points, tolerant of what models really emit and
/// strict where it matters.
///
/// **Accepted syntax** (after `locate_answer`, see text/answer.hpp, has found the body):
/// ```
/// body    := ws list ws
///          | ws object (sep object)* [sep] ws        ; warns unwrapped_list
/// list    := '[' ws object (sep object)* [sep] ws ']'
/// object  := '[' ws label sep point (sep point)* [sep] ws ']'
/// label   := quoted | bare                           ; quoted warns quoted_label
/// quoted  := '"' .. '"' | "'" .. "'" | U+201C .. U+201D | U+2018 .. U+2019   (backslash escapes)
/// bare    := 1*(any byte but , ( ) [ ] " ' and their full-width forms), trimmed; not a number
/// point   := '(' ws num sep num [sep] ws ')'
///          | '[' ws num sep num [sep] ws ']'        ; warns square_tuple
/// sep     := ws ',' ws                               ; ',,' warns double_comma; ',' before a
///                                                    ; closing bracket warns trailing_comma
/// num     := [sign] (digits ['.' [digits]] | '.' digits) [('e'|'E') [sign] digits]
/// sign    := '+' | '-' | U+2212                      ; '+' warns plus_sign, U+2212 unicode_minus
/// ws      := (ASCII space, tab, CR, LF, U+3000, U+00A0)*
/// ```
/// Every punctuation character also matches its full-width form (U+FF0C `，`, U+FF08/09
/// `（）`, U+FF3B/3D `［］`; warns fullwidth_punctuation). Integers warn integer_value, `.5`
/// leading_dot, `5.` trailing_dot, exponents exponent.
///
/// **Canonical form** (exactly what `asm_gbnf` admits and what strict mode accepts;
/// parses with no warning), the whole text being:
/// ```
/// text   ::= [preamble] "<ans>[" object (sep object){0,63} "]</ans>"   (preamble: form.reasoning only)
/// object ::= "[" label sep point (sep point){2,62} "]"               (3 to 63 points)
/// label  ::= [A-Za-z] ([A-Za-z0-9 _-]{0,254} [A-Za-z0-9_-])?        (1 to 256 bytes, no space at the end)
/// point  ::= "(" num sep num ")"
/// num    ::= "0." [0-9]{1,3} | "1." "0"{1,3}
/// sep    ::= "," " "?
/// ```
/// The bounds are `asm_form`'s (defaults shown: 64 objects of at most 63 points are
/// 4096 items, the parser's default `max_items`; 256 bytes is the parser's label bound).
///
/// **Strict mode** (`asm_parse_options::strict`): the whole text must be in the
/// canonical form of `options.form`, else an error at the first deviating byte:
/// `value_out_of_range` (a negative number or one above 1), `bad_number` (another number
/// shape, a fourth decimal), `too_many_items` (past the object or point bounds),
/// `missing_field` (fewer than `form.min_points` points), `missing_label` / `bad_value`
/// (a label off the alphabet, too long or ending in a space), `too_large` (the
/// preamble's bound), `unexpected_end`, else `unexpected_character`. A text the tolerant
/// parser rejects keeps its error. Strict mode reads unit coordinates only
/// (`asm_coordinates::grid_1000` with strict is `bad_value`).
///
/// **Strict**: a coordinate outside [0, 1] is `value_out_of_range` (or, with
/// `asm_coordinates::grid_1000`, outside [0, 1000], then divided by 1000); a tuple
/// with other than two numbers, or mismatched brackets, is `bad_tuple`; an object
/// without a label is `missing_label`, one with fewer than `min_points` points is
/// `missing_field`; an empty list is `empty_answer`; anything else out of place is
/// `unexpected_character` or `unexpected_end`. Every error has the byte offset into
/// the original text and, when it concerns an object, its index.
///
/// **Limits** (documented bounds, never unbounded work): the input is at most
/// `limits.max_input_bytes` (`too_large`); the grammar's nesting is fixed at 3
/// (list, object, point) so deeper brackets fail at the first extra bracket
/// (`missing_label` or `bad_tuple`) and recursion never happens, and a `max_depth`
/// below 3 is `too_deep`; objects plus points are at most `limits.max_items`
/// (`too_many_items`); a label is at most 256 bytes (`too_large`); warnings are capped
/// at `limits.max_warnings`. Parsing is a single linear pass.
///
/// Thread-safety: `parse_asm_answer` is a pure function.

#include "gvla/core/config.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/result.hpp"
#include "gvla/perception/object_mask.hpp"
#include "gvla/text/answer.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief How the answer's coordinates are scaled.
enum class asm_coordinates : std::uint8_t {
  unit,       ///< floats in [0, 1] (the paper's prompt)
  grid_1000,  ///< numbers in [0, 1000] (models trained on a 0-1000 grid); divided by 1000
};

/// @brief The bounds of the canonical ASM answer: what `asm_gbnf` admits and strict mode accepts.
struct asm_form {
  std::size_t max_objects{64};      ///< objects in an answer, 1..max_objects
  std::size_t min_points{3};        ///< points of an object, at least (>= 1)
  std::size_t max_points{63};       ///< points of an object, at most (>= min_points)
  std::size_t max_label_bytes{256};  ///< label length, 1..max_label_bytes (the parser's own bound is 256)
  bool reasoning{false};            ///< admit the reasoning preamble (`canonical::match_preamble`) before `<ans>`
  std::size_t max_reasoning_chars{canonical::default_max_reasoning_chars};  ///< its bound, code points

  /// @brief Nothing, or `perception_errc::invalid_settings` when no answer could meet the
  /// form: `max_objects`, `min_points` or `max_label_bytes` 0, or `min_points > max_points`.
  /// `asm_gbnf` and the schema functions take a valid form (@pre).
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = perception_errc::invalid_settings;
    if (max_objects < 1) return setting_error(code, "asm_form::max_objects", "must be >= 1", max_objects);
    if (min_points < 1) return setting_error(code, "asm_form::min_points", "must be >= 1", min_points);
    if (max_points < min_points)
      return setting_error(code, "asm_form::max_points", "must be >= min_points = " + std::to_string(min_points), max_points);
    if (max_label_bytes < 1) return setting_error(code, "asm_form::max_label_bytes", "must be >= 1", max_label_bytes);
    return {};
  }
};

/// @brief Parser settings.
struct asm_parse_options {
  asm_coordinates coordinates{asm_coordinates::unit};  ///< `unit` or `grid_1000`
  /// Points each object must have (the prompt asks for > 3; lifting checks its own
  /// minimum); at most `limits.max_items` (else no answer could parse).
  std::size_t min_points{1};
  parse_limits limits{};  ///< `max_input_bytes`, `max_depth`, `max_items` >= 1
  bool strict{false};  ///< the whole text must be in the canonical form `form` (see the file doc)
  asm_form form{};     ///< the canonical form strict mode checks

  /// @brief Nothing, or `perception_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = perception_errc::invalid_settings;
    if (coordinates != asm_coordinates::unit && coordinates != asm_coordinates::grid_1000)
      return setting_error(code, "asm_parse_options::coordinates", "must be unit or grid_1000", coordinates);
    if (auto ok = limits.validate(code, "asm_parse_options::limits"); !ok) return ok;
    if (auto ok = form.validate(); !ok) return ok;
    if (min_points > limits.max_items)
      return setting_error(code, "asm_parse_options::min_points",
                           "must be <= limits.max_items = " + std::to_string(limits.max_items), min_points);
    return {};
  }
};

/// @brief One object of the answer.
struct asm_object {
  std::string label;
  std::vector<Eigen::Vector2d> points_n;  ///< normalised, [0, 1], origin bottom-left
  std::size_t offset{0};                  ///< byte offset of the object's '[' in the original text
};

/// @brief The parsed answer with every tolerated deviation.
struct asm_answer {
  std::vector<asm_object> objects;
  std::vector<parse_warning> warnings;
  answer_block block{};  ///< where the body was found
};

namespace detail {
using text::is_ascii_space;

/// @brief True when `c` at `p` ends a bare label (ASCII or full-width punctuation, quotes).
[[nodiscard]] GVLA_INLINE bool ends_bare_label(text_scanner& sc, std::size_t p)
#if GVLA_HEADER_BODIES
{
  const char c = sc.text()[p];
  switch (c) {
    case ',': case '(': case ')': case '[': case ']': case '"': case '\'': return true;
    default: break;
  }
  if (auto f = sc.fullwidth_at(p)) return *f == ',' || *f == '(' || *f == ')' || *f == '[' || *f == ']';
  return false;
}
#else
;
#endif

/// @brief Consumes a separator: one or more commas. Warns double_comma for runs.
/// Returns false when no comma is next.
GVLA_INLINE bool consume_sep(text_scanner& sc)
#if GVLA_HEADER_BODIES
{
  const std::size_t at = sc.offset();
  if (!sc.consume(',')) return false;
  bool doubled = false;
  while (sc.consume(',')) doubled = true;
  if (doubled) sc.warn(warning_kind::double_comma, at, "several commas in a row");
  return true;
}
#else
;
#endif

[[nodiscard]] inline tl::unexpected<error> end_or_unexpected(text_scanner& sc, std::string_view what,
                                                             std::optional<std::size_t> index) {
  if (sc.at_end()) return make_error(parse_errc::unexpected_end, "the answer ends; expected " + std::string(what),
                                     sc.offset(), index);
  return make_error(parse_errc::unexpected_character, "expected " + std::string(what), sc.offset(), index);
}

class asm_body_parser {
 public:
  asm_body_parser(std::string_view text, answer_block block, const asm_parse_options& opt,
                  std::vector<parse_warning>& warnings)
      : sc_(text, block.begin, block.end, warnings, opt.limits.max_warnings), opt_(opt) {}

  [[nodiscard]] result<std::vector<asm_object>> run() {
    if (opt_.limits.max_depth < 3)
      return make_error(parse_errc::too_deep, "the ASM grammar nests 3 deep; max_depth is below 3", sc_.offset());
    std::vector<asm_object> out;
    if (sc_.at_end()) return make_error(parse_errc::empty_answer, "the answer block is empty", sc_.offset());
    const std::size_t list_at = sc_.offset();
    if (!sc_.peek('[')) return end_or_unexpected(sc_, "'[' opening the list of objects", std::nullopt);
    // Wrapped: '[' '[' ... ; unwrapped: '[' label ...
    std::size_t open_len = 0;
    (void)sc_.peek_punct(&open_len);
    std::vector<parse_warning> scratch;
    text_scanner probe(sc_.text(), sc_.offset() + open_len, sc_.end(), scratch, 0);
    const bool wrapped = probe.peek('[') || probe.peek(']');
    if (wrapped) {
      (void)sc_.consume('[');
      if (sc_.consume(']')) return make_error(parse_errc::empty_answer, "the list of objects is empty", list_at);
    } else {
      sc_.warn(warning_kind::unwrapped_list, list_at, "objects without the outer list brackets");
    }
    for (;;) {
      auto obj = object(out.size());
      if (!obj) return forward_error(std::move(obj.error()));
      out.push_back(std::move(*obj));
      const std::size_t sep_at = sc_.offset();
      const bool sep = consume_sep(sc_);
      if (wrapped) {
        if (sc_.consume(']')) {
          if (sep) sc_.warn(warning_kind::trailing_comma, sep_at, "trailing comma after the last object");
          break;
        }
      } else if (sc_.at_end()) {
        if (sep) sc_.warn(warning_kind::trailing_comma, sep_at, "trailing comma after the last object");
        break;
      }
      if (!sep) return end_or_unexpected(sc_, wrapped ? "',' or ']' after an object" : "',' after an object",
                                         out.size() - 1);
      if (!sc_.peek('[')) return end_or_unexpected(sc_, "'[' opening an object", out.size());
    }
    if (!sc_.at_end())
      return make_error(parse_errc::unexpected_character, "text after the list of objects", sc_.offset());
    return out;
  }

 private:
  [[nodiscard]] result<void> count_item(std::size_t index) {
    if (++items_ > opt_.limits.max_items)
      return make_error(parse_errc::too_many_items,
                        "more than " + std::to_string(opt_.limits.max_items) + " objects and points", sc_.offset(),
                        index);
    return {};
  }

  [[nodiscard]] result<std::string> label(std::size_t index) {
    sc_.skip_space();
    const std::size_t at = sc_.offset();
    if (auto q = sc_.quoted(max_label_bytes)) {
      if (!*q) return forward_error(std::move(q->error()));
      sc_.warn(warning_kind::quoted_label, at, "label in quotes");
      if ((*q)->find_first_not_of(" \t\r\n") == std::string::npos)
        return make_error(parse_errc::missing_label, "empty quoted label", at, index);
      return std::move(**q);
    }
    std::size_t p = at;
    const std::size_t end = sc_.end();
    while (p < end && !ends_bare_label(sc_, p)) ++p;
    std::size_t e = p;
    while (e > at && is_ascii_space(sc_.text()[e - 1])) --e;
    if (e == at) return make_error(parse_errc::missing_label, "object without a label", at, index);
    if (e - at > max_label_bytes) return make_error(parse_errc::too_large, "label longer than 256 bytes", at, index);
    // A label that is a number is a missing label ("[0.25, (0.1, 0.2)]").
    std::vector<parse_warning> scratch;
    text_scanner num(sc_.text(), at, e, scratch, 0);
    if (num.peek_number()) {
      if (auto v = num.number(); v && num.at_end())
        return make_error(parse_errc::missing_label, "object starts with a number, not a label", at, index);
    }
    sc_.seek(p);
    return std::string(sc_.text().substr(at, e - at));
  }

  [[nodiscard]] result<double> coordinate(std::size_t index) {
    sc_.skip_space();
    const std::size_t at = sc_.offset();
    auto v = sc_.number();
    if (!v) {
      v.error().index = index;
      return v;
    }
    double x = *v;
    if (opt_.coordinates == asm_coordinates::grid_1000) {
      if (!(x >= 0.0 && x <= 1000.0))
        return make_error(parse_errc::value_out_of_range, "coordinate outside the 0-1000 grid", at, index);
      x /= 1000.0;
    } else if (!(x >= 0.0 && x <= 1.0)) {
      return make_error(parse_errc::value_out_of_range, "coordinate outside [0, 1]", at, index);
    }
    return x;
  }

  [[nodiscard]] result<Eigen::Vector2d> point(std::size_t index) {
    sc_.skip_space();
    const std::size_t at = sc_.offset();
    char closer = ')';
    if (sc_.consume('(')) {
      closer = ')';
    } else if (sc_.consume('[')) {
      closer = ']';
      sc_.warn(warning_kind::square_tuple, at, "[x, y] instead of (x, y)");
    } else {
      if (sc_.at_end()) return end_or_unexpected(sc_, "a point '(x, y)'", index);
      return make_error(parse_errc::bad_tuple, "expected a point '(x, y)'", sc_.offset(), index);
    }
    if (auto c = sc_.peek_punct(); c && (*c == ')' || *c == ']'))
      return make_error(parse_errc::bad_tuple, "empty point tuple", at, index);
    if (sc_.at_end()) return end_or_unexpected(sc_, "a number", index);
    auto x = coordinate(index);
    if (!x) return forward_error(std::move(x.error()));
    if (!consume_sep(sc_)) {
      if (auto c = sc_.peek_punct(); c && (*c == ')' || *c == ']'))
        return make_error(parse_errc::bad_tuple, "point tuple with one number", at, index);
      return end_or_unexpected(sc_, "',' between the coordinates", index);
    }
    auto y = coordinate(index);
    if (!y) return forward_error(std::move(y.error()));
    const std::size_t sep_at = sc_.offset();
    const bool sep = consume_sep(sc_);
    if (sep && sc_.peek_number())
      return make_error(parse_errc::bad_tuple, "point tuple with more than two numbers", at, index);
    if (auto c = sc_.peek_punct(); c && (*c == ')' || *c == ']')) {
      if (*c != closer) return make_error(parse_errc::bad_tuple, "mismatched brackets in a point", sc_.offset(), index);
      (void)sc_.consume(*c);
      if (sep) sc_.warn(warning_kind::trailing_comma, sep_at, "trailing comma in a point");
      return Eigen::Vector2d(*x, *y);
    }
    return end_or_unexpected(sc_, std::string("'") + closer + "' closing the point", index);
  }

  [[nodiscard]] result<asm_object> object(std::size_t index) {
    sc_.skip_space();
    asm_object obj;
    obj.offset = sc_.offset();
    if (!sc_.consume('[')) return end_or_unexpected(sc_, "'[' opening an object", index);
    if (auto c = count_item(index); !c) return forward_error(std::move(c.error()));
    if (sc_.peek('(') || sc_.peek('['))
      return make_error(parse_errc::missing_label, "object without a label", sc_.offset(), index);
    auto lab = label(index);
    if (!lab) return forward_error(std::move(lab.error()));
    obj.label = std::move(*lab);
    if (!consume_sep(sc_)) {
      if (sc_.peek(']') && opt_.min_points > 0)
        return make_error(parse_errc::missing_field, "object '" + obj.label + "' has no points", sc_.offset(), index);
      if (!sc_.peek(']')) return end_or_unexpected(sc_, "',' after the label", index);
    }
    for (;;) {
      if (sc_.peek(']')) break;
      if (auto c = count_item(index); !c) return forward_error(std::move(c.error()));
      auto p = point(index);
      if (!p) return forward_error(std::move(p.error()));
      obj.points_n.push_back(*p);
      const std::size_t sep_at = sc_.offset();
      const bool sep = consume_sep(sc_);
      if (sc_.peek(']')) {
        if (sep) sc_.warn(warning_kind::trailing_comma, sep_at, "trailing comma after the last point");
        break;
      }
      if (!sep) return end_or_unexpected(sc_, "',' or ']' after a point", index);
    }
    const std::size_t close_at = sc_.offset();
    (void)sc_.consume(']');
    if (obj.points_n.size() < opt_.min_points)
      return make_error(parse_errc::missing_field,
                        "object '" + obj.label + "' has " + std::to_string(obj.points_n.size()) +
                            " points, fewer than " + std::to_string(opt_.min_points),
                        close_at, index);
    return obj;
  }

  static constexpr std::size_t max_label_bytes = 256;
  text_scanner sc_;
  const asm_parse_options& opt_;
  std::size_t items_{0};
};

/// @brief The label alphabet of the canonical form, after the first letter.
[[nodiscard]] constexpr bool canonical_label_char(char c) noexcept {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == ' ' || c == '_' || c == '-';
}

/// @brief The strict check: is the whole `text` in the canonical form `form`? Returns the first deviation.
[[nodiscard]] GVLA_INLINE std::optional<canonical::mismatch> match_canonical_asm(std::string_view text, const asm_form& form)
#if GVLA_HEADER_BODIES
{
  using canonical::mismatch;
  std::size_t p = 0;
  if (form.reasoning)
    if (auto m = canonical::match_preamble(text, p, form.max_reasoning_chars)) return m;
  if (auto m = canonical::match_literal(text, p, "<ans>[")) return m;
  for (std::size_t objects = 1;; ++objects) {
    if (objects > form.max_objects)
      return mismatch{parse_errc::too_many_items, p, "strict: more than " + std::to_string(form.max_objects) + " objects"};
    if (auto m = canonical::match_literal(text, p, "[")) return m;
    const std::size_t lb = p;
    auto letter = [](char c) { return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z'); };
    if (p >= text.size() || !letter(text[p]))
      return mismatch{p >= text.size() ? parse_errc::unexpected_end : parse_errc::missing_label, p,
                      "strict: a label starts with a letter A-Z or a-z"};
    ++p;
    while (p < text.size() && canonical_label_char(text[p])) ++p;
    if (p - lb > form.max_label_bytes)
      return mismatch{parse_errc::bad_value, lb, "strict: a label longer than " + std::to_string(form.max_label_bytes) + " bytes"};
    if (text[p - 1] == ' ') return mismatch{parse_errc::bad_value, p - 1, "strict: a label ends with a space"};
    if (p < text.size() && text[p] != ',')
      return mismatch{parse_errc::bad_value, p, "strict: a label holds only A-Z a-z 0-9 space _ -"};
    std::size_t points = 0;
    while (true) {
      if (!canonical::match_sep(text, p))
        return mismatch{p >= text.size() ? parse_errc::unexpected_end : parse_errc::unexpected_character, p,
                        "strict: expected \",\" or \", \""};
      if (++points > form.max_points)
        return mismatch{parse_errc::too_many_items, p, "strict: more than " + std::to_string(form.max_points) + " points"};
      if (auto m = canonical::match_literal(text, p, "(")) return m;
      double v = 0;
      if (auto m = canonical::match_decimal(text, p, v)) return m;
      if (!canonical::match_sep(text, p))
        return mismatch{p >= text.size() ? parse_errc::unexpected_end : parse_errc::unexpected_character, p,
                        "strict: expected \",\" or \", \" between the coordinates"};
      if (auto m = canonical::match_decimal(text, p, v)) return m;
      if (auto m = canonical::match_literal(text, p, ")")) return m;
      if (p < text.size() && text[p] == ']') break;
    }
    if (points < form.min_points)
      return mismatch{parse_errc::missing_field, p,
                      "strict: an object has fewer than " + std::to_string(form.min_points) + " points"};
    ++p;
    if (p < text.size() && text[p] == ']') break;
    if (!canonical::match_sep(text, p))
      return mismatch{p >= text.size() ? parse_errc::unexpected_end : parse_errc::unexpected_character, p,
                      "strict: expected \",\" or \"]\" after an object"};
  }
  if (auto m = canonical::match_literal(text, p, "]</ans>")) return m;
  if (p != text.size()) return mismatch{parse_errc::unexpected_character, p, "strict: text after </ans>"};
  return std::nullopt;
}
#else
;
#endif

}  // namespace detail

/// @brief Parses a model's ASM answer (the whole output: reasoning, prose, fences and all).
/// @param text the model's output (any bytes; at most `options.limits.max_input_bytes`).
/// @param options coordinate scale, minimum points per object, limits.
/// @return the objects (in answer order) with normalised points and every tolerated
/// deviation as a warning; or a `parse_errc` error with the byte offset (see file doc);
/// or `perception_errc::invalid_settings` (`options.validate()`).
/// Example:
/// ```
/// auto a = gvla::parse_asm_answer("<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>");
/// // a->objects[0].label == "cube", a->objects[0].points_n.size() == 3, a->warnings.empty()
/// ```
[[nodiscard]] GVLA_INLINE result<asm_answer> parse_asm_answer(std::string_view text, const asm_parse_options& options = {})
#if GVLA_HEADER_BODIES
{
  if (auto ok = options.validate(); !ok) return forward_error(ok.error());
  asm_answer out;
  auto block = locate_answer(text, out.warnings, options.limits);
  if (!block) return forward_error(std::move(block.error()));
  out.block = *block;
  detail::asm_body_parser p(text, *block, options, out.warnings);
  auto objs = p.run();
  if (!objs) return forward_error(std::move(objs.error()));
  out.objects = std::move(*objs);
  if (options.strict) {
    if (options.coordinates != asm_coordinates::unit)
      return make_error(parse_errc::bad_value, "strict mode reads unit coordinates only", std::size_t{0});
    if (auto m = detail::match_canonical_asm(text, options.form))
      return make_error(m->code, std::move(m->message), m->offset);
  }
  return out;
}
#else
;
#endif

/// @brief The object's points in continuous pixel coordinates of a `width x height`
/// image (`normalized_to_pixel`: bottom-left normalised to top-left pixel centres).
[[nodiscard]] inline std::vector<Eigen::Vector2d> to_pixels(const asm_object& obj, int width, int height) {
  std::vector<Eigen::Vector2d> px;
  px.reserve(obj.points_n.size());
  for (const auto& p : obj.points_n) px.push_back(normalized_to_pixel(p, width, height));
  return px;
}

/// @brief Pixel points back to the answer's normalised coordinates (`pixel_to_normalized`).
[[nodiscard]] inline std::vector<Eigen::Vector2d> to_normalized(const std::vector<Eigen::Vector2d>& px, int width,
                                                                int height) {
  std::vector<Eigen::Vector2d> n;
  n.reserve(px.size());
  for (const auto& p : px) n.push_back(pixel_to_normalized(p, width, height));
  return n;
}

}  // namespace gvla
