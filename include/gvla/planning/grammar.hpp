// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Constrained decoding of the 3DAgent path answer: the llama.cpp GBNF grammar of
/// the canonical text answer (and its reasoning variant), the JSON schema of the JSON
/// answer, a GBNF of the JSON answer for llama.cpp, and the JSON answer's parser. (The
/// ASM answer's twins are in perception/asm_grammar.hpp.)
///
/// **Exact in both directions.** `path_gbnf(form)` admits exactly the texts that
/// `parse_path(text, {.strict = true, .form = form})` accepts: every string the grammar
/// admits parses strictly without a warning, and every canonical answer (1 to
/// `form.max_points` points, every action, at most `form.max_action_run` actions in a
/// row, numbers with 1 to 3 decimals in [0, 1]) is admitted. Tested with a GBNF
/// recogniser of llama.cpp's semantics on generated and mutated answers.
///
/// Path grammar (GBNF, default form; `think` and `think?` only in the reasoning variant):
/// ```
/// root   ::= think? "<ans>[" lead point (sep lead point){0,19} trail "]</ans>"
/// lead   ::= (action sep){0,3}
/// trail  ::= (sep action){0,3}
/// point  ::= "(" num sep num sep num ")"
/// action ::= "<action>" ("Open Gripper" | "Close Gripper" | "Grasp") "</action>"
/// num    ::= "0." [0-9]{1,3} | "1." "0"{1,3}
/// sep    ::= "," " "?
/// think  ::= "<think>"? [^<]{0,8192} "</think>" "\n"{0,2}
/// ```
/// Whitespace and digits are bounded (a grammar with `[ \n]*` lets a sampler loop on blanks).
///
/// **Reasoning models.** llama.cpp applies a grammar from the first generated token, so a
/// model that thinks first needs the reasoning variant (`form.reasoning = true`,
/// `gvla grammar path --reasoning`); run the server with `--reasoning-format deepseek`
/// (or send `"reasoning_format": "deepseek"`) so that the thought comes back in
/// `reasoning_content` and `content` holds the answer alone. vLLM started with
/// `--reasoning-parser <name>` (e.g. `deepseek_r1`, `qwen3`) constrains only the text after
/// the reasoning, so there the plain grammar is right; Ollama (`"think": true`) returns
/// the thought in `message.thinking` and takes only JSON schemas (`format`).
///
/// **JSON answer** (the twin): `{"steps": [{"point": [x, y, z]}, {"action": "Grasp"}, ...]}`.
/// `path_json_schema()` (draft 2020-12) requires x, y, z numbers in [0, 1], each step
/// exactly one of "point" / "action", 1 to 83 steps (20 points with 3 actions around
/// each). llama.cpp's schema conversion drops `minimum`/`maximum`, so for llama.cpp the
/// JSON form is sent as a GBNF, `path_json_gbnf()`, which admits only schema-valid
/// documents: numbers `0`, `1`, `0.d...` (at most 16 decimals, llama.cpp's own JSON
/// number bound) and `1.0...`, at most 20 points, `" "?` between tokens.
/// `path_constraint(kind::json_schema)` carries both (`output_constraint::gbnf`).

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/planning/path_parser.hpp"
#include "gvla/planning/prompt.hpp"
#include "gvla/text/answer.hpp"
#include "gvla/text/number.hpp"

#if GVLA_HEADER_BODIES
#include "gvla/text/json_answer.hpp"

#include <nlohmann/json.hpp>
#else
#include <nlohmann/json_fwd.hpp>  // the schema functions return nlohmann::json: include <nlohmann/json.hpp> to use it
#endif

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

namespace detail {

/// @brief The `root`, `lead`, `trail` rules over items named `point` / `action`.
[[nodiscard]] GVLA_INLINE std::string path_steps_gbnf(const path_form& form, std::string_view open, std::string_view close,
                                                 bool reasoning)
#if GVLA_HEADER_BODIES
{
  using canonical::gbnf_literal;
  const bool acts = form.max_action_run > 0;
  const std::string run = std::to_string(form.max_action_run);
  std::string g = "root ::= ";
  if (reasoning) g += "think? ";
  g += gbnf_literal(open) + (acts ? " lead" : "") + " point";
  if (form.max_points > 1)
    g += " (sep" + std::string(acts ? " lead" : "") + " point){0," + std::to_string(form.max_points - 1) + "}";
  g += std::string(acts ? " trail " : " ") + gbnf_literal(close) + "\n";
  if (acts) {
    g += "lead ::= (action sep){0," + run + "}\n";
    g += "trail ::= (sep action){0," + run + "}\n";
  }
  return g;
}
#else
;
#endif

}  // namespace detail

/// @brief The llama.cpp GBNF grammar of the canonical path answer (see the file doc).
/// @pre `form.max_points >= 1`.
[[nodiscard]] GVLA_INLINE std::string path_gbnf(const path_form& form = {})
#if GVLA_HEADER_BODIES
{
  using namespace vocabulary;
  using canonical::gbnf_literal;
  std::string actions;
  for (std::size_t i = 0; i < action_names.size(); ++i) {
    if (i) actions += " | ";
    actions += gbnf_literal(action_names[i]);
  }
  std::string g;
  g += "# gvla 3DAgent path answer: exactly what gvla::parse_path accepts in strict mode\n";
  g += detail::path_steps_gbnf(form, std::string(answer_open) + "[", "]" + std::string(answer_close), form.reasoning);
  g += "point ::= \"(\" num sep num sep num \")\"\n";
  g += "action ::= " + gbnf_literal(action_open) + " (" + actions + ") " + gbnf_literal(action_close) + "\n";
  g += canonical::gbnf_common_rules(form.reasoning ? std::optional<std::size_t>(form.max_reasoning_chars) : std::nullopt);
  return g;
}
#else
;
#endif

/// @brief Most steps of a JSON path answer: every point with a full action run before it, and one after.
[[nodiscard]] constexpr std::size_t max_json_steps(const path_form& form) noexcept {
  return form.max_points + (form.max_points + 1) * form.max_action_run;
}

/// @brief A GBNF of the JSON path answer for llama.cpp (see the file doc): every document
/// it admits is valid against `path_json_schema(form)` and parses strictly with
/// `parse_path_json`; its point and action-run bounds are those of `form`.
[[nodiscard]] GVLA_INLINE std::string path_json_gbnf(const path_form& form = {})
#if GVLA_HEADER_BODIES
{
  using canonical::gbnf_literal;
  std::string actions;
  for (std::size_t i = 0; i < vocabulary::action_names.size(); ++i) {
    if (i) actions += " | ";
    actions += gbnf_literal("\"" + std::string(vocabulary::action_names[i]) + "\"");
  }
  std::string g;
  g += "# gvla 3DAgent path answer, JSON form: only documents valid against gvla's path JSON schema\n";
  g += detail::path_steps_gbnf(form, "{\"steps\":[", "]}", false);
  // Between JSON tokens: " "? (bounded).
  g += "point ::= \"{\\\"point\\\":\" ws \"[\" ws jnum ws \",\" ws jnum ws \",\" ws jnum ws \"]}\"\n";
  g += "action ::= \"{\\\"action\\\":\" ws (" + actions + ") \"}\"\n";
  g += "sep ::= \",\" \" \"?\n";
  g += "ws ::= \" \"?\n";
  g += "jnum ::= \"0\" (\".\" [0-9]{1,16})? | \"1\" (\".\" \"0\"{1,16})?\n";
  return g;
}
#else
;
#endif

/// @brief The JSON schema of the JSON path answer (draft 2020-12 subset that vLLM /
/// OpenAI-style structured outputs accept); `parse_path_json` in strict mode accepts
/// exactly the documents valid against it.
[[nodiscard]] GVLA_INLINE nlohmann::json path_json_schema(const path_form& form = {})
#if GVLA_HEADER_BODIES
{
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
          {"properties",
           {{"steps",
             {{"type", "array"}, {"minItems", 1}, {"maxItems", max_json_steps(form)}, {"items", {{"anyOf", {point, action}}}}}}}},
          {"required", {"steps"}},
          {"additionalProperties", false}};
}
#else
;
#endif

/// @brief The output constraint for a backend: the path grammar (`gbnf`), or the schema
/// (`json_schema`) with its GBNF twin `path_json_gbnf` for llama.cpp.
[[nodiscard]] GVLA_INLINE output_constraint path_constraint(output_constraint::kind k, const path_form& form = {})
#if GVLA_HEADER_BODIES
{
  if (k == output_constraint::kind::gbnf) return {k, path_gbnf(form), {}};
  if (k == output_constraint::kind::json_schema) return {k, path_json_schema(form).dump(), path_json_gbnf(form)};
  return {};
}
#else
;
#endif

/// @brief The canonical text answer of a path (what the grammar emits): 3 decimals,
/// coordinates clamped into the grammar's range [0, 1].
[[nodiscard]] GVLA_INLINE std::string to_answer_text(const unit_path& path)
#if GVLA_HEADER_BODIES
{
  std::string s(vocabulary::answer_open);
  s += '[';
  for (std::size_t i = 0; i < path.size(); ++i) {
    if (i) s += ", ";
    if (path[i].is_point()) {
      s += '(';
      for (int a = 0; a < 3; ++a) {
        if (a) s += ", ";
        const double v = std::isfinite(path[i].p_unit[a]) ? std::min(1.0, std::max(0.0, path[i].p_unit[a])) : 0.0;
        text::append_fixed(s, v, 3);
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
#else
;
#endif

/// @brief The JSON answer of a path (the schema's format).
[[nodiscard]] GVLA_INLINE nlohmann::json to_answer_json(const unit_path& path)
#if GVLA_HEADER_BODIES
{
  nlohmann::json steps = nlohmann::json::array();
  for (const auto& s : path) {
    if (s.is_point()) steps.push_back({{"point", {s.p_unit.x(), s.p_unit.y(), s.p_unit.z()}}});
    else steps.push_back({{"action", std::string(to_string(s.action))}});
  }
  return {{"steps", steps}};
}
#else
;
#endif

/// @brief Parses the JSON path answer (see the file doc); tolerant of a reasoning block
/// and code fences (warned) unless strict.
///
/// Errors (`parse_errc`; the offset is at the offending value, the index is the step):
/// `too_large`, `too_deep`, `unexpected_character` (not JSON, at the byte where it stops
/// being JSON), `bad_number` (a number literal too large for a double, at it; a
/// coordinate that is not a number), `missing_field` (no "steps", a step with neither
/// "point" nor "action"), `bad_value` ("steps" not an array; a step with both "point"
/// and "action"; a member name twice in one object, at the second), `empty_answer`, `bad_tuple` (a point not of 3 numbers),
/// `unknown_action`, `too_many_items` (past `limits.max_items`). A key the format does not
/// name is ignored with an `unknown_key` warning (at its value).
///
/// **Strict** (`settings.strict`): the text must be exactly one JSON document valid
/// against `path_json_schema(settings.form)` (JSON whitespace around it only; no
/// reasoning, fences or prose: `settings.form.reasoning` does not apply to the JSON form,
/// whose grammar and schema have no preamble); additionally `value_out_of_range` (a coordinate outside
/// [0, 1]), `too_many_items` (more than `max_json_steps(form)` steps) and
/// `unexpected_character` (a key the schema does not name).
[[nodiscard]] GVLA_INLINE result<parsed_path> parse_path_json(std::string_view text, const path_parse_settings& settings = {})
#if GVLA_HEADER_BODIES
{
  if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
  parsed_path out;
  std::size_t base = 0;
  auto doc = json_answer::locate(text, settings.limits, out.warnings, base, settings.strict);
  if (!doc) return forward_error(doc.error());
  out.block = answer_block{base, text.size()};
  const auto& j = *doc;
  using json_answer::key;
  auto at = [&](std::initializer_list<key> path) { return json_answer::offset_of(text, base, path); };
  if (!j.is_object() || !j.contains("steps"))
    return make_error(parse_errc::missing_field, "expected an object with \"steps\"", base);
  if (settings.strict) {
    if (auto k = json_answer::first_extra_key(j, {"steps"}))
      return make_error(parse_errc::unexpected_character, "strict: unknown key \"" + *k + "\"", at({*k}));
  } else {
    json_answer::warn_extra_keys(j, {"steps"}, out.warnings, settings.limits.max_warnings,
                                 [&](const std::string& k) { return at({k}); });
  }
  const auto& steps = j["steps"];
  if (!steps.is_array()) return make_error(parse_errc::bad_value, "\"steps\" must be an array", at({"steps"}));
  if (steps.empty()) return make_error(parse_errc::empty_answer, "\"steps\" is empty", at({"steps"}));
  const std::size_t most = settings.strict ? std::min(settings.limits.max_items, max_json_steps(settings.form))
                                           : settings.limits.max_items;
  if (steps.size() > most)
    return make_error(parse_errc::too_many_items, "more than " + std::to_string(most) + " steps", at({"steps", most}));
  for (std::size_t i = 0; i < steps.size(); ++i) {
    const auto& s = steps[i];
    const std::string name = "step " + std::to_string(i) + ": ";
    const bool has_point = s.is_object() && s.contains("point"), has_action = s.is_object() && s.contains("action");
    if (has_point && has_action)
      return make_error(parse_errc::bad_value, name + "a step is either a \"point\" or an \"action\", not both",
                        at({"steps", i, "action"}), i);
    if (settings.strict && (has_point || has_action)) {
      if (auto k = json_answer::first_extra_key(s, {has_point ? "point" : "action"}))
        return make_error(parse_errc::unexpected_character, name + "strict: unknown key \"" + *k + "\"",
                          at({"steps", i, *k}), i);
    } else if (!settings.strict) {
      json_answer::warn_extra_keys(s, {"point", "action"}, out.warnings, settings.limits.max_warnings,
                                   [&](const std::string& k) { return at({"steps", i, k}); });
    }
    if (has_point) {
      const auto& p = s["point"];
      if (!p.is_array() || p.size() != 3)
        return make_error(parse_errc::bad_tuple, name + "\"point\" must be [x, y, z]", at({"steps", i, "point"}), i);
      Eigen::Vector3d v;
      for (std::size_t a = 0; a < 3; ++a) {
        if (!p[a].is_number())
          return make_error(parse_errc::bad_number, name + "a coordinate is not a number", at({"steps", i, "point", a}), i);
        v[static_cast<Eigen::Index>(a)] = p[a].get<double>();
        if (settings.strict && !(v[static_cast<Eigen::Index>(a)] >= 0.0 && v[static_cast<Eigen::Index>(a)] <= 1.0))
          return make_error(parse_errc::value_out_of_range, name + "strict: a coordinate outside [0, 1]",
                            at({"steps", i, "point", a}), i);
      }
      out.steps.push_back(path_step::point(v, at({"steps", i})));
    } else if (has_action) {
      const auto& a = s["action"];
      const auto* name_ptr = a.is_string() ? a.get_ptr<const std::string*>() : nullptr;
      const auto it = name_ptr ? std::find(vocabulary::action_names.begin(), vocabulary::action_names.end(), *name_ptr)
                               : vocabulary::action_names.end();
      if (it == vocabulary::action_names.end())
        return make_error(parse_errc::unknown_action,
                          name + "\"action\" must be \"Open Gripper\", \"Close Gripper\" or \"Grasp\"",
                          at({"steps", i, "action"}), i);
      out.steps.push_back(path_step::act(static_cast<gripper_action>(it - vocabulary::action_names.begin()), at({"steps", i})));
    } else {
      return make_error(parse_errc::missing_field, name + "needs \"point\" or \"action\"", at({"steps", i}), i);
    }
  }
  return out;
}
#else
;
#endif

}  // namespace gvla
