// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The ASM prompt: the paper's prompt (appendix, "ASM Prompt") as the default
/// template, with the task text substituted for `{quest}`.
///
/// Template syntax: `{quest}` is replaced by the task text; `{{` and `}}` are literal
/// braces; any other `{name}` is `perception_errc::unknown_placeholder` (offset at the
/// `{`), an unmatched `{` or `}` is `perception_errc::bad_template`, and a template
/// without `{quest}` is `perception_errc::missing_placeholder` (it would drop the task).

#include "gvla/core/result.hpp"
#include "gvla/perception/object_mask.hpp"

#include <cstddef>
#include <string>
#include <string_view>

namespace gvla {

/// @brief The paper's ASM prompt, with ASCII `<quest>` / `<ans>` tags (the paper typesets
/// them as U+27E8 / U+27E9 angle brackets; the parser accepts both).
inline constexpr std::string_view default_asm_template =
    "In the image, please describe the related object in task described in <quest>{quest}</quest>.\n"
    "\n"
    "Provide a list of points denoting the affordance position of related objects.\n"
    "\n"
    "Format your answer as a list of tuples enclosed by <ans> and </ans> tags. For example:\n"
    "<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)],\n"
    "...]</ans>\n"
    "\n"
    "The tuple denotes the x, y location of the object in the image.\n"
    "Each object contains more than 3 points.\n"
    "\n"
    "The coordinates should be floats ranging between 0 and 1, indicating the relative locations of the "
    "points in the image, with (0,0) at the bottom-left corner.\n";

/// @brief Builds the ASM prompt for `quest` from `template_text`.
/// @param quest the task, e.g. "put the red cube on the green mat" (non-empty; inserted verbatim).
/// @param template_text the template (see file doc); the paper's by default.
/// @return the prompt, or `perception_errc::empty_query`, `unknown_placeholder`,
/// `bad_template`, `missing_placeholder` (offsets into `template_text`).
/// Example: `auto p = gvla::build_asm_prompt("pick up the red cube");`
[[nodiscard]] inline result<std::string> build_asm_prompt(std::string_view quest,
                                                          std::string_view template_text = default_asm_template) {
  if (quest.find_first_not_of(" \t\r\n") == std::string_view::npos)
    return make_error(perception_errc::empty_query, "the task text is empty");
  std::string out;
  out.reserve(template_text.size() + quest.size());
  bool used = false;
  for (std::size_t i = 0; i < template_text.size(); ++i) {
    const char c = template_text[i];
    if (c == '{') {
      if (i + 1 < template_text.size() && template_text[i + 1] == '{') {
        out.push_back('{');
        ++i;
        continue;
      }
      const std::size_t close = template_text.find('}', i + 1);
      const std::size_t next_open = template_text.find('{', i + 1);
      if (close == std::string_view::npos || (next_open != std::string_view::npos && next_open < close))
        return make_error(perception_errc::bad_template, "unmatched '{' in the prompt template", i);
      const std::string_view name = template_text.substr(i + 1, close - i - 1);
      if (name != "quest")
        return make_error(perception_errc::unknown_placeholder,
                          "unknown placeholder {" + std::string(name) + "} (only {quest} is known)", i);
      out.append(quest);
      used = true;
      i = close;
    } else if (c == '}') {
      if (i + 1 < template_text.size() && template_text[i + 1] == '}') {
        out.push_back('}');
        ++i;
        continue;
      }
      return make_error(perception_errc::bad_template, "unmatched '}' in the prompt template", i);
    } else {
      out.push_back(c);
    }
  }
  if (!used) return make_error(perception_errc::missing_placeholder, "the prompt template has no {quest}");
  return out;
}

}  // namespace gvla
