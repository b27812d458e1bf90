// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Constrained decoding: llama.cpp GBNF grammars and JSON-schema twins for the
/// 3DAgent path answer and the ASM answer, and the parsers of the JSON answer format.
///
/// The grammars are built from the same definitions as the parsers (the tags and the
/// action names in `gvla::vocabulary`), and emit only the canonical form, so every
/// string a grammar admits parses with `parse_path(..., strict)` / `parse_asm_answer`
/// without a single warning (tested by expanding the grammar text randomly).
///
/// Path grammar (GBNF):
/// ```
/// root   ::= "<ans>[" step ("," ws step)* "]</ans>"
/// step   ::= point | action
/// point  ::= "(" num "," ws num "," ws num ")"
/// action ::= "<action>" ("Open Gripper" | "Close Gripper" | "Grasp") "</action>"
/// num    ::= "0." [0-9] [0-9]? [0-9]? | "1.0" "0"? "0"?
/// ws     ::= " "?
/// ```
/// Whitespace and digits are bounded (a grammar with `[ \n]*` lets a sampler loop on
/// blanks). The point limit (20) is not in the grammar; the validator checks it.
///
/// JSON path answer (the twin): `{"steps": [{"point": [x, y, z]}, {"action": "Grasp"}, ...]}`
/// with x, y, z numbers in [0, 1] and the action one of the vocabulary's names.
/// JSON ASM answer: `{"objects": [{"label": "cube", "points": [[x, y], ...]}, ...]}`
/// (at least 3 points each, numbers in [0, 1], origin bottom-left).

#include "gvla/core/result.hpp"
#include "gvla/perception/asm_parser.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/planning/path_parser.hpp"
#include "gvla/planning/prompt.hpp"
#include "gvla/text/answer.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

namespace detail {

/// @brief `s` as a GBNF string literal.
[[nodiscard]] inline std::string gbnf_literal(std::string_view s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

}  // namespace detail

/// @brief The llama.cpp GBNF grammar of the canonical path answer (see the file doc).
[[nodiscard]] inline std::string path_gbnf() {
  using namespace vocabulary;
  std::string actions;
  for (std::size_t i = 0; i < action_names.size(); ++i) {
    if (i) actions += " | ";
    actions += detail::gbnf_literal(action_names[i]);
  }
  std::string g;
  g += "# gvla 3DAgent path answer (canonical form; parses with gvla::parse_path without warnings)\n";
  g += "root ::= " + detail::gbnf_literal(std::string(answer_open) + "[") + " step (\",\" ws step)* " +
       detail::gbnf_literal("]" + std::string(answer_close)) + "\n";
  g += "step ::= point | action\n";
  g += "point ::= \"(\" num \",\" ws num \",\" ws num \")\"\n";
  g += "action ::= " + detail::gbnf_literal(action_open) + " (" + actions + ") " + detail::gbnf_literal(action_close) + "\n";
  g += "num ::= \"0.\" [0-9] [0-9]? [0-9]? | \"1.0\" \"0\"? \"0\"?\n";
  g += "ws ::= \" \"?\n";
  return g;
}

/// @brief The llama.cpp GBNF grammar of the canonical ASM answer (the canonical form
/// documented in perception/asm_parser.hpp; at least 3 points per object).
[[nodiscard]] inline std::string asm_gbnf() {
  using namespace vocabulary;
  std::string g;
  g += "# gvla ASM answer (canonical form; parses with gvla::parse_asm_answer without warnings)\n";
  g += "root ::= " + detail::gbnf_literal(std::string(answer_open) + "[") + " object (\",\" ws object)* " +
       detail::gbnf_literal("]" + std::string(answer_close)) + "\n";
  g += "object ::= \"[\" label \",\" ws point \",\" ws point \",\" ws point (\",\" ws point)* \"]\"\n";
  g += "label ::= [A-Za-z] [A-Za-z0-9_-]? [A-Za-z0-9_-]? [A-Za-z0-9_-]? (\" \" [A-Za-z] [A-Za-z0-9_-]? [A-Za-z0-9_-]?)?\n";
  g += "point ::= \"(\" num \",\" ws num \")\"\n";
  g += "num ::= \"0.\" [0-9] [0-9]? [0-9]? | \"1.0\" \"0\"? \"0\"?\n";
  g += "ws ::= \" \"?\n";
  return g;
}

/// @brief The JSON schema of the JSON path answer (draft 2020-12 subset that vLLM /
/// OpenAI-style structured outputs accept).
[[nodiscard]] inline nlohmann::json path_json_schema() {
  nlohmann::json names = nlohmann::json::array();
  for (auto n : vocabulary::action_names) names.push_back(std::string(n));
  const nlohmann::json coord = {{"type", "number"}, {"minimum", 0}, {"maximum", 1}};
  const nlohmann::json point = {{"type", "object"},
                                {"properties", {{"point", {{"type", "array"}, {"items", coord}, {"minItems", 3}, {"maxItems", 3}}}}},
                                {"required", {"point"}},
                                {"additionalProperties", false}};
  const nlohmann::json action = {{"type", "object"},
                                 {"properties", {{"action", {{"type", "string"}, {"enum", names}}}}},
                                 {"required", {"action"}},
                                 {"additionalProperties", false}};
  return {{"$schema", "https://json-schema.org/draft/2020-12/schema"},
          {"title", "gvla 3DAgent path answer"},
          {"type", "object"},
          {"properties", {{"steps", {{"type", "array"}, {"minItems", 1}, {"items", {{"anyOf", {point, action}}}}}}}},
          {"required", {"steps"}},
          {"additionalProperties", false}};
}

/// @brief The JSON schema of the JSON ASM answer.
[[nodiscard]] inline nlohmann::json asm_json_schema() {
  const nlohmann::json coord = {{"type", "number"}, {"minimum", 0}, {"maximum", 1}};
  const nlohmann::json point = {{"type", "array"}, {"items", coord}, {"minItems", 2}, {"maxItems", 2}};
  const nlohmann::json object = {
      {"type", "object"},
      {"properties", {{"label", {{"type", "string"}, {"minLength", 1}}}, {"points", {{"type", "array"}, {"items", point}, {"minItems", 3}}}}},
      {"required", {"label", "points"}},
      {"additionalProperties", false}};
  return {{"$schema", "https://json-schema.org/draft/2020-12/schema"},
          {"title", "gvla ASM answer"},
          {"type", "object"},
          {"properties", {{"objects", {{"type", "array"}, {"minItems", 1}, {"items", object}}}}},
          {"required", {"objects"}},
          {"additionalProperties", false}};
}

/// @brief The output constraint for a backend: the path grammar (`gbnf`) or schema (`json_schema`).
[[nodiscard]] inline output_constraint path_constraint(output_constraint::kind k) {
  if (k == output_constraint::kind::gbnf) return {k, path_gbnf()};
  if (k == output_constraint::kind::json_schema) return {k, path_json_schema().dump()};
  return {};
}

/// @brief The canonical text answer of a path (what the grammar emits): 3 decimals,
/// coordinates clamped into the grammar's range [0, 1].
[[nodiscard]] inline std::string to_answer_text(const unit_path& path) {
  std::string s(vocabulary::answer_open);
  s += '[';
  for (std::size_t i = 0; i < path.size(); ++i) {
    if (i) s += ", ";
    if (path[i].is_point()) {
      s += '(';
      for (int a = 0; a < 3; ++a) {
        if (a) s += ", ";
        const double v = std::isfinite(path[i].p_unit[a]) ? std::min(1.0, std::max(0.0, path[i].p_unit[a])) : 0.0;
        detail::append_fixed(s, v, 3);
      }
      s += ')';
    } else {
      s += vocabulary::action_open;
      s += to_string(path[i].action);
      s += vocabulary::action_close;
    }
  }
  s += ']';
  s += vocabulary::answer_close;
  return s;
}

/// @brief The JSON answer of a path (the schema's format).
[[nodiscard]] inline nlohmann::json to_answer_json(const unit_path& path) {
  nlohmann::json steps = nlohmann::json::array();
  for (const auto& s : path) {
    if (s.is_point()) steps.push_back({{"point", {s.p_unit.x(), s.p_unit.y(), s.p_unit.z()}}});
    else steps.push_back({{"action", std::string(to_string(s.action))}});
  }
  return {{"steps", steps}};
}

namespace detail {
using text::is_ascii_space;
using text::json_nesting;
using text::push_warning;
using text::rfind_tag;
using text::scan_json_nesting;

/// @brief The JSON document inside a model's output: after the last `</think>`, with
/// whitespace and markdown fences around it dropped. Checks size and nesting depth
/// (nlohmann::json recurses, so depth is bounded before parsing).
[[nodiscard]] inline result<nlohmann::json> locate_json(std::string_view text, const parse_limits& limits,
                                                        std::vector<parse_warning>& warnings, std::size_t& base) {
  if (text.size() > limits.max_input_bytes)
    return make_error(parse_errc::too_large, "input larger than " + std::to_string(limits.max_input_bytes) + " bytes",
                      std::size_t{0});
  std::size_t b = 0, e = text.size();
  if (auto close = rfind_tag(text, 0, text.size(), "think", true)) {
    b = close->pos + close->len;
    push_warning(warnings, limits.max_warnings, warning_kind::reasoning_block, close->pos, "reasoning dropped");
  }
  while (b < e && is_ascii_space(text[b])) ++b;
  while (e > b && is_ascii_space(text[e - 1])) --e;
  if (e - b >= 3 && text.substr(b, 3) == "```") {
    push_warning(warnings, limits.max_warnings, warning_kind::code_fence, b, "markdown code fence dropped");
    b += 3;
    while (b < e && text[b] != '\n' && text[b] != '{') ++b;
    if (e - b >= 3 && text.substr(e - 3, 3) == "```") e -= 3;
  }
  if (b >= e) return make_error(parse_errc::empty_answer, "no JSON document", b);
  if (const json_nesting n = scan_json_nesting(text, b, e, limits.max_depth, false);
      n.too_deep_at != std::string_view::npos)
    return make_error(parse_errc::too_deep, "JSON nested deeper than " + std::to_string(limits.max_depth),
                      n.too_deep_at);
  base = b;
  auto j = nlohmann::json::parse(text.substr(b, e - b), nullptr, false);
  if (j.is_discarded()) {
    // Re-run with exceptions to learn the byte position (nlohmann reports it 1-based).
    try {
      const auto again = nlohmann::json::parse(text.substr(b, e - b));
      static_cast<void>(again);
    } catch (const nlohmann::json::parse_error& pe) {
      const std::size_t at = b + (pe.byte > 0 ? pe.byte - 1 : 0);
      return make_error(parse_errc::unexpected_character, "not valid JSON", std::min(at, text.size()));
    } catch (const nlohmann::json::exception&) {
      // e.g. out_of_range 406: a number literal too large for a double ("88e850").
      return make_error(parse_errc::bad_number, "a JSON number is out of range", b);
    }
    return make_error(parse_errc::unexpected_character, "not valid JSON", b);
  }
  return j;
}

}  // namespace detail

/// @brief Parses the JSON path answer (see the file doc); tolerant of a reasoning block
/// and code fences (warned). Errors (`parse_errc`, offset at the document, index = step):
/// `too_large`, `too_deep`, `unexpected_character` (not JSON), `missing_field` (no
/// "steps", a step with neither "point" nor "action"), `empty_answer`, `bad_tuple` (a
/// point not of 3 numbers), `bad_number` (a non-number coordinate), `unknown_action`,
/// `too_many_items`; `planning_errc::invalid_settings` for settings that fail `validate()`.
[[nodiscard]] inline result<parsed_path> parse_path_json(std::string_view text, const path_parse_settings& settings = {}) {
  if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
  parsed_path out;
  std::size_t base = 0;
  auto doc = detail::locate_json(text, settings.limits, out.warnings, base);
  if (!doc) return forward_error(doc.error());
  out.block = answer_block{base, text.size()};
  const auto& j = *doc;
  if (!j.is_object() || !j.contains("steps"))
    return make_error(parse_errc::missing_field, "expected an object with \"steps\"", base);
  const auto& steps = j["steps"];
  if (!steps.is_array()) return make_error(parse_errc::bad_value, "\"steps\" must be an array", base);
  if (steps.empty()) return make_error(parse_errc::empty_answer, "\"steps\" is empty", base);
  if (steps.size() > settings.limits.max_items)
    return make_error(parse_errc::too_many_items, "more than " + std::to_string(settings.limits.max_items) + " steps", base);
  for (std::size_t i = 0; i < steps.size(); ++i) {
    const auto& s = steps[i];
    if (s.is_object() && s.contains("point")) {
      const auto& p = s["point"];
      if (!p.is_array() || p.size() != 3)
        return make_error(parse_errc::bad_tuple, "step " + std::to_string(i) + ": \"point\" must be [x, y, z]", base, i);
      Eigen::Vector3d v;
      for (std::size_t a = 0; a < 3; ++a) {
        if (!p[a].is_number())
          return make_error(parse_errc::bad_number, "step " + std::to_string(i) + ": a coordinate is not a number", base, i);
        v[static_cast<Eigen::Index>(a)] = p[a].get<double>();
      }
      out.steps.push_back(path_step::point(v, base));
    } else if (s.is_object() && s.contains("action")) {
      const auto& a = s["action"];
      bool found = false;
      if (a.is_string()) {
        const std::string name = a.get<std::string>();
        for (std::size_t k = 0; k < vocabulary::action_names.size(); ++k)
          if (name == vocabulary::action_names[k]) {
            out.steps.push_back(path_step::act(static_cast<gripper_action>(k), base));
            found = true;
          }
      }
      if (!found)
        return make_error(parse_errc::unknown_action,
                          "step " + std::to_string(i) + ": \"action\" must be \"Open Gripper\", \"Close Gripper\" or \"Grasp\"",
                          base, i);
    } else {
      return make_error(parse_errc::missing_field, "step " + std::to_string(i) + ": needs \"point\" or \"action\"", base, i);
    }
  }
  return out;
}

/// @brief Parses the JSON ASM answer into the ASM parser's result type. Errors as
/// `parse_path_json`, plus `missing_label` and `value_out_of_range` (a coordinate
/// outside [0, 1]); index = object.
[[nodiscard]] inline result<asm_answer> parse_asm_json(std::string_view text, const parse_limits& limits = {}) {
  asm_answer out;
  std::size_t base = 0;
  auto doc = detail::locate_json(text, limits, out.warnings, base);
  if (!doc) return forward_error(doc.error());
  out.block = answer_block{base, text.size()};
  const auto& j = *doc;
  if (!j.is_object() || !j.contains("objects") || !j["objects"].is_array())
    return make_error(parse_errc::missing_field, "expected an object with an \"objects\" array", base);
  const auto& objs = j["objects"];
  if (objs.empty()) return make_error(parse_errc::empty_answer, "\"objects\" is empty", base);
  std::size_t items = 0;
  for (std::size_t i = 0; i < objs.size(); ++i) {
    const auto& o = objs[i];
    const std::string at = "object " + std::to_string(i) + ": ";
    if (!o.is_object() || !o.contains("label") || !o["label"].is_string() || o["label"].get<std::string>().empty())
      return make_error(parse_errc::missing_label, at + "needs a non-empty \"label\"", base, i);
    if (!o.contains("points") || !o["points"].is_array() || o["points"].size() < 3)
      return make_error(parse_errc::missing_field, at + "needs \"points\" with at least 3 [x, y]", base, i);
    asm_object ao;
    ao.label = o["label"].get<std::string>();
    ao.offset = base;
    for (const auto& p : o["points"]) {
      if (++items > limits.max_items) return make_error(parse_errc::too_many_items, "too many points", base, i);
      if (!p.is_array() || p.size() != 2) return make_error(parse_errc::bad_tuple, at + "a point must be [x, y]", base, i);
      if (!p[0].is_number() || !p[1].is_number())
        return make_error(parse_errc::bad_number, at + "a coordinate is not a number", base, i);
      const Eigen::Vector2d v(p[0].get<double>(), p[1].get<double>());
      if (!(v.array() >= 0.0).all() || !(v.array() <= 1.0).all())
        return make_error(parse_errc::value_out_of_range, at + "coordinates must be in [0, 1]", base, i);
      ao.points_n.push_back(v);
    }
    out.objects.push_back(std::move(ao));
  }
  return out;
}

}  // namespace gvla
