// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Knowledge items (the units of the knowledge bank), their error codes, and the
/// block of text the planner's system instruction receives.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"
#include "gvla/knowledge/detail/hash.hpp"

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <span>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace gvla {

/// @brief Codes of the knowledge area (bank, persistence, judge/extract orchestration).
enum class knowledge_errc : std::uint8_t {
  dimension_mismatch = 1,  ///< an embedding's length differs from the bank's dimension
  bad_embedding,           ///< an embedding holds NaN/inf, or the embedder returned a wrong size
  bad_item,                ///< an item lacks a required field, a field is too long, or not UTF-8
  duplicate_id,            ///< an item with this id is already in the bank
  corrupt_line,            ///< a persisted line is not a valid item (line number in `index`)
  torn_line,               ///< the last persisted line is incomplete (a crash mid-write)
  unsupported_version,     ///< the file was written by a newer format version
  io_error,                ///< open/read/write/fsync/lock failed (errno text in the message)
  too_large,               ///< a line or a file beyond the configured limits
  judge_unparseable,       ///< the judge's answer has no usable verdict
  extraction_unparseable,  ///< the extractor's answer has no usable items
  invalid_settings,        ///< a field of a knowledge settings struct is outside its domain (`validate()`)
};

[[nodiscard]] constexpr const char* category_name(knowledge_errc) noexcept { return "gvla.knowledge"; }

[[nodiscard]] constexpr std::string_view describe(knowledge_errc e) noexcept {
  switch (e) {
    case knowledge_errc::dimension_mismatch: return "embedding dimension mismatch";
    case knowledge_errc::bad_embedding: return "bad embedding";
    case knowledge_errc::bad_item: return "bad knowledge item";
    case knowledge_errc::duplicate_id: return "duplicate item id";
    case knowledge_errc::corrupt_line: return "corrupt line";
    case knowledge_errc::torn_line: return "torn last line";
    case knowledge_errc::unsupported_version: return "unsupported format version";
    case knowledge_errc::io_error: return "i/o error";
    case knowledge_errc::too_large: return "too large";
    case knowledge_errc::judge_unparseable: return "judge answer unparseable";
    case knowledge_errc::extraction_unparseable: return "extraction answer unparseable";
    case knowledge_errc::invalid_settings: return "invalid settings";
  }
  return "unknown knowledge error";
}

[[nodiscard]] inline std::error_code make_error_code(knowledge_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<knowledge_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::knowledge_errc> : std::true_type {};

namespace gvla {

/// @brief The outcome of the experience an item was extracted from (as judged).
enum class outcome : unsigned char { success, failure };

[[nodiscard]] constexpr std::string_view to_string(outcome o) noexcept {
  return o == outcome::success ? "success" : "failure";
}

/// @brief One knowledge item: a validated strategy (from a success) or a pitfall and
/// its guardrail (from a failure).
///
/// `id` is stable: when empty at `add`, the bank assigns `make_item_id(item)` (a hash of
/// the text fields and the creation time, the same on every machine). `embedding` is
/// optional: empty means "recompute with the bank's embedder"; when set, its length
/// must equal the bank's dimension.
struct knowledge_item {
  std::string id{};
  std::string title{};        ///< a few words
  std::string description{};  ///< one sentence
  std::string content{};      ///< a few sentences
  outcome source_outcome{outcome::success};
  std::string source_task{};  ///< the task instruction of the source experience
  std::vector<std::string> tags{};
  std::int64_t created_unix_ms{0};  ///< creation time, milliseconds since the Unix epoch (UTC)
  std::uint32_t revision{0};        ///< bumped when a near-duplicate is merged into the item
  std::vector<float> embedding{};   ///< optional; see above
  friend bool operator==(const knowledge_item&, const knowledge_item&) = default;
};

/// @brief A retrieved item and its cosine similarity to the query, in [-1, 1].
struct scored_item {
  knowledge_item item;
  float score{0.0f};
  friend bool operator==(const scored_item&, const scored_item&) = default;
};

/// @brief What `add` did with an item.
enum class add_action : unsigned char {
  added,      ///< stored as a new item
  skipped,    ///< a near-duplicate was already there (dedup rule `skip`)
  merged,     ///< merged into a near-duplicate (dedup rule `merge`); `id` is the target's
  discarded,  ///< the retriever keeps nothing (`no_knowledge`)
};

[[nodiscard]] constexpr std::string_view to_string(add_action a) noexcept {
  switch (a) {
    case add_action::added: return "added";
    case add_action::skipped: return "skipped";
    case add_action::merged: return "merged";
    case add_action::discarded: return "discarded";
  }
  return "discarded";
}

/// @brief The answer of `add`: the action taken and the id of the item that holds the
/// knowledge now (the new item, or the near-duplicate it was skipped for / merged into).
struct add_report {
  std::string id;
  add_action action{add_action::added};
  friend bool operator==(const add_report&, const add_report&) = default;
};

namespace detail {

/// @brief True when `s` is well-formed UTF-8 (no overlongs, no surrogates, <= U+10FFFF).
[[nodiscard]] constexpr bool valid_utf8(std::string_view s) noexcept {
  std::size_t i = 0;
  const std::size_t n = s.size();
  while (i < n) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      ++i;
      continue;
    }
    std::size_t len = 0;
    std::uint32_t cp = 0;
    if ((c & 0xE0) == 0xC0) {
      len = 2;
      cp = c & 0x1Fu;
    } else if ((c & 0xF0) == 0xE0) {
      len = 3;
      cp = c & 0x0Fu;
    } else if ((c & 0xF8) == 0xF0) {
      len = 4;
      cp = c & 0x07u;
    } else {
      return false;
    }
    if (n - i < len) return false;
    for (std::size_t k = 1; k < len; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (cc & 0x3Fu);
    }
    if ((len == 2 && cp < 0x80) || (len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000)) return false;
    if (cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += len;
  }
  return true;
}

inline void hex64(std::string& out, std::uint64_t v) {
  constexpr char digits[] = "0123456789abcdef";
  for (int shift = 60; shift >= 0; shift -= 4) out.push_back(digits[(v >> shift) & 0xFu]);
}

}  // namespace detail

/// @brief The stable id of an item: 16 hex digits of a fixed hash of its outcome, source
/// task, title, description, content and creation time (not of tags or embedding).
/// @return the same string on every machine and run for the same fields.
[[nodiscard]] GVLA_INLINE std::string make_item_id(const knowledge_item& item)
#if GVLA_HEADER_BODIES
{
  std::uint64_t h = 0xcbf29ce484222325ull;
  const auto field = [&h](std::string_view s) {
    h = detail::fnv1a64(s, h);
    h = detail::fnv1a64(std::string_view("\x1f", 1), h);  // field separator
  };
  field(to_string(item.source_outcome));
  field(item.source_task);
  field(item.title);
  field(item.description);
  field(item.content);
  field(std::to_string(item.created_unix_ms));
  std::string id;
  id.reserve(16);
  detail::hex64(id, detail::mix64(h));
  return id;
}
#else
;
#endif

/// @brief Limits on item fields, checked by `validate_item` (bytes).
struct item_limits {
  std::size_t max_title_bytes{512};         ///< >= 1 (a title is required)
  std::size_t max_description_bytes{4096};  ///< any (0 = no description)
  std::size_t max_content_bytes{16384};     ///< >= 1 (content is required)
  std::size_t max_task_bytes{16384};        ///< any (0 = no source task)
  std::size_t max_tags{64};                 ///< any (0 = no tags)
  std::size_t max_tag_bytes{128};           ///< any
  std::size_t max_id_bytes{128};            ///< >= 16 (the length of `make_item_id`)

  /// @brief Nothing, or `knowledge_errc::invalid_settings` naming "<owner>.<field>" for the
  /// first limit that would refuse every item. The owner (e.g. "bank_settings::limits")
  /// calls it from its own `validate()`.
  [[nodiscard]] result<void> validate(std::string_view owner) const {
    constexpr auto code = knowledge_errc::invalid_settings;
    const std::string o(owner);
    if (max_title_bytes < 1) return setting_error(code, o + ".max_title_bytes", "must be >= 1", max_title_bytes);
    if (max_content_bytes < 1) return setting_error(code, o + ".max_content_bytes", "must be >= 1", max_content_bytes);
    if (max_id_bytes < 16) return setting_error(code, o + ".max_id_bytes", "must be >= 16", max_id_bytes);
    return {};
  }
};

/// @brief Checks an item for storage: non-empty title and content; every text field
/// valid UTF-8 and within `limits`; finite embedding values.
/// @return nothing, or `knowledge_errc::bad_item` / `bad_embedding` naming the field.
[[nodiscard]] GVLA_INLINE result<void> validate_item(const knowledge_item& item, const item_limits& limits = {})
#if GVLA_HEADER_BODIES
{
  const auto text = [](std::string_view name, std::string_view v, std::size_t max) -> result<void> {
    if (v.size() > max)
      return make_error(knowledge_errc::bad_item,
                        std::string(name) + " is " + std::to_string(v.size()) + " bytes (limit " +
                            std::to_string(max) + ")");
    if (!detail::valid_utf8(v)) return make_error(knowledge_errc::bad_item, std::string(name) + " is not valid UTF-8");
    return {};
  };
  if (item.title.empty()) return make_error(knowledge_errc::bad_item, "title is empty");
  if (item.content.empty()) return make_error(knowledge_errc::bad_item, "content is empty");
  if (auto r = text("id", item.id, limits.max_id_bytes); !r) return r;
  for (char c : item.id)
    if (static_cast<unsigned char>(c) < 0x21 || c == '"' || c == '\\')
      return make_error(knowledge_errc::bad_item, "id holds a space, a control character, a quote or a backslash");
  if (auto r = text("title", item.title, limits.max_title_bytes); !r) return r;
  if (auto r = text("description", item.description, limits.max_description_bytes); !r) return r;
  if (auto r = text("content", item.content, limits.max_content_bytes); !r) return r;
  if (auto r = text("source_task", item.source_task, limits.max_task_bytes); !r) return r;
  if (item.tags.size() > limits.max_tags)
    return make_error(knowledge_errc::bad_item, "more than " + std::to_string(limits.max_tags) + " tags");
  for (std::size_t i = 0; i < item.tags.size(); ++i)
    if (auto r = text("tag", item.tags[i], limits.max_tag_bytes); !r) {
      r.error().index = i;
      return r;
    }
  for (std::size_t i = 0; i < item.embedding.size(); ++i) {
    const float v = item.embedding[i];
    if (!(v == v) || v > 3.4e38f || v < -3.4e38f)
      return make_error(knowledge_errc::bad_embedding, "embedding value is not finite", std::nullopt, i);
  }
  return {};
}
#else
;
#endif

/// @brief Settings of `render_knowledge`.
struct render_options {
  /// The first line of the block.
  std::string header{
      "Below are knowledge items distilled from past manipulation tasks (some from successes, some "
      "from failures). Use them when they apply to the current task; ignore them otherwise."};
  bool show_scores{false};       ///< append "(similarity 0.83)" to each heading
  bool show_source_task{true};   ///< name the past task each item came from
  std::size_t max_bytes{16384};  ///< stop adding items once the block would exceed this (any value: the first item is always kept)

  /// @brief Nothing, or `knowledge_errc::invalid_settings` when `header` is not valid UTF-8
  /// (the block goes into prompts and JSON request bodies). `render_knowledge` cannot fail;
  /// callers that take `render_options` from users (the pipeline) validate them first.
  [[nodiscard]] result<void> validate() const {
    if (!detail::valid_utf8(header))
      return setting_error(knowledge_errc::invalid_settings, "render_options::header", "must be valid UTF-8",
                           std::to_string(header.size()) + " bytes");
    return {};
  }
};

/// @brief Renders retrieved items as the block the planner injects into its system
/// instruction.
///
/// Format (one section per item, in the given order):
/// ```
/// <header>
///
/// ## Knowledge 1: <title> (from a successful task: "<source task>")
/// <description>
/// <content>
/// ```
/// Items from failures say "(from a failed task: ...)" so the planner reads them as
/// pitfalls. Items that would push the block past `opt.max_bytes` are left out (at
/// least the header and the first item are always rendered).
/// @return the block, or an empty string when `items` is empty (so "no knowledge" adds
/// nothing to the prompt).
[[nodiscard]] GVLA_INLINE std::string render_knowledge(std::span<const scored_item> items, const render_options& opt = {})
#if GVLA_HEADER_BODIES
{
  if (items.empty()) return {};
  std::string out = opt.header;
  out += "\n";
  for (std::size_t i = 0; i < items.size(); ++i) {
    const knowledge_item& it = items[i].item;
    std::string s = "\n## Knowledge " + std::to_string(i + 1) + ": " + it.title;
    if (opt.show_source_task && !it.source_task.empty()) {
      s += it.source_outcome == outcome::success ? " (from a successful task: \"" : " (from a failed task: \"";
      s += it.source_task;
      s += "\")";
    } else {
      s += it.source_outcome == outcome::success ? " (from a successful task)" : " (from a failed task)";
    }
    if (opt.show_scores) {
      char buf[32];
      const int pct = static_cast<int>(items[i].score * 100.0f + (items[i].score >= 0 ? 0.5f : -0.5f));
      std::snprintf(buf, sizeof buf, " (similarity %s%d.%02d)", pct < 0 ? "-" : "", std::abs(pct) / 100,
                    std::abs(pct) % 100);
      s += buf;
    }
    s += "\n";
    if (!it.description.empty()) s += it.description + "\n";
    s += it.content + "\n";
    if (i > 0 && out.size() + s.size() > opt.max_bytes) break;
    out += s;
  }
  return out;
}
#else
;
#endif

/// @brief Overload for a vector.
[[nodiscard]] inline std::string render_knowledge(const std::vector<scored_item>& items, const render_options& opt = {}) {
  return render_knowledge(std::span<const scored_item>(items), opt);
}

}  // namespace gvla
