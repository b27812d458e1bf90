// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief LLM-as-a-judge: the prompt that asks whether a finished episode achieved its
/// task (no ground truth), and the tolerant parser of its answer.

#include "gvla/core/config.hpp"
#include "gvla/knowledge/item.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/text/answer.hpp"

#if GVLA_HEADER_BODIES
#include "gvla/text/json_reader.hpp"

#include <nlohmann/json.hpp>
#endif

#include <algorithm>
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief A finished task, as the judge and the extractor see it.
struct episode_summary {
  std::string task;           ///< the instruction
  std::string scene_summary;  ///< the objects and their positions (e.g. the planner's object list)
  std::string trajectory;     ///< the executed path / actions and what was observed, as text
  std::vector<std::string> tags{};  ///< copied onto every item learnt from the episode
};

/// @brief The judge's answer.
struct judge_verdict {
  outcome status{outcome::failure};
  std::string thoughts;  ///< the short reason
  friend bool operator==(const judge_verdict&, const judge_verdict&) = default;
};

/// @brief A parsed verdict and the deviations tolerated on the way.
struct judge_parse {
  judge_verdict verdict;
  std::vector<parse_warning> warnings;
};

/// @brief The judge's chat: a system message with the rules and a user message with the
/// episode. The model is asked for two lines, `Thoughts: ...` and `Status: success` (or
/// `failure`), or the JSON twin `{"thoughts": "...", "status": "success"}`.
[[nodiscard]] GVLA_INLINE std::vector<chat_message> judge_messages(const episode_summary& ep)
#if GVLA_HEADER_BODIES
{
  std::vector<chat_message> m;
  m.push_back(chat_message{
      chat_role::system,
      "You are an expert evaluator of robot manipulation episodes. You are given the task instruction, a "
      "summary of the scene, and the trajectory the robot executed (end-effector waypoints, gripper actions "
      "and what was observed). Decide whether the robot achieved the task. There is no ground truth: judge "
      "only from the evidence given, and answer failure when the evidence shows the goal was not reached or "
      "when the trajectory cannot have achieved it (wrong object, missing grasp, collision, gripper never "
      "closed or opened where needed).\n\n"
      "Answer in exactly this format, two lines, nothing else:\n"
      "Thoughts: <your short reasoning, one to three sentences>\n"
      "Status: success | failure\n\n"
      "Alternatively you may answer with one JSON object: {\"thoughts\": \"...\", \"status\": \"success\"}."});
  std::string user = "Task: " + ep.task + "\n\nScene:\n" + (ep.scene_summary.empty() ? "(not given)" : ep.scene_summary) +
                     "\n\nExecuted trajectory:\n" + (ep.trajectory.empty() ? "(empty)" : ep.trajectory) +
                     "\n\nDid the robot achieve the task?";
  m.push_back(chat_message{chat_role::user, std::move(user)});
  return m;
}
#else
;
#endif

namespace detail {

/// @brief Normalises a verdict word: success / failure, or nullopt.
[[nodiscard]] GVLA_INLINE std::optional<outcome> verdict_word(std::string_view v, bool& exact)
#if GVLA_HEADER_BODIES
{
  std::string low;
  for (char c : v) low.push_back(text::ascii_lower(c));
  exact = (low == v) && (v == "success" || v == "failure");
  // Strip quotes and a final full stop.
  auto strip = [](std::string& s) {
    while (!s.empty() && (s.front() == '"' || s.front() == '\'' || s.front() == '[' || s.front() == '<')) s.erase(s.begin());
    while (!s.empty() && (s.back() == '"' || s.back() == '\'' || s.back() == '.' || s.back() == ']' || s.back() == '>' ||
                          s.back() == '!'))
      s.pop_back();
  };
  strip(low);
  for (const char* w : {"success", "successful", "succeeded", "succeed"})
    if (low == w) return outcome::success;
  for (const char* w : {"failure", "failed", "fail", "failing"})
    if (low == w) return outcome::failure;
  return std::nullopt;
}
#else
;
#endif

}  // namespace detail

/// @brief Parses the judge's answer.
///
/// Accepts, after dropping a reasoning block (`<think>...</think>`, or a lone `</think>`)
/// and markdown fences:
///  - the two-line form `Thoughts: ...` / `Status: success|failure` (labels in any letter
///    case, with markdown emphasis or a leading `#`/`-`/`>`, `:` or full-width `：`; the
///    thoughts may span lines up to the status line; `Reason:` / `Reasoning:` for
///    `Thoughts:`); several `Status:` lines: the last one counts;
///  - the JSON twin, an object with `"status"` and `"thoughts"` (or `"reason"`);
///  - verdict words `success`/`successful`/`succeeded` and `failure`/`failed`/`fail`, any
///    case, quoted or with a final full stop.
///
/// Strict on the fields: both the verdict and a non-empty reason are required.
/// @return the verdict and warnings; or (offsets into `text`)
///  - `parse_errc::too_large` beyond `limits.max_input_bytes`;
///  - `parse_errc::unclosed_block` for an unclosed `<think>`;
///  - `parse_errc::empty_answer` when nothing is left after the reasoning;
///  - `parse_errc::missing_field` when there is no status or no reason;
///  - `parse_errc::bad_value` when the status is neither success nor failure, or the JSON
///    twin names a member twice or holds two status (or two reason) fields under different
///    names (`"status"` and `"verdict"`): which one the model meant is unknown.
[[nodiscard]] GVLA_INLINE result<judge_parse> parse_judge(std::string_view text, const parse_limits& limits = {})
#if GVLA_HEADER_BODIES
{
  judge_parse out;
  auto& w = out.warnings;
  const std::size_t cap = limits.max_warnings;
  auto start = text::skip_reasoning(text, w, limits);
  if (!start) return forward_error(std::move(start.error()));
  const std::size_t to = text.size();
  if (text::skip_space(text, *start, to) >= to) return make_error(parse_errc::empty_answer, "no answer after the reasoning", *start);

  // The JSON twin: the first balanced {...} that parses as an object with "status".
  for (std::size_t p = text.find('{', *start), tries = 0; p != std::string_view::npos && p < to && tries < 16;
       p = text.find('{', p + 1), ++tries) {
    const std::size_t q = text::match_brace(text, p, to, limits.max_depth);
    if (q == std::string_view::npos) continue;
    nlohmann::json j;
    const text::detail::dom_parse parsed = text::detail::parse_dom(text.substr(p, q + 1 - p), j);  // one parse
    if (parsed.duplicate_at != std::string_view::npos)
      return make_error(parse_errc::bad_value,
                        "the member name \"" + text::detail::printable_key(parsed.duplicate_key) +
                            "\" appears twice in the JSON verdict",
                        p + parsed.duplicate_at);
    if (!parsed.ok || !j.is_object()) continue;
    const nlohmann::json* status = nullptr;
    const nlohmann::json* reason = nullptr;
    std::string status_key, reason_key;
    // The offset of the later of two member names in the object's text (its opening quote;
    // the object's brace when a name is written with escapes and is not found as is).
    const auto later_key = [&](const std::string& a, const std::string& b) {
      const std::string_view obj = text.substr(p, q + 1 - p);
      std::size_t best = 0;
      for (const std::string* k : {&a, &b}) {
        const std::size_t at = obj.find("\"" + *k + "\"");
        if (at == std::string_view::npos) return p;
        best = std::max(best, at);
      }
      return p + best;
    };
    bool exact_keys = true;
    for (auto it = j.begin(); it != j.end(); ++it) {
      std::string k;
      for (char c : it.key()) k.push_back(text::ascii_lower(c));
      const bool same = k == it.key();
      if (k == "status" || k == "verdict" || k == "outcome") {
        if (status)
          return make_error(parse_errc::bad_value, "the JSON verdict has two status fields (\"" +
                                                       text::detail::printable_key(status_key) + "\" and \"" +
                                                       text::detail::printable_key(it.key()) + "\")",
                            later_key(status_key, it.key()));
        status = &it.value();
        status_key = it.key();
        exact_keys = exact_keys && same && k == "status";
      } else if (k == "thoughts" || k == "thought" || k == "reason" || k == "reasoning") {
        if (reason)
          return make_error(parse_errc::bad_value, "the JSON verdict has two reason fields (\"" +
                                                       text::detail::printable_key(reason_key) + "\" and \"" +
                                                       text::detail::printable_key(it.key()) + "\")",
                            later_key(reason_key, it.key()));
        reason = &it.value();
        reason_key = it.key();
        exact_keys = exact_keys && same && k == "thoughts";
      }
    }
    if (!status) continue;
    if (!status->is_string()) return make_error(parse_errc::bad_value, "\"status\" is not a string", p);
    bool exact = true;
    const auto v = detail::verdict_word(status->get<std::string>(), exact);
    if (!v) return make_error(parse_errc::bad_value, "status is neither success nor failure", p);
    if (!reason || !reason->is_string() || reason->get<std::string>().find_first_not_of(" \t\r\n") == std::string::npos)
      return make_error(parse_errc::missing_field, "the JSON verdict has no \"thoughts\"", p);
    if (!exact || !exact_keys) text::push_warning(w, cap, warning_kind::case_normalised, p, "JSON keys or verdict normalised");
    bool fence = false;
    std::optional<std::size_t> prose;
    text::classify_outside(text, *start, p, fence, prose);
    text::classify_outside(text, q + 1, to, fence, prose);
    if (fence) text::push_warning(w, cap, warning_kind::code_fence, p, "markdown code fence dropped");
    if (prose) text::push_warning(w, cap, warning_kind::prose_around_answer, *prose, "text around the JSON verdict");
    out.verdict = judge_verdict{*v, reason->get<std::string>()};
    return out;
  }

  // The two-line form.
  const auto lines = text::split_lines(text, *start, to);
  std::optional<std::size_t> status_line;
  std::size_t status_value_begin = 0;
  std::size_t n_status = 0;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    std::size_t p = lines[i].begin;
    const std::size_t e = lines[i].end;
    while (p < e && (text[p] == '#' || text[p] == '*' || text[p] == '-' || text[p] == '>' || text[p] == '_' ||
                     text::is_ascii_space(text[p])))
      ++p;
    bool exact = true;
    for (std::string_view lab : {"status", "verdict", "outcome"})
      if (auto after = text::match_label(text, p, e, lab, exact)) {
        status_line = i;
        status_value_begin = *after;
        ++n_status;
        break;
      }
  }
  if (!status_line) return make_error(parse_errc::missing_field, "no \"Status:\" line", *start);
  if (n_status > 1)
    text::push_warning(w, cap, warning_kind::several_answer_blocks, lines[*status_line].begin,
                         "several Status lines; the last one is used");
  const auto [vb, ve0] = text::trim_decor(text, status_value_begin, lines[*status_line].end);
  // The verdict is the first word; the rest of the line (", the cube is in the bowl") is prose,
  // unless it names the other verdict too ("success or failure").
  std::size_t ve = vb;
  while (ve < ve0 && !text::is_ascii_space(text[ve]) && text[ve] != ',' && text[ve] != ';' && text[ve] != '(' &&
         text[ve] != '*')
    ++ve;
  bool exact_v = true;
  const auto v = detail::verdict_word(text.substr(vb, ve - vb), exact_v);
  if (!v) return make_error(parse_errc::bad_value, "status is neither success nor failure", vb);
  if (ve < ve0) {
    std::string rest;
    for (char c : text.substr(ve, ve0 - ve)) rest.push_back(text::ascii_lower(c));
    const bool other = *v == outcome::success ? (rest.find("fail") != std::string::npos)
                                              : (rest.find("success") != std::string::npos || rest.find("succeed") != std::string::npos);
    if (other) return make_error(parse_errc::bad_value, "the status names both success and failure", vb);
    text::push_warning(w, cap, warning_kind::prose_around_answer, ve, "text after the verdict word");
  }
  if (!exact_v) text::push_warning(w, cap, warning_kind::case_normalised, vb, "verdict word normalised");

  // The reason: the last Thoughts/Reason label before the status line, up to it.
  std::optional<std::size_t> reason_line;
  std::size_t reason_begin = 0;
  bool reason_exact = true;
  for (std::size_t i = 0; i < *status_line; ++i) {
    std::size_t p = lines[i].begin;
    const std::size_t e = lines[i].end;
    while (p < e && (text[p] == '#' || text[p] == '*' || text[p] == '-' || text[p] == '>' || text[p] == '_' ||
                     text::is_ascii_space(text[p])))
      ++p;
    for (std::string_view lab : {"Thoughts", "Thought", "Reasoning", "Reason"}) {
      bool exact = true;
      if (auto after = text::match_label(text, p, e, lab, exact)) {
        reason_line = i;
        reason_begin = *after;
        reason_exact = exact && lab == "Thoughts";
        break;
      }
    }
  }
  std::string reason;
  if (reason_line) {
    for (std::size_t i = *reason_line; i < *status_line; ++i) {
      const std::size_t b = i == *reason_line ? reason_begin : lines[i].begin;
      auto [tb, te] = text::trim_decor(text, b, lines[i].end);
      if (te - tb >= 3 && text.substr(tb, 3) == "```") continue;
      if (tb >= te) continue;
      if (!reason.empty()) reason.push_back(' ');
      reason.append(text.substr(tb, te - tb));
    }
  }
  if (reason.empty()) return make_error(parse_errc::missing_field, "no \"Thoughts:\" reason before the status", lines[*status_line].begin);
  if (!reason_exact) text::push_warning(w, cap, warning_kind::case_normalised, lines[*reason_line].begin, "reason label normalised");
  // Prose before the reason or after the status line.
  bool fence = false;
  std::optional<std::size_t> prose;
  text::classify_outside(text, *start, lines[*reason_line].begin, fence, prose);
  if (*status_line + 1 < lines.size()) text::classify_outside(text, lines[*status_line + 1].begin, to, fence, prose);
  if (fence) text::push_warning(w, cap, warning_kind::code_fence, *start, "markdown code fence dropped");
  if (prose) text::push_warning(w, cap, warning_kind::prose_around_answer, *prose, "text around the verdict");
  out.verdict = judge_verdict{*v, std::move(reason)};
  return out;
}
#else
;
#endif

}  // namespace gvla
