// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The 3DAgent prompt: the task, the task-related objects with their 3D points in
/// normalised workspace coordinates, the answer format with the action tags and the
/// point limit, and the retrieved knowledge injected into the instruction.
///
/// The default template is the paper's 3DAgent prompt (GeneralVLA, appendix "Prompts"),
/// with two documented changes: the scene block is wrapped in `<scene>` tags instead of
/// the paper's `<ans>` tags (an echoed scene must never look like an answer), and each
/// object carries its role, so obstacles are marked. The text is a pure function of the
/// inputs (fixed decimals, `std::to_chars`, no locale), so the same input always gives
/// the same prompt.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/core/workspace.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/text/number.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Which chat turn carries the instruction (and the knowledge block).
enum class instruction_turn : unsigned char {
  system,  ///< a system message carries the instruction; the user message carries the task
  user,    ///< one user message carries everything (for reasoning models that ignore system prompts)
};

/// @brief Settings of the 3DAgent prompt.
///
/// Templates use the placeholders `{task}`, `{objects}`, `{max_points}`, `{knowledge}`
/// (replaced once each, in one pass; unknown `{...}` text is kept verbatim).
struct agent_prompt_settings {
  std::size_t decimals{3};                  ///< decimals of every coordinate (1..9)
  std::size_t min_points_per_object{3};     ///< fewer world points is `too_few_object_points` (1..max_points_per_object)
  std::size_t max_points_per_object{8};     ///< more are subsampled evenly (first and last kept) (>= 1)
  std::size_t max_points{vocabulary::default_max_points};  ///< the path limit stated in the prompt (>= 1)
  instruction_turn turn{instruction_turn::system};  ///< `system` or `user`
  /// The instruction (system turn, or the head of the user turn); any text.
  std::string instruction_template{
      "You are 3DAgent, the planner of a robot arm with a parallel gripper. You read the task "
      "and the 3D points of the task-related objects, and answer with the end-effector path."};
  /// How the knowledge block is introduced; dropped entirely when the block is empty.
  /// Empty, or holding `{knowledge}` (else the retrieved knowledge would be lost silently).
  std::string knowledge_template{"\n\nKnowledge from earlier tasks (use it when it applies):\n{knowledge}"};
  /// The task message (the paper's 3DAgent prompt); must hold `{task}` and `{objects}`.
  std::string task_template{
      "Please execute the command described in <quest>{task}</quest>.\n\n"
      "The coordinates of objects in the scene are\n"
      "<scene>[{objects}]</scene>\n\n"
      "Each object is listed as [name (role), points...]; avoid the objects marked (obstacle).\n\n"
      "Provide a sequence of points denoting the trajectory of a robot gripper to achieve the goal.\n\n"
      "Format your answer as a list of tuples enclosed by <ans> and </ans> tags. For example:\n"
      "<ans>[(0.25, 0.32, 0.10), (0.32, 0.17, 0.10), <action>Close Gripper</action>, (0.13, 0.24, 0.10), "
      "<action>Open Gripper</action>, (0.74, 0.21, 0.20), <action>Grasp</action>]</ans>\n\n"
      "The tuple denotes the x, y and z location of the end effector of the gripper in the space. "
      "The action tags indicate the gripper action: <action>Open Gripper</action>, "
      "<action>Close Gripper</action> or <action>Grasp</action>.\n\n"
      "The coordinates should be floats ranging between 0 and 1, indicating the relative locations of the "
      "points in the space.\n"
      "The points on the trajectory should not exceed {max_points}."};

  /// @brief Nothing, or `planning_errc::invalid_settings` naming the first field outside
  /// the domain written at each field.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = planning_errc::invalid_settings;
    if (decimals < 1 || decimals > 9)
      return setting_error(code, "agent_prompt_settings::decimals", "must be in [1, 9]", decimals);
    if (max_points_per_object < 1)
      return setting_error(code, "agent_prompt_settings::max_points_per_object", "must be >= 1", max_points_per_object);
    if (min_points_per_object < 1 || min_points_per_object > max_points_per_object)
      return setting_error(code, "agent_prompt_settings::min_points_per_object",
                           "must be in [1, max_points_per_object = " + std::to_string(max_points_per_object) + "]",
                           min_points_per_object);
    if (max_points < 1) return setting_error(code, "agent_prompt_settings::max_points", "must be >= 1", max_points);
    if (turn != instruction_turn::system && turn != instruction_turn::user)
      return setting_error(code, "agent_prompt_settings::turn", "must be system or user", turn);
    if (!knowledge_template.empty() && knowledge_template.find("{knowledge}") == std::string::npos)
      return setting_error(code, "agent_prompt_settings::knowledge_template", "must be empty or hold {knowledge}",
                           knowledge_template);
    if (task_template.find("{task}") == std::string::npos || task_template.find("{objects}") == std::string::npos)
      return setting_error(code, "agent_prompt_settings::task_template", "must hold {task} and {objects}",
                           task_template);
    return {};
  }
};

namespace detail {

/// @brief `v` with exactly `decimals` decimals, locale-free ("-0.000" printed as "0.000").
/// Any double (1e308, denormals, NaN, inf) gives printable ASCII (`text::append_fixed`).
inline void append_fixed(std::string& out, double v, std::size_t decimals) {
  const std::size_t at = out.size();
  text::append_fixed(out, v, static_cast<int>(std::min<std::size_t>(decimals, text::max_fixed_decimals)));
  const std::string_view s = std::string_view(out).substr(at);
  if (!s.empty() && s.front() == '-' && s.find_first_not_of("-0.") == std::string_view::npos) out.erase(at, 1);
}

/// @brief A label safe inside the scene block: brackets, parentheses, angle brackets and
/// control characters become spaces, runs of spaces collapse, ends trimmed; empty -> "object".
[[nodiscard]] GVLA_INLINE std::string prompt_label(std::string_view label)
#if GVLA_HEADER_BODIES
{
  std::string out;
  bool space = false;
  for (char c : label) {
    const auto u = static_cast<unsigned char>(c);
    const bool bad = u < 0x20 || u == 0x7F || c == '[' || c == ']' || c == '(' || c == ')' || c == '<' ||
                     c == '>' || c == ',' || c == '{' || c == '}';
    if (bad || c == ' ') {
      space = !out.empty();
      continue;
    }
    if (space) out += ' ';
    space = false;
    out += c;
  }
  return out.empty() ? std::string("object") : out;
}
#else
;
#endif

/// @brief Replaces `{name}` placeholders in one left-to-right pass (inserted text is not rescanned).
[[nodiscard]] GVLA_INLINE std::string fill_template(std::string_view tpl, std::span<const std::pair<std::string_view, std::string_view>> vars)
#if GVLA_HEADER_BODIES
{
  std::string out;
  out.reserve(tpl.size() + 256);
  std::size_t i = 0;
  while (i < tpl.size()) {
    if (tpl[i] == '{') {
      bool hit = false;
      for (const auto& [name, value] : vars) {
        if (tpl.substr(i + 1, name.size()) == name && i + 1 + name.size() < tpl.size() && tpl[i + 1 + name.size()] == '}') {
          out += value;
          i += name.size() + 2;
          hit = true;
          break;
        }
      }
      if (hit) continue;
    }
    out += tpl[i++];
  }
  return out;
}
#else
;
#endif

}  // namespace detail

/// @brief The scene block: `[name (role), (x, y, z), ...], [...]` in normalised workspace
/// coordinates, objects in input order.
/// @param objects the task-related objects (world points, metres).
/// @param ws the workspace that normalises the points.
/// @param settings decimals and per-object point limits.
/// @return the text, or `too_few_object_points` / `non_finite_input` with the object index,
/// or `invalid_settings` (`settings.validate()`).
[[nodiscard]] GVLA_INLINE result<std::string> render_scene_objects(std::span<const scene_object> objects, const workspace& ws,
                                                              const agent_prompt_settings& settings = {})
#if GVLA_HEADER_BODIES
{
  if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
  std::string out;
  for (std::size_t oi = 0; oi < objects.size(); ++oi) {
    const auto& o = objects[oi];
    if (o.points_world.size() < settings.min_points_per_object)
      return make_error(planning_errc::too_few_object_points,
                        "object '" + o.label + "' has " + std::to_string(o.points_world.size()) +
                            " 3D points, the prompt needs at least " + std::to_string(settings.min_points_per_object),
                        std::nullopt, oi);
    for (const auto& p : o.points_world)
      if (!p.allFinite())
        return make_error(planning_errc::non_finite_input, "object '" + o.label + "' has a non-finite point", std::nullopt, oi);
    if (oi) out += ", ";
    out += '[';
    out += detail::prompt_label(o.label);
    out += " (";
    out += to_string(o.role);
    out += ')';
    const std::size_t n = o.points_world.size();
    const std::size_t m = std::min(n, settings.max_points_per_object);
    for (std::size_t k = 0; k < m; ++k) {
      // Evenly spaced indices, first and last kept when subsampling.
      const std::size_t idx = (m == n || m == 1) ? k : (k * (n - 1)) / (m - 1);
      const Eigen::Vector3d u = ws.to_unit(o.points_world[idx]);
      out += ", (";
      for (int a = 0; a < 3; ++a) {
        if (a) out += ", ";
        detail::append_fixed(out, u[a], settings.decimals);
      }
      out += ')';
    }
    out += ']';
  }
  return out;
}
#else
;
#endif

/// @brief Builds the 3DAgent chat messages.
/// @param objects the task-related objects with world points (targets, obstacles, others).
/// @param ws the workspace that normalises the points to [0, 1]^3.
/// @param task the task text (the user's instruction), non-empty.
/// @param knowledge an already rendered knowledge block (may be empty: no knowledge section).
/// @param settings the templates and formatting.
/// @return `[system, user]` (turn = system) or `[user]` (turn = user); errors:
/// `invalid_settings` (`settings.validate()`), `empty_task`, `too_few_object_points`,
/// `non_finite_input` (index = object).
/// Example: `auto msgs = gvla::build_agent_prompt(scene.objects, ws, "put the cube in the bowl", "");`
[[nodiscard]] GVLA_INLINE result<std::vector<chat_message>> build_agent_prompt(std::span<const scene_object> objects,
                                                                        const workspace& ws, std::string_view task,
                                                                        std::string_view knowledge,
                                                                        const agent_prompt_settings& settings = {})
#if GVLA_HEADER_BODIES
{
  if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
  if (task.find_first_not_of(" \t\r\n") == std::string_view::npos)
    return make_error(planning_errc::empty_task, "the task text is empty");
  auto scene = render_scene_objects(objects, ws, settings);
  if (!scene) return forward_error(scene.error());
  const std::string max_points = std::to_string(settings.max_points);
  const std::string know_text = knowledge.find_first_not_of(" \t\r\n") == std::string_view::npos
                                    ? std::string()
                                    : [&] {
                                        const std::pair<std::string_view, std::string_view> v[] = {{"knowledge", knowledge}};
                                        return detail::fill_template(settings.knowledge_template, v);
                                      }();
  const std::pair<std::string_view, std::string_view> vars[] = {
      {"task", task}, {"objects", *scene}, {"max_points", max_points}, {"knowledge", know_text}};
  std::string instruction = detail::fill_template(settings.instruction_template, vars);
  if (settings.instruction_template.find("{knowledge}") == std::string::npos) instruction += know_text;
  std::string user = detail::fill_template(settings.task_template, vars);
  std::vector<chat_message> msgs;
  if (settings.turn == instruction_turn::system) {
    msgs.push_back({chat_role::system, std::move(instruction)});
    msgs.push_back({chat_role::user, std::move(user)});
  } else {
    msgs.push_back({chat_role::user, instruction + "\n\n" + user});
  }
  return msgs;
}
#else
;
#endif

}  // namespace gvla
