// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Knowledge extraction: the prompt that distils a judged episode into at most a
/// few knowledge items (strategies from a success; what went wrong and how to prevent it
/// from a failure), and the tolerant parser of the fixed Markdown answer.

#include "gvla/core/config.hpp"
#include "gvla/knowledge/judge.hpp"

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief One item as the extractor wrote it.
struct extracted_item {
  std::string title;
  std::string description;
  std::string content;
  std::size_t offset{0};  ///< byte offset of its `# Memory Item` heading in the answer
  friend bool operator==(const extracted_item&, const extracted_item&) = default;
};

/// @brief Parsed items and the deviations tolerated on the way.
struct extraction_parse {
  std::vector<extracted_item> items;
  std::vector<parse_warning> warnings;
};

/// @brief The extractor's chat for a judged episode.
///
/// For a success the model is asked for validated, transferable strategies; for a
/// failure, for what went wrong and how to prevent it (pitfalls and guardrails). The
/// answer format is fixed:
/// ```
/// # Memory Item 1
/// ## Title <the title>
/// ## Description <one sentence>
/// ## Content <1-3 sentences>
/// ```
/// @param max_items at most this many items are asked for (the paper: several; default 3).
[[nodiscard]] GVLA_INLINE std::vector<chat_message> extraction_messages(const episode_summary& ep, const judge_verdict& verdict,
                                                                   std::size_t max_items = 3)
#if GVLA_HEADER_BODIES
{
  const std::string n = std::to_string(max_items);
  std::string sys =
      "You are an expert in robot manipulation. You will be given a task instruction, a summary of the scene, "
      "the trajectory the robot executed, and a judgement of whether it succeeded. Your job is to distil "
      "knowledge that helps a trajectory planner with future, similar tasks.\n\n";
  if (verdict.status == outcome::success) {
    sys += "The trajectory SUCCEEDED. Think about why it worked, then extract at most " + n +
           " validated strategies: how the objects were approached, grasped, moved and released, which "
           "heights, directions and clearances worked, and in what order. Make them general enough to transfer "
           "to other objects and scenes.\n\n";
  } else {
    sys += "The trajectory FAILED. Reflect on what went wrong and why, then extract at most " + n +
           " items of counterfactual knowledge: the pitfall, and the guardrail that prevents it next time "
           "(what to check, what to do instead). Make them general enough to transfer to other tasks.\n\n";
  }
  sys += "Do not repeat the task's specific coordinates. Answer with Markdown in exactly this format and nothing "
         "else:\n"
         "# Memory Item 1\n"
         "## Title <the title of the memory item>\n"
         "## Description <one sentence summary of the memory item>\n"
         "## Content <1-3 sentences describing the insight>\n\n"
         "# Memory Item 2\n"
         "...";
  std::vector<chat_message> m;
  m.push_back(chat_message{chat_role::system, std::move(sys)});
  std::string user = "Task: " + ep.task + "\n\nScene:\n" + (ep.scene_summary.empty() ? "(not given)" : ep.scene_summary) +
                     "\n\nExecuted trajectory:\n" + (ep.trajectory.empty() ? "(empty)" : ep.trajectory) +
                     "\n\nJudgement: " + std::string(to_string(verdict.status)) +
                     (verdict.thoughts.empty() ? std::string() : " (" + verdict.thoughts + ")");
  m.push_back(chat_message{chat_role::user, std::move(user)});
  return m;
}
#else
;
#endif

/// @brief Parses the extractor's Markdown answer.
///
/// Items start at headings `# Memory Item <i>` (any number of `#`, any letter case, the
/// number optional, `Knowledge Item` also accepted); within an item, headings `## Title`,
/// `## Description`, `## Content` (or `Title:` style labels, any case) start fields; a
/// field's value is the rest of its heading line (after an optional `:`) plus the
/// following lines up to the next heading, joined with single spaces. Tolerated, with
/// warnings: a reasoning block, code fences, prose before the first item or unknown
/// headings, labels in another case.
///
/// Strict on the fields: every item needs a non-empty title, description and content,
/// and at most `max_items` items are allowed.
/// @return the items and warnings; or (offsets into `text`, `index` = the item)
///  - `parse_errc::too_large` beyond `limits.max_input_bytes`, `unclosed_block` for an
///    unclosed `<think>`, `empty_answer` when nothing is left;
///  - `parse_errc::no_answer_block` when there is no `Memory Item` heading;
///  - `parse_errc::missing_field` when an item lacks a field (offset at its heading);
///  - `parse_errc::bad_value` when an item gives a field twice;
///  - `parse_errc::too_many_items` for more than `max_items` items (offset at the first extra).
[[nodiscard]] GVLA_INLINE result<extraction_parse> parse_extraction(std::string_view text, std::size_t max_items = 3,
                                                               const parse_limits& limits = {})
#if GVLA_HEADER_BODIES
{
  extraction_parse out;
  auto& w = out.warnings;
  const std::size_t cap = limits.max_warnings;
  auto start = text::skip_reasoning(text, w, limits);
  if (!start) return forward_error(std::move(start.error()));
  const std::size_t to = text.size();
  if (text::skip_space(text, *start, to) >= to) return make_error(parse_errc::empty_answer, "no answer after the reasoning", *start);

  enum class field { none, title, description, content, other };
  struct building {
    extracted_item item;
    bool have[3] = {false, false, false};
  };
  std::optional<building> cur;
  field cur_field = field::none;
  bool fence_seen = false;
  bool prose_warned = false;
  std::size_t n_items = 0;

  auto value_of = [&](field f) -> std::string* {
    if (!cur) return nullptr;
    switch (f) {
      case field::title: return &cur->item.title;
      case field::description: return &cur->item.description;
      case field::content: return &cur->item.content;
      default: return nullptr;
    }
  };
  auto finish = [&]() -> result<void> {
    if (!cur) return {};
    const char* names[3] = {"Title", "Description", "Content"};
    std::string* vals[3] = {&cur->item.title, &cur->item.description, &cur->item.content};
    for (int k = 0; k < 3; ++k)
      if (vals[k]->empty())
        return make_error(parse_errc::missing_field, std::string("memory item without a ") + names[k], cur->item.offset,
                          out.items.size());
    out.items.push_back(std::move(cur->item));
    cur.reset();
    return {};
  };
  auto append = [](std::string& dst, std::string_view s) {
    if (s.empty()) return;
    if (!dst.empty()) dst.push_back(' ');
    dst.append(s);
  };
  auto prose = [&](std::size_t at, const char* msg) {
    if (!prose_warned) text::push_warning(w, cap, warning_kind::prose_around_answer, at, msg);
    prose_warned = true;
  };

  for (const auto& ln : text::split_lines(text, *start, to)) {
    std::size_t p = text::skip_space(text, ln.begin, ln.end);
    if (p >= ln.end) continue;
    if (ln.end - p >= 3 && text.substr(p, 3) == "```") {
      if (!fence_seen) text::push_warning(w, cap, warning_kind::code_fence, p, "markdown code fence dropped");
      fence_seen = true;
      continue;
    }
    std::size_t hashes = 0;
    std::size_t q = p;
    while (q < ln.end && text[q] == '#') {
      ++q;
      ++hashes;
    }
    // Bold pseudo-headings: "**Title:** ...".
    std::size_t lab = text::skip_space(text, q, ln.end);
    while (lab < ln.end && text[lab] == '*') ++lab;
    bool exact = true;
    // An item heading?
    std::optional<std::size_t> after_item;
    for (std::string_view name : {"Memory Item", "Knowledge Item"}) {
      if (text::match_icase(text.substr(0, ln.end), lab, name, exact)) {
        after_item = lab + name.size();
        break;
      }
    }
    if (after_item && (hashes > 0 || lab > p)) {
      if (auto r = finish(); !r) return forward_error(std::move(r.error()));
      if (++n_items > max_items)
        return make_error(parse_errc::too_many_items,
                          "more than " + std::to_string(max_items) + " memory items", p, n_items - 1);
      if (!exact) text::push_warning(w, cap, warning_kind::case_normalised, lab, "item heading in another letter case");
      cur.emplace();
      cur->item.offset = p;
      cur_field = field::none;
      continue;
    }
    // A field heading or label?
    field f = field::none;
    std::size_t value_begin = 0;
    {
      const struct {
        std::string_view name;
        field f;
      } names[] = {{"Title", field::title}, {"Description", field::description}, {"Content", field::content}};
      for (const auto& nm : names) {
        bool ex = true;
        if (!text::match_icase(text.substr(0, ln.end), lab, nm.name, ex)) continue;
        std::size_t v = lab + nm.name.size();
        const bool word_end = v >= ln.end || !((text[v] >= 'a' && text[v] <= 'z') || (text[v] >= 'A' && text[v] <= 'Z'));
        if (!word_end) continue;
        while (v < ln.end && (text[v] == '*' || text[v] == '_')) ++v;
        bool colon = false;
        if (v < ln.end && text[v] == ':') {
          ++v;
          colon = true;
        } else if (ln.end - v >= 3 && text.substr(v, 3) == "\xEF\xBC\x9A") {
          v += 3;
          colon = true;
        }
        if (hashes == 0 && !colon) continue;  // a plain line starting with the word "Content"
        while (v < ln.end && (text[v] == '*' || text[v] == '_')) ++v;
        if (!ex) text::push_warning(w, cap, warning_kind::case_normalised, lab, "field label in another letter case");
        f = nm.f;
        value_begin = v;
        break;
      }
    }
    if (f != field::none) {
      if (!cur) {
        prose(p, "a field before the first Memory Item heading");
        cur_field = field::other;
        continue;
      }
      const int k = f == field::title ? 0 : f == field::description ? 1 : 2;
      if (cur->have[k])
        return make_error(parse_errc::bad_value, "a memory item gives the same field twice", p, out.items.size());
      cur->have[k] = true;
      cur_field = f;
      const auto [vb, ve] = text::trim_decor(text, value_begin, ln.end);
      append(*value_of(f), text.substr(vb, ve > vb ? ve - vb : 0));
      continue;
    }
    if (hashes > 0) {  // an unknown heading: ends the current field
      prose(p, "an unknown heading");
      cur_field = field::other;
      continue;
    }
    // A continuation line.
    if (std::string* dst = value_of(cur_field)) {
      const auto [vb, ve] = text::trim_decor(text, p, ln.end);
      append(*dst, text.substr(vb, ve > vb ? ve - vb : 0));
    } else {
      prose(p, cur ? "text outside the fields of a memory item" : "text before the first memory item");
    }
  }
  if (n_items == 0) return make_error(parse_errc::no_answer_block, "no \"# Memory Item\" heading", *start);
  if (auto r = finish(); !r) return forward_error(std::move(r.error()));
  return out;
}
#else
;
#endif

}  // namespace gvla
