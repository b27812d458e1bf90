// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `template_llm`: the embedded default `llm_backend`. A baseline, not a model: it
/// answers the three prompts gvla sends an LLM, in their text formats, by rules, so the
/// whole text path (prompt, tolerant parsing, validation, retries, learning) runs end to
/// end without a model.
///
///  - **3DAgent prompt** (a user turn holding `<quest>…</quest>` and `<scene>[…]</scene>`,
///    see planning/prompt.hpp): reads the task and the objects' normalised points and
///    answers a path in the paper's format, after a reasoning block like a reasoning model
///    (numbers and gripper words included, which the parser must ignore). Tasks:
///    *pick and place* ("put / place / move / stack ... on / in / onto / into / to" a second
///    object), *pick and lift* ("pick up / lift / grasp / raise" with no destination) and
///    *push* ("push / slide ... to / towards" an object, or "left / right / forward /
///    backward"). Anything else gets an answer without a path (the planner reports it).
///    Paths lift above the tallest object before carrying, so obstacles are cleared.
///  - **Judge prompt** (knowledge/judge.hpp): success when the executed trajectory grasped
///    (Grasp / Close Gripper) and, for a placing task, released (Open Gripper) afterwards,
///    and it mentions no failure; answered as the two-line "Thoughts / Status" format.
///  - **Extraction prompt** (knowledge/extract.hpp): one or two memory items in the fixed
///    Markdown shape, a strategy after a success, a pitfall and guardrail after a failure.
///
/// Deterministic: the same messages give the same text. Thread-safe (const, stateless).

#include "gvla/llm/concepts.hpp"
#include "gvla/text/number.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Heights and offsets of the template paths, in normalised workspace units.
/// Every length is in [0, 1] (the unit cube).
struct template_llm_settings {
  double approach_height{0.20};   ///< above the object's top before descending
  double carry_clearance{0.18};   ///< above the tallest object while carrying
  double place_clearance{0.04};   ///< above the destination's top when releasing
  double push_backoff{0.10};      ///< behind the object before a push, along the push direction
  double push_distance{0.25};     ///< push length without a destination
  std::size_t decimals{3};        ///< decimals of every coordinate, in [1, 9]
  bool inline_reasoning{true};    ///< reasoning inside the text as `<think>…</think>` (else in `completion::reasoning`)

  /// @brief Nothing, or `backend_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = backend_errc::invalid_settings;
    const std::pair<const char*, double> lengths[] = {{"template_llm_settings::approach_height", approach_height},
                                                      {"template_llm_settings::carry_clearance", carry_clearance},
                                                      {"template_llm_settings::place_clearance", place_clearance},
                                                      {"template_llm_settings::push_backoff", push_backoff},
                                                      {"template_llm_settings::push_distance", push_distance}};
    for (const auto& [name, v] : lengths)
      if (!(v >= 0.0 && v <= 1.0)) return setting_error(code, name, "must be in [0, 1]", v);
    if (decimals < 1 || decimals > 9)
      return setting_error(code, "template_llm_settings::decimals", "must be in [1, 9]", decimals);
    return {};
  }
};

/// @brief An object of the 3DAgent scene block, as the template planner reads it.
struct template_scene_object {
  std::string label;
  std::string role;  ///< "target", "obstacle", "other" or empty
  std::vector<Eigen::Vector3d> points;
  [[nodiscard]] Eigen::Vector3d centre() const {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : points) c += p;
    return points.empty() ? c : Eigen::Vector3d(c / static_cast<double>(points.size()));
  }
  [[nodiscard]] double top() const {
    double z = 0;
    for (const auto& p : points) z = std::max(z, p.z());
    return z;
  }
};

namespace detail {

[[nodiscard]] inline std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

[[nodiscard]] inline std::optional<std::string_view> between(std::string_view text, std::string_view open,
                                                            std::string_view close) {
  const auto a = text.rfind(open);
  if (a == std::string_view::npos) return std::nullopt;
  const auto b = text.find(close, a + open.size());
  if (b == std::string_view::npos) return std::nullopt;
  return text.substr(a + open.size(), b - a - open.size());
}

/// @brief Reads `[name (role), (x, y, z), ...], [...]`; objects that do not read are skipped.
[[nodiscard]] inline std::vector<template_scene_object> read_scene_block(std::string_view s) {
  std::vector<template_scene_object> out;
  std::size_t i = 0;
  auto skip = [&] {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\n' || s[i] == '\r' || s[i] == '\t' || s[i] == ',')) ++i;
  };
  while (i < s.size()) {
    skip();
    if (i >= s.size() || s[i] != '[') break;
    ++i;
    template_scene_object o;
    const auto label_end = s.find(", (", i);
    const auto close = s.find(']', i);
    if (label_end == std::string_view::npos || close == std::string_view::npos || label_end > close) {
      i = close == std::string_view::npos ? s.size() : close + 1;
      continue;
    }
    std::string_view label = s.substr(i, label_end - i);
    if (const auto rp = label.rfind(" ("); rp != std::string_view::npos && label.back() == ')') {
      o.role = std::string(label.substr(rp + 2, label.size() - rp - 3));
      label = label.substr(0, rp);
    }
    o.label = std::string(label);
    i = label_end + 2;
    while (i < close) {
      skip();
      if (i >= close || s[i] != '(') break;
      ++i;
      Eigen::Vector3d p;
      bool ok = true;
      for (int a = 0; a < 3 && ok; ++a) {
        while (i < close && (s[i] == ' ' || s[i] == ',')) ++i;
        const auto r = std::from_chars(s.data() + i, s.data() + close, p[a]);
        ok = r.ec == std::errc();
        i = static_cast<std::size_t>(r.ptr - s.data());
      }
      while (i < close && s[i] != ')') ++i;
      ++i;
      if (ok && p.allFinite()) o.points.push_back(p);
    }
    i = close + 1;
    if (!o.points.empty()) out.push_back(std::move(o));
  }
  return out;
}

[[nodiscard]] inline bool has_word(std::string_view text, std::string_view word) {
  std::size_t pos = 0;
  while ((pos = text.find(word, pos)) != std::string_view::npos) {
    const bool left = pos == 0 || !std::isalpha(static_cast<unsigned char>(text[pos - 1]));
    const std::size_t end = pos + word.size();
    const bool right = end >= text.size() || !std::isalpha(static_cast<unsigned char>(text[end]));
    if (left && right) return true;
    pos = end;
  }
  return false;
}

}  // namespace detail

/// @brief The embedded default LLM (see the file doc). Models `llm_backend`.
class template_llm {
 public:
  template_llm_settings settings{};

  /// @brief Answers a 3DAgent, judge or extraction prompt; `backend_errc::invalid_settings`
  /// when `settings.validate()` fails (the completion options are ignored).
  [[nodiscard]] result<completion> complete(std::span<const chat_message> messages, const completion_options&) const {
    if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
    std::string system, user_all;
    for (const auto& m : messages) {
      if (m.role == chat_role::system) system += m.content;
      if (m.role == chat_role::user) user_all += m.content + "\n";
    }
    if (system.find("Status: success") != std::string::npos) return judge(user_all);
    if (system.find("# Memory Item") != std::string::npos) return extract(system, user_all);
    if (user_all.find("<scene>") != std::string::npos) return plan(user_all);
    return text_only("I can answer 3DAgent planning, judge and knowledge-extraction prompts only.", "");
  }

 private:
  [[nodiscard]] completion text_only(std::string text, std::string reasoning) const {
    completion c;
    if (settings.inline_reasoning && !reasoning.empty())
      c.text = "<think>\n" + reasoning + "\n</think>\n\n" + text;
    else {
      c.text = std::move(text);
      c.reasoning = std::move(reasoning);
    }
    c.finish = finish_reason::stop;
    c.usage.completion_tokens = static_cast<std::int64_t>((c.text.size() + c.reasoning.size()) / 4);
    return c;
  }

  void fmt(std::string& out, const Eigen::Vector3d& p) const {
    out += '(';
    for (int a = 0; a < 3; ++a) {
      if (a) out += ", ";
      const double v = std::isnan(p[a]) ? 0.5 : std::clamp(p[a], 0.0, 1.0);
      text::append_fixed(out, v, static_cast<int>(std::min<std::size_t>(settings.decimals, text::max_fixed_decimals)));
    }
    out += ')';
  }

  [[nodiscard]] result<completion> plan(const std::string& user_all) const {
    // The first user turn with a scene is the 3DAgent prompt; later turns are retry feedback.
    const auto scene_text = detail::between(user_all, "<scene>", "</scene>");
    const auto quest = detail::between(user_all, "<quest>", "</quest>");
    if (!scene_text || !quest) return text_only("I could not find the task and the scene in the prompt.", "");
    std::string_view body = *scene_text;
    if (!body.empty() && body.front() == '[') body.remove_prefix(1);
    if (!body.empty() && body.back() == ']') body.remove_suffix(1);
    const auto objects = detail::read_scene_block(body);
    const std::string task = detail::lower(*quest);
    if (objects.empty()) return text_only("The scene lists no object, so there is nothing to plan.", "");

    // Which object is moved, and where to.
    auto find_role = [&](std::string_view role) -> const template_scene_object* {
      for (const auto& o : objects)
        if (o.role == role) return &o;
      return nullptr;
    };
    const template_scene_object* target = find_role("target");
    if (!target) target = &objects.front();
    const template_scene_object* dest = nullptr;
    for (const auto& o : objects)
      if (&o != target && o.role != "obstacle") {
        dest = &o;
        break;
      }
    double tallest = 0;
    for (const auto& o : objects) tallest = std::max(tallest, o.top());
    const double carry_z = std::min(0.95, tallest + settings.carry_clearance);

    const bool push = detail::has_word(task, "push") || detail::has_word(task, "slide") || detail::has_word(task, "shove");
    const bool place = !push && dest != nullptr &&
                       (detail::has_word(task, "on") || detail::has_word(task, "onto") || detail::has_word(task, "in") ||
                        detail::has_word(task, "into") || detail::has_word(task, "to") || detail::has_word(task, "put") ||
                        detail::has_word(task, "place") || detail::has_word(task, "stack") || detail::has_word(task, "move"));
    const bool lift = !push && !place &&
                      (detail::has_word(task, "pick") || detail::has_word(task, "lift") || detail::has_word(task, "grasp") ||
                       detail::has_word(task, "raise") || detail::has_word(task, "take") || detail::has_word(task, "grab"));

    const Eigen::Vector3d t = target->centre();
    const double t_top = target->top();
    std::string reasoning = "The task is \"" + std::string(*quest) + "\". The " + target->label + " is at ";
    fmt(reasoning, t);
    reasoning += " with its top at about " + std::to_string(t_top).substr(0, 5) + ". ";
    std::vector<std::string> steps;
    auto point = [&](const Eigen::Vector3d& p) {
      std::string s;
      fmt(s, p);
      steps.push_back(std::move(s));
    };
    auto action = [&](std::string_view name) { steps.push_back("<action>" + std::string(name) + "</action>"); };

    if (push) {
      Eigen::Vector2d dir(0, 0);
      if (dest) dir = (dest->centre() - t).head<2>();
      if (detail::has_word(task, "left")) dir = {-1, 0};
      if (detail::has_word(task, "right")) dir = {1, 0};
      if (detail::has_word(task, "forward") || detail::has_word(task, "away")) dir = {0, 1};
      if (detail::has_word(task, "backward") || detail::has_word(task, "back") || detail::has_word(task, "toward") ||
          detail::has_word(task, "towards"))
        if (!dest) dir = {0, -1};
      if (dir.norm() < 1e-9) dir = {1, 0};
      dir.normalize();
      const double low = std::max(0.02, 0.5 * t_top);
      const Eigen::Vector2d start = t.head<2>() - dir * settings.push_backoff;
      const Eigen::Vector2d end = dest ? Eigen::Vector2d(dest->centre().head<2>() - dir * 0.05)
                                       : Eigen::Vector2d(t.head<2>() + dir * settings.push_distance);
      reasoning += "I push it along (" + std::to_string(dir.x()).substr(0, 5) + ", " + std::to_string(dir.y()).substr(0, 5) +
                   "): start behind it, close the gripper so the fingers act as one pusher, move through, then lift. "
                   "I must not Open Gripper before the push ends.";
      point({start.x(), start.y(), carry_z});
      point({start.x(), start.y(), low});
      action("Close Gripper");
      point({end.x(), end.y(), low});
      point({end.x(), end.y(), carry_z});
      action("Open Gripper");
    } else if (place || lift) {
      reasoning += "First approach from above at z = " + std::to_string(t_top + settings.approach_height).substr(0, 5) +
                   ", descend and Grasp, then lift to " + std::to_string(carry_z).substr(0, 5) + " to clear every object. ";
      point({t.x(), t.y(), std::min(0.95, t_top + settings.approach_height)});
      point(t);
      action("Grasp");
      point({t.x(), t.y(), carry_z});
      if (place) {
        const Eigen::Vector3d d = dest->centre();
        const double height = std::max(0.0, t_top - t.z());
        const double release_z = dest->top() + height + settings.place_clearance;
        reasoning += "Then carry it above the " + dest->label + " at ";
        fmt(reasoning, d);
        reasoning += ", lower it to z = " + std::to_string(release_z).substr(0, 5) +
                     ", Open Gripper (not Close Gripper, which would be wrong), and retreat upwards.";
        point({d.x(), d.y(), carry_z});
        point({d.x(), d.y(), release_z});
        action("Open Gripper");
        point({d.x(), d.y(), carry_z});
      } else {
        reasoning += "The task only asks to lift it, so I keep the gripper closed at the end.";
        point({t.x(), t.y(), std::min(0.95, carry_z + 0.1)});
      }
    } else {
      return text_only("I can plan pick-and-place, pick-and-lift and push tasks; \"" + std::string(*quest) +
                           "\" is none of them.",
                       reasoning);
    }
    std::string answer = "<ans>[";
    for (std::size_t i = 0; i < steps.size(); ++i) answer += (i ? ", " : "") + steps[i];
    answer += "]</ans>";
    return text_only("Here is the trajectory.\n" + answer, reasoning);
  }

  [[nodiscard]] result<completion> judge(const std::string& user_all) const {
    const std::string traj_text = [&] {
      const auto pos = user_all.find("Executed trajectory:");
      return detail::lower(pos == std::string::npos ? std::string_view(user_all) : std::string_view(user_all).substr(pos));
    }();
    const std::string task = [&] {
      const auto a = user_all.find("Task: ");
      const auto b = user_all.find('\n', a == std::string::npos ? 0 : a);
      return a == std::string::npos ? std::string() : detail::lower(std::string_view(user_all).substr(a + 6, b - a - 6));
    }();
    const auto grasp_at = std::min(traj_text.find("grasp"), traj_text.find("close gripper"));
    const auto open_at = traj_text.rfind("open gripper");
    const bool placing = !(detail::has_word(task, "lift") || detail::has_word(task, "raise")) &&
                         (detail::has_word(task, "put") || detail::has_word(task, "place") || detail::has_word(task, "on") ||
                          detail::has_word(task, "into") || detail::has_word(task, "in"));
    const bool failed_words = traj_text.find("fail") != std::string::npos || traj_text.find("error") != std::string::npos ||
                              traj_text.find("collision") != std::string::npos || traj_text.find("dropped") != std::string::npos;
    std::string thoughts;
    bool ok = true;
    if (grasp_at == std::string::npos) {
      ok = false;
      thoughts = "The gripper never grasped anything, so the object was not moved.";
    } else if (placing && (open_at == std::string::npos || open_at < grasp_at)) {
      ok = false;
      thoughts = "The object was grasped but never released at the destination.";
    } else if (failed_words) {
      ok = false;
      thoughts = "The trajectory reports a failure.";
    } else {
      thoughts = placing ? "The object was grasped, carried and released at the destination."
                         : "The object was grasped and moved as the task asks.";
    }
    return text_only("Thoughts: " + thoughts + "\nStatus: " + (ok ? "success" : "failure"), "");
  }

  [[nodiscard]] result<completion> extract(const std::string& system, const std::string& user_all) const {
    const bool success = system.find("SUCCEEDED") != std::string::npos;
    const std::string task = [&] {
      const auto a = user_all.find("Task: ");
      const auto b = user_all.find('\n', a == std::string::npos ? 0 : a);
      return a == std::string::npos ? std::string("the task") : user_all.substr(a + 6, b - a - 6);
    }();
    std::string md;
    if (success) {
      md = "# Memory Item 1\n## Title Approach from above, grasp, lift clear, then carry\n"
           "## Description A top-down approach with a lift above every object before carrying worked for \"" + task + "\".\n"
           "## Content Approach the object from above, grasp at its centre, and lift higher than the tallest object before "
           "moving sideways. Lower onto the destination and open the gripper only when the object rests on it.\n\n"
           "# Memory Item 2\n## Title Keep the path short\n"
           "## Description Few waypoints with explicit gripper actions were enough.\n"
           "## Content Use one approach point, the grasp point with a Grasp action, one carry height and one release point.\n";
    } else {
      md = "# Memory Item 1\n## Title Check the grasp before carrying\n"
           "## Description A failure in \"" + task + "\" came from a missing or misplaced grasp or release.\n"
           "## Content Make sure the path has a point at the object followed by Grasp, and an Open Gripper at the "
           "destination after it. Do not close or open the gripper twice in a row.\n";
    }
    return text_only(md, "");
  }
};
static_assert(llm_backend<template_llm>, "template_llm must model gvla::llm_backend");

}  // namespace gvla
