// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The retrying 3DAgent planner: prompt -> complete -> parse -> validate; on a
/// failure the model's answer and a user message that states the errors precisely are
/// appended to the chat, and the model is asked again, at most `max_attempts` times.
///
/// Outcomes of one attempt:
///  - a backend error (network, refusal, ...) ends the planning with that error;
///  - a completion cut at the token limit (`finish_reason::length`) is a failed attempt
///    (`planning_errc::truncated_answer`); the retry message says the answer was cut;
///  - an answer that does not parse is a failed attempt (the `gvla.parse` error); with a
///    JSON-schema output constraint the answer is read by `parse_path_json`, else by
///    `parse_path`;
///  - a path with validator findings is a failed attempt (every finding);
///  - otherwise the path is returned, in unit and world coordinates.
/// After the last failed attempt the result is `truncated_answer`, `invalid_answer` or
/// `invalid_path` (the kind of the last failure), with the last errors in the message.
/// The report always holds the log of every attempt (prompt, answer, errors, feedback).
///
/// Example:
/// @code
///   gvla::planner<gvla::scripted_llm> p;
///   p.llm.then_text("<ans>[(0.5, 0.5, 0.2), <action>Grasp</action>]</ans>");
///   auto planned = p.plan(scene.objects, ws, "pick up the cube", knowledge_text);
///   if (planned.ok()) use(planned.report.path->path_world);
///   else log(planned.failure->step, planned.failure->error.what());
/// @endcode
///
/// Thread-safety: `plan` is const and thread-safe when the backend's `complete` is.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/core/stage.hpp"
#include "gvla/core/workspace.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/planning/grammar.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/planning/path_parser.hpp"
#include "gvla/planning/prompt.hpp"
#include "gvla/planning/validator.hpp"

#include <algorithm>
#include <cstddef>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Settings of the planner (all plain values; the sub-settings are the stages').
struct planner_settings {
  std::size_t max_attempts{3};          ///< attempts in total (>= 1)
  agent_prompt_settings prompt{};       ///< the 3DAgent prompt
  path_parse_settings parse{};          ///< the path parser
  path_validation_settings validation{};  ///< the validator (its max_points should match prompt.max_points)
  completion_options options{};         ///< sampling options (and an optional output constraint)

  /// @brief Nothing, or `planning_errc::invalid_settings` naming the field: `max_attempts`
  /// must be >= 1, and each sub-settings' `validate()` must pass (its message follows the
  /// field's name, e.g. "planner_settings::options: completion_options::max_tokens ...").
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = planning_errc::invalid_settings;
    if (max_attempts < 1) return setting_error(code, "planner_settings::max_attempts", "must be >= 1", max_attempts);
    if (auto ok = nested_settings(code, "planner_settings::prompt", prompt.validate()); !ok) return ok;
    if (auto ok = nested_settings(code, "planner_settings::parse", parse.validate()); !ok) return ok;
    if (auto ok = nested_settings(code, "planner_settings::validation", validation.validate()); !ok) return ok;
    return nested_settings(code, "planner_settings::options", options.validate());
  }
};

/// @brief One attempt of the planner.
struct plan_attempt {
  std::vector<chat_message> prompt;      ///< the messages sent
  std::optional<completion> answer;      ///< the completion (none on a backend error)
  std::vector<error> errors;             ///< the backend error, the parse error or every finding (index = step)
  std::vector<parse_warning> warnings;   ///< the parser's warnings (when it parsed)
  std::string feedback;                  ///< the retry message sent after this attempt (empty when none was sent)
  /// Set when an output constraint was sent and the answer is not in its language (not
  /// strict, see `path_parse_settings::strict`; a reasoning preamble is allowed): the
  /// server may have ignored the grammar (a llama.cpp server that cannot parse one logs
  /// it and answers unconstrained with HTTP 200). Empty otherwise.
  std::string constraint_note;
};

/// @brief A planned path.
struct planned_path {
  unit_path path_unit;                  ///< normalised workspace coordinates (clamped where the policy clamps)
  std::vector<world_step> path_world;   ///< the same path in the world frame, metres
  std::vector<parse_warning> warnings;  ///< the parser's warnings on the accepted answer
  std::vector<path_finding> notes;      ///< the validator's notes (clamped points)
  std::size_t attempts{0};              ///< attempts used (1 = first answer accepted)
};

/// @brief What the planner produced: the path (when an attempt succeeded) and the log of
/// every attempt. The planner's error is the `stage_result`'s failure.
struct plan_report {
  std::optional<planned_path> path{};
  std::vector<plan_attempt> attempts;
  /// Object points that lie outside the workspace, so that the prompt carries coordinates
  /// outside [0, 1] (filled by `plan_stage`): "object 0 'cup' point 2 at (1.020, 0.500, -0.021)".
  std::vector<std::string> outside_workspace;
};

namespace detail {

/// @brief Up to 30 bytes of `text` from `offset`, quoted, for the retry message.
[[nodiscard]] GVLA_INLINE std::string excerpt_at(std::string_view text, std::size_t offset)
#if GVLA_HEADER_BODIES
{
  if (offset >= text.size()) return "the end of the answer";
  std::size_t b = offset;
  std::size_t e = std::min(text.size(), offset + 30);
  // Do not cut a UTF-8 sequence.
  while (b > 0 && (static_cast<unsigned char>(text[b]) & 0xC0) == 0x80) --b;
  while (e < text.size() && (static_cast<unsigned char>(text[e]) & 0xC0) == 0x80) ++e;
  std::string s(text.substr(b, e - b));
  for (char& c : s)
    if (c == '\n' || c == '\r' || c == '\t') c = ' ';
  return "\"" + s + "\"";
}
#else
;
#endif

inline constexpr std::string_view retry_tail =
    "Answer again with the whole path as a list of (x, y, z) tuples and <action>...</action> tags "
    "enclosed by <ans> and </ans>.";

}  // namespace detail

namespace detail {

/// @brief The backend call the planner makes (the only part of `planner::plan` that
/// depends on the backend's type).
using complete_fn = std::function<result<completion>(std::span<const chat_message>, const completion_options&)>;

/// @brief `planner::plan` with the backend behind `complete`: prompt, attempts, parse,
/// validation and feedback (see `planner::plan`).
[[nodiscard]] GVLA_INLINE stage_result<plan_report> plan_attempts(const complete_fn& complete,
                                                                  const planner_settings& settings,
                                                                  std::span<const scene_object> objects,
                                                                  const workspace& ws, std::string_view task,
                                                                  std::string_view knowledge)
#if GVLA_HEADER_BODIES
{
  stage_result<plan_report> out;
  plan_report& report = out.report;
  if (auto ok = settings.validate(); !ok) return std::move(out.fail("settings", std::move(ok.error())));
  auto prompt = build_agent_prompt(objects, ws, task, knowledge, settings.prompt);
  if (!prompt) return std::move(out.fail("prompt", std::move(prompt.error())));
  std::vector<chat_message> msgs = std::move(*prompt);
  const std::vector<Eigen::Vector3f> obstacles = obstacle_points(objects);
  const path_validator<std::vector<Eigen::Vector3f>> validator(ws, obstacles, settings.validation);

  error last{};
  for (std::size_t attempt = 1; attempt <= settings.max_attempts; ++attempt) {
    plan_attempt rec;
    rec.prompt = msgs;
    auto c = complete(std::span<const chat_message>(msgs), settings.options);
    if (!c) {
      rec.errors.push_back(c.error());
      report.attempts.push_back(std::move(rec));
      return std::move(out.fail("complete", c.error()));
    }
    rec.answer = *c;
    if (const auto& oc = settings.options.constraint; oc.type != output_constraint::kind::none && c->finish != finish_reason::length) {
      path_parse_settings exact = settings.parse;
      exact.strict = true;
      exact.form.reasoning = true;
      const bool json = oc.type == output_constraint::kind::json_schema;
      if (auto s = json ? parse_path_json(c->text, exact) : parse_path(std::string_view(c->text), exact); !s)
        rec.constraint_note = std::string("the answer is not in the language of the ") +
                              (json ? "JSON schema" : "GBNF grammar") + " sent (" + s.error().what() +
                              "): the server may have ignored the grammar (llama.cpp answers unconstrained when it "
                              "cannot parse one; see its log, and that the dialect puts the grammar in the right field)";
    }
    std::string feedback;
    if (c->finish == finish_reason::length) {
      last = error{make_error_code(planning_errc::truncated_answer),
                   "attempt " + std::to_string(attempt) + ": the answer was cut at the token limit"};
      rec.errors.push_back(last);
      feedback = "Your previous answer was cut off before it ended (it hit the length limit), so it cannot be used. "
                 "Think less and keep the answer short. " + std::string(detail::retry_tail);
    } else if (auto parsed = settings.options.constraint.type == output_constraint::kind::json_schema
                                   ? parse_path_json(c->text, settings.parse)
                                   : parse_path(*c, settings.parse);
               !parsed) {
      const error& pe = parsed.error();
      rec.errors.push_back(pe);
      last = error{make_error_code(planning_errc::invalid_answer),
                   "attempt " + std::to_string(attempt) + ": " + pe.what(), pe.offset};
      feedback = "Your answer could not be read: " + std::string(pe.code.message()) + ": " + pe.message;
      if (pe.offset) feedback += ", at " + detail::excerpt_at(c->text, *pe.offset);
      feedback += ". " + std::string(detail::retry_tail);
    } else {
      rec.warnings = parsed->warnings;
      path_validation v = validator.validate(parsed->steps);
      if (v.ok()) {
        planned_path planned;
        planned.path_world = to_world(v.path, ws);
        planned.path_unit = std::move(v.path);
        planned.warnings = std::move(parsed->warnings);
        planned.notes = std::move(v.notes);
        planned.attempts = attempt;
        report.attempts.push_back(std::move(rec));
        report.path = std::move(planned);
        return out;
      }
      feedback = "Your path has " + std::to_string(v.findings.size()) +
                 (v.findings.size() == 1 ? " problem:\n" : " problems:\n");
      for (const auto& f : v.findings) {
        rec.errors.push_back(error{make_error_code(f.code), f.message, std::nullopt, f.step});
        feedback += "- " + f.message + "\n";
      }
      feedback += "Steps are counted from 0 in the order of your answer. Fix every problem. " +
                  std::string(detail::retry_tail);
      last = error{make_error_code(planning_errc::invalid_path),
                   "attempt " + std::to_string(attempt) + ": " + v.findings.front().message +
                       (v.findings.size() > 1 ? " (and " + std::to_string(v.findings.size() - 1) + " more)" : ""),
                   std::nullopt, v.findings.front().step};
    }
    if (attempt < settings.max_attempts) {
      msgs.push_back({chat_role::assistant, c->text});
      msgs.push_back({chat_role::user, feedback});
      rec.feedback = std::move(feedback);
    }
    report.attempts.push_back(std::move(rec));
  }
  last.message = "no valid path after " + std::to_string(settings.max_attempts) + " attempt" +
                 (settings.max_attempts == 1 ? "" : "s") + "; last: " + last.message;
  return std::move(out.fail("attempts", std::move(last)));
}
#else
;
#endif

}  // namespace detail

/// @brief The retrying planner.
/// @tparam L an `llm_backend`, held as a public member (configure by assignment).
template <llm_backend L>
class planner {
 public:
  L llm;
  planner_settings settings;

  planner() = default;
  explicit planner(L backend, planner_settings s = {}) : llm(std::move(backend)), settings(std::move(s)) {}

  /// @brief Plans a path for `task` over `objects`.
  /// @param objects the task-related objects (world points); obstacles (`object_role::obstacle`)
  /// are listed in the prompt and their points are the validator's obstacle cloud.
  /// @param ws the workspace of the normalised coordinates.
  /// @param task the task text.
  /// @param knowledge an already rendered knowledge block (may be empty).
  /// @return the report (the path when an attempt succeeded, and every attempt), failed at
  ///   step `"prompt"` (the prompt cannot be built), `"complete"` (a backend error) or
  ///   `"attempts"` (no valid path within `max_attempts`: `truncated_answer`,
  ///   `invalid_answer` or `invalid_path`).
  ///   Settings that fail `settings.validate()` fail at step `"settings"`, with no attempt made.
  [[nodiscard]] stage_result<plan_report> plan(std::span<const scene_object> objects, const workspace& ws,
                                               std::string_view task, std::string_view knowledge = {}) const {
    return detail::plan_attempts(
        [this](std::span<const chat_message> msgs, const completion_options& opt) { return llm.complete(msgs, opt); },
        settings, objects, ws, task, knowledge);
  }
};

}  // namespace gvla
