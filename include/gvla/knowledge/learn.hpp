// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `learn`: knowledge construction and consolidation after a task — judge the
/// episode (LLM-as-a-judge, no ground truth), extract items, add them to the bank.

#include "gvla/core/stage.hpp"
#include "gvla/knowledge/concepts.hpp"
#include "gvla/knowledge/extract.hpp"
#include "gvla/knowledge/judge.hpp"
#include "gvla/llm/concepts.hpp"

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Settings of `learn`.
struct learn_options {
  std::size_t max_items{3};                 ///< items asked for and accepted per episode, >= 1
  completion_options judge_options{};       ///< sampling for the judge (e.g. temperature 0)
  completion_options extract_options{};     ///< sampling for the extractor
  std::optional<std::int64_t> created_unix_ms{};  ///< creation time of the items (unset: the system clock now), >= 0
  std::vector<std::string> tags{};          ///< added to every item (after the episode's tags), each non-empty
  parse_limits limits{};                    ///< for both parsers (`max_input_bytes`, `max_depth`, `max_items` >= 1)

  /// @brief Nothing, or `knowledge_errc::invalid_settings` naming the first field outside
  /// its domain (the completion options' own checks included).
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = knowledge_errc::invalid_settings;
    if (max_items < 1) return setting_error(code, "learn_options::max_items", "must be >= 1", max_items);
    if (auto ok = nested_settings(code, "learn_options::judge_options", judge_options.validate()); !ok) return ok;
    if (auto ok = nested_settings(code, "learn_options::extract_options", extract_options.validate()); !ok) return ok;
    if (created_unix_ms && *created_unix_ms < 0)
      return setting_error(code, "learn_options::created_unix_ms", "must be >= 0", *created_unix_ms);
    for (std::size_t i = 0; i < tags.size(); ++i)
      if (tags[i].empty())
        return setting_error(code, "learn_options::tags[" + std::to_string(i) + "]", "must not be empty", tags[i]);
    return limits.validate(code, "learn_options::limits");
  }
};

/// @brief What `learn` did.
struct learn_report {
  judge_verdict verdict;
  std::vector<knowledge_item> items;     ///< the items handed to the bank, in order
  std::vector<add_report> added;         ///< the bank's answer for each (added / skipped / merged / discarded)
  std::vector<parse_warning> judge_warnings;
  std::vector<parse_warning> extract_warnings;
};

/// @brief Stage `learn`: judge -> extract -> consolidate, for one finished episode.
///
/// Asks `llm` for a verdict (`judge_messages`, `parse_judge`), then for at most
/// `opt.max_items` items (`extraction_messages`, `parse_extraction`), builds knowledge
/// items (outcome = the verdict, source task = `ep.task`, tags = episode tags + options
/// tags, one creation time) and adds them to `bank` one by one.
///
/// Steps (`stage_failure::step`): `"judge"`, `"extract"`, `"add"`. The report keeps what
/// was done before the failing step (the verdict; the items added before a failing add).
/// @return the report; or failed, with nothing added:
///  - `knowledge_errc::invalid_settings` (`opt.validate()`, checked before any call, step `"settings"`);
///  - the backend's error when a completion fails (`backend_errc`);
///  - `knowledge_errc::judge_unparseable` when the judge's answer cannot be parsed (the
///    message carries the parser's error, `offset` its byte offset in the answer);
///  - `knowledge_errc::extraction_unparseable` likewise for the extractor;
///  or the bank's error for an item (`index` = the item; the items before it stay added).
///
/// Example:
/// ```
/// auto rep = gvla::learn(ep, llm, bank);
/// if (!rep) log(rep.error().what());          // e.g. "judge answer unparseable: ..."
/// ```
template <llm_backend L, knowledge_retriever R>
[[nodiscard]] stage_result<learn_report> learn_stage(const episode_summary& ep, const L& llm, R& bank,
                                                     const learn_options& opt = {}) {
  stage_result<learn_report> out;
  learn_report& rep = out.report;
  if (auto ok = opt.validate(); !ok) return std::move(out.fail("settings", std::move(ok.error())));
  const auto unparseable = [](knowledge_errc code, const char* who, const completion& c, const error& e) {
    std::string msg = std::string(who) + " answer could not be parsed: " + e.what();
    if (c.finish == finish_reason::length) msg += " (the completion was cut by the token limit)";
    return make_error(code, std::move(msg), e.offset);
  };
  // (a) judge
  const auto jm = judge_messages(ep);
  auto jc = llm.complete(std::span<const chat_message>(jm), opt.judge_options);
  if (!jc) return std::move(out.fail("judge", std::move(jc.error())));
  auto jp = parse_judge(jc->text, opt.limits);
  if (!jp) return std::move(out.fail("judge", unparseable(knowledge_errc::judge_unparseable, "judge", *jc, jp.error())));
  rep.verdict = std::move(jp->verdict);
  rep.judge_warnings = std::move(jp->warnings);
  // (b) extract
  const auto em = extraction_messages(ep, rep.verdict, opt.max_items);
  auto ec = llm.complete(std::span<const chat_message>(em), opt.extract_options);
  if (!ec) return std::move(out.fail("extract", std::move(ec.error())));
  auto xp = parse_extraction(ec->text, opt.max_items, opt.limits);
  if (!xp)
    return std::move(out.fail("extract", unparseable(knowledge_errc::extraction_unparseable, "extraction", *ec, xp.error())));
  rep.extract_warnings = std::move(xp->warnings);
  // (c) consolidate by addition
  const std::int64_t now = opt.created_unix_ms.value_or(std::chrono::duration_cast<std::chrono::milliseconds>(
                                                             std::chrono::system_clock::now().time_since_epoch())
                                                             .count());
  for (auto& x : xp->items) {
    knowledge_item it;
    it.title = std::move(x.title);
    it.description = std::move(x.description);
    it.content = std::move(x.content);
    it.source_outcome = rep.verdict.status;
    it.source_task = ep.task;
    it.tags = ep.tags;
    it.tags.insert(it.tags.end(), opt.tags.begin(), opt.tags.end());
    it.created_unix_ms = now;
    it.id = make_item_id(it);
    bool repeat = false;  // the extractor wrote the same item twice: keep one
    for (const auto& prev : rep.items) repeat = repeat || prev.id == it.id;
    if (!repeat) rep.items.push_back(std::move(it));
  }
  for (std::size_t i = 0; i < rep.items.size(); ++i) {
    auto a = bank.add(rep.items[i]);
    if (!a) {
      error e = std::move(a.error());
      e.index = i;
      return std::move(out.fail("add", std::move(e)));
    }
    rep.added.push_back(std::move(*a));
  }
  return out;
}

/// @brief `learn_stage` as a plain `result`: the report, or the failing step's error.
template <llm_backend L, knowledge_retriever R>
[[nodiscard]] result<learn_report> learn(const episode_summary& ep, const L& llm, R& bank, const learn_options& opt = {}) {
  auto s = learn_stage(ep, llm, bank, opt);
  if (!s) return forward_error(std::move(s.failure->error));
  return std::move(s.report);
}

}  // namespace gvla
