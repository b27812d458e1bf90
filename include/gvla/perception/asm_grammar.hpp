// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Constrained decoding of the ASM answer: the llama.cpp GBNF grammar of the
/// canonical text answer (and its reasoning variant), the JSON schema of the JSON answer,
/// a GBNF of the JSON answer for llama.cpp, and the JSON answer's parser.
///
/// **Exact in both directions.** `asm_gbnf(form)` admits exactly the texts that
/// `parse_asm_answer(text, {.strict = true, .form = form})` accepts (the canonical form
/// documented in perception/asm_parser.hpp): every string it admits parses strictly without
/// a warning, and every canonical answer (labels over the whole alphabet `[A-Za-z]
/// [A-Za-z0-9 _-]*` of 1 to 256 bytes, 1 to 64 objects of 3 to 63 points, 1 to 3
/// decimals in [0, 1]) is admitted. Tested with a GBNF recogniser of llama.cpp's semantics.
///
/// ASM grammar (GBNF, default form; `think` as in planning/grammar.hpp, reasoning variant only):
/// ```
/// root   ::= think? "<ans>[" object (sep object){0,63} "]</ans>"
/// object ::= "[" label sep point (sep point){2,62} "]"
/// label  ::= [A-Za-z] ([A-Za-z0-9 _-]{0,254} [A-Za-z0-9_-])?
/// point  ::= "(" num sep num ")"
/// num    ::= "0." [0-9]{1,3} | "1." "0"{1,3}
/// sep    ::= "," " "?
/// ```
///
/// **JSON answer**: `{"objects": [{"label": "cube", "points": [[x, y], ...]}, ...]}` (origin
/// bottom-left). `asm_json_schema()` requires 1 to 64 objects, labels of 1 to 256
/// characters, 3 to 63 points of two numbers in [0, 1]. `asm_json_gbnf()` is its GBNF
/// twin for llama.cpp (admits only schema-valid documents, canonical labels, numbers as
/// in planning/grammar.hpp's `path_json_gbnf`).

#include "gvla/core/result.hpp"
#include "gvla/perception/asm_parser.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/text/answer.hpp"
#include "gvla/text/json_answer.hpp"

#include <nlohmann/json.hpp>

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

namespace gvla {

namespace detail {

[[nodiscard]] inline std::string asm_label_gbnf(const asm_form& form) {
  std::string g = "[A-Za-z]";
  if (form.max_label_bytes >= 3)
    g += " ([A-Za-z0-9 _-]{0," + std::to_string(form.max_label_bytes - 2) + "} [A-Za-z0-9_-])?";
  else if (form.max_label_bytes == 2)
    g += " [A-Za-z0-9_-]?";
  return g;
}

[[nodiscard]] inline std::string asm_repeat(std::string_view item, std::size_t min_total, std::size_t max_total) {
  // `item` min_total..max_total times, the first one already written by the caller.
  if (max_total <= 1) return {};
  return " (" + std::string(item) + "){" + std::to_string(min_total > 0 ? min_total - 1 : 0) + "," +
         std::to_string(max_total - 1) + "}";
}

}  // namespace detail

/// @brief The llama.cpp GBNF grammar of the canonical ASM answer (see the file doc).
/// @pre `1 <= form.min_points <= form.max_points`, `form.max_objects >= 1`, `form.max_label_bytes >= 1`.
[[nodiscard]] inline std::string asm_gbnf(const asm_form& form = {}) {
  std::string g;
  g += "# gvla ASM answer: exactly what gvla::parse_asm_answer accepts in strict mode\n";
  g += "root ::= " + std::string(form.reasoning ? "think? " : "") + "\"<ans>[\" object" +
       detail::asm_repeat("sep object", 1, form.max_objects) + " \"]</ans>\"\n";
  g += "object ::= \"[\" label sep point" + detail::asm_repeat("sep point", form.min_points, form.max_points) + " \"]\"\n";
  g += "label ::= " + detail::asm_label_gbnf(form) + "\n";
  g += "point ::= \"(\" num sep num \")\"\n";
  g += canonical::gbnf_common_rules(form.reasoning ? std::optional<std::size_t>(form.max_reasoning_chars) : std::nullopt);
  return g;
}

/// @brief A GBNF of the JSON ASM answer for llama.cpp: every document it admits is valid
/// against `asm_json_schema(form)` and parses strictly with `parse_asm_json`.
[[nodiscard]] inline std::string asm_json_gbnf(const asm_form& form = {}) {
  std::string g;
  g += "# gvla ASM answer, JSON form: only documents valid against gvla's ASM JSON schema\n";
  g += "root ::= \"{\\\"objects\\\":\" ws \"[\" object" + detail::asm_repeat("sep object", 1, form.max_objects) + " \"]}\"\n";
  g += "object ::= \"{\\\"label\\\":\" ws \"\\\"\" label \"\\\",\" ws \"\\\"points\\\":\" ws \"[\" point" +
       detail::asm_repeat("sep point", form.min_points, form.max_points) + " \"]}\"\n";
  g += "label ::= " + detail::asm_label_gbnf(form) + "\n";
  g += "point ::= \"[\" ws jnum ws \",\" ws jnum ws \"]\"\n";
  g += "sep ::= \",\" \" \"?\n";
  g += "ws ::= \" \"?\n";
  g += "jnum ::= \"0\" (\".\" [0-9]{1,16})? | \"1\" (\".\" \"0\"{1,16})?\n";
  return g;
}

/// @brief The JSON schema of the JSON ASM answer; `parse_asm_json` in strict mode accepts
/// exactly the documents valid against it.
[[nodiscard]] inline nlohmann::json asm_json_schema(const asm_form& form = {}) {
  const nlohmann::json coord = {{"type", "number"}, {"minimum", 0}, {"maximum", 1}};
  const nlohmann::json point = {{"type", "array"}, {"items", coord}, {"minItems", 2}, {"maxItems", 2}};
  const nlohmann::json object = {
      {"type", "object"},
      {"properties",
       {{"label", {{"type", "string"}, {"minLength", 1}, {"maxLength", form.max_label_bytes}}},
        {"points", {{"type", "array"}, {"items", point}, {"minItems", form.min_points}, {"maxItems", form.max_points}}}}},
      {"required", {"label", "points"}},
      {"additionalProperties", false}};
  return {{"$schema", "https://json-schema.org/draft/2020-12/schema"},
          {"title", "gvla ASM answer"},
          {"type", "object"},
          {"properties", {{"objects", {{"type", "array"}, {"minItems", 1}, {"maxItems", form.max_objects}, {"items", object}}}}},
          {"required", {"objects"}},
          {"additionalProperties", false}};
}

/// @brief The output constraint for a backend: the ASM grammar (`gbnf`), or the schema
/// (`json_schema`) with its GBNF twin `asm_json_gbnf` for llama.cpp.
[[nodiscard]] inline output_constraint asm_constraint(output_constraint::kind k, const asm_form& form = {}) {
  if (k == output_constraint::kind::gbnf) return {k, asm_gbnf(form), {}};
  if (k == output_constraint::kind::json_schema) return {k, asm_json_schema(form).dump(), asm_json_gbnf(form)};
  return {};
}

/// @brief Parses the JSON ASM answer into the ASM parser's result type; tolerant of a
/// reasoning block and code fences (warned) unless strict.
///
/// Errors (offset at the offending value, index = object): those of `parse_path_json`
/// (`too_large`, `too_deep`, `unexpected_character`, `bad_number`, `empty_answer`,
/// `bad_tuple`), `missing_field` (no "objects" array, an object without "points" or
/// with fewer than `options.min_points`, and never fewer than 3), `missing_label`
/// (no non-empty "label"), `value_out_of_range` (a coordinate outside [0, 1]),
/// `too_many_items` (objects plus points past `limits.max_items`), `bad_value` (a member
/// name twice in one object, at the second: which value the model meant is unknown). A
/// key the format does not name is ignored with an `unknown_key` warning (at its value).
///
/// **Strict** (`options.strict`): exactly the documents valid against
/// `asm_json_schema(options.form)` (JSON whitespace around only): additionally
/// `too_many_items` (past `form.max_objects` objects or `form.max_points` points),
/// `missing_field` (fewer than `form.min_points`), `bad_value` (a label longer than
/// `form.max_label_bytes` characters), `unexpected_character` (a key the schema does not name).
[[nodiscard]] inline result<asm_answer> parse_asm_json(std::string_view text, const asm_parse_options& options = {}) {
  asm_answer out;
  std::size_t base = 0;
  const parse_limits& limits = options.limits;
  const bool strict = options.strict;
  auto doc = json_answer::locate(text, limits, out.warnings, base, strict);
  if (!doc) return forward_error(doc.error());
  out.block = answer_block{base, text.size()};
  const auto& j = *doc;
  using json_answer::key;
  auto at = [&](std::initializer_list<key> path) { return json_answer::offset_of(text, base, path); };
  if (!j.is_object() || !j.contains("objects") || !j["objects"].is_array())
    return make_error(parse_errc::missing_field, "expected an object with an \"objects\" array", base);
  if (strict) {
    if (auto k = json_answer::first_extra_key(j, {"objects"}))
      return make_error(parse_errc::unexpected_character, "strict: unknown key \"" + *k + "\"", at({*k}));
  } else {
    json_answer::warn_extra_keys(j, {"objects"}, out.warnings, limits.max_warnings,
                                 [&](const std::string& k) { return at({k}); });
  }
  const auto& objs = j["objects"];
  if (objs.empty()) return make_error(parse_errc::empty_answer, "\"objects\" is empty", at({"objects"}));
  if (strict && objs.size() > options.form.max_objects)
    return make_error(parse_errc::too_many_items, "strict: more than " + std::to_string(options.form.max_objects) + " objects",
                      at({"objects", options.form.max_objects}));
  const std::size_t min_points = strict ? options.form.min_points : std::max<std::size_t>(3, options.min_points);
  std::size_t items = 0;
  for (std::size_t i = 0; i < objs.size(); ++i) {
    const auto& o = objs[i];
    const std::string name = "object " + std::to_string(i) + ": ";
    if (!o.is_object() || !o.contains("label") || !o["label"].is_string() || o["label"].get_ref<const std::string&>().empty())
      return make_error(parse_errc::missing_label, name + "needs a non-empty \"label\"", at({"objects", i}), i);
    if (!strict)
      json_answer::warn_extra_keys(o, {"label", "points"}, out.warnings, limits.max_warnings,
                                   [&](const std::string& k) { return at({"objects", i, k}); });
    if (strict) {
      if (auto k = json_answer::first_extra_key(o, {"label", "points"}))
        return make_error(parse_errc::unexpected_character, name + "strict: unknown key \"" + *k + "\"",
                          at({"objects", i, *k}), i);
      const auto& l = o["label"].get_ref<const std::string&>();
      const auto chars = static_cast<std::size_t>(
          std::count_if(l.begin(), l.end(), [](char c) { return (static_cast<unsigned char>(c) & 0xC0) != 0x80; }));
      if (chars > options.form.max_label_bytes)
        return make_error(parse_errc::bad_value,
                          name + "strict: a label longer than " + std::to_string(options.form.max_label_bytes) + " characters",
                          at({"objects", i, "label"}), i);
    }
    if (!o.contains("points") || !o["points"].is_array() || o["points"].size() < min_points)
      return make_error(parse_errc::missing_field, name + "needs \"points\" with at least " + std::to_string(min_points) + " [x, y]",
                        at({"objects", i, "points"}), i);
    if (strict && o["points"].size() > options.form.max_points)
      return make_error(parse_errc::too_many_items, name + "strict: more than " + std::to_string(options.form.max_points) + " points",
                        at({"objects", i, "points", options.form.max_points}), i);
    asm_object ao;
    ao.label = o["label"].get<std::string>();
    ao.offset = at({"objects", i});
    const auto& pts = o["points"];
    if (++items > limits.max_items) return make_error(parse_errc::too_many_items, "too many objects and points", ao.offset, i);
    for (std::size_t k = 0; k < pts.size(); ++k) {
      const auto& p = pts[k];
      if (++items > limits.max_items)
        return make_error(parse_errc::too_many_items, "too many objects and points", at({"objects", i, "points", k}), i);
      if (!p.is_array() || p.size() != 2)
        return make_error(parse_errc::bad_tuple, name + "a point must be [x, y]", at({"objects", i, "points", k}), i);
      for (std::size_t a = 0; a < 2; ++a) {
        if (!p[a].is_number())
          return make_error(parse_errc::bad_number, name + "a coordinate is not a number", at({"objects", i, "points", k, a}), i);
        const double v = p[a].get<double>();
        if (!(v >= 0.0 && v <= 1.0))
          return make_error(parse_errc::value_out_of_range, name + "coordinates must be in [0, 1]",
                            at({"objects", i, "points", k, a}), i);
      }
      ao.points_n.emplace_back(p[0].get<double>(), p[1].get<double>());
    }
    out.objects.push_back(std::move(ao));
  }
  return out;
}

}  // namespace gvla
