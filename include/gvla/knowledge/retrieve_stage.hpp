// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Stage `retrieve`: the knowledge items for an instruction, and the block of text
/// the planner's prompt carries them in.
///
/// Steps (`stage_failure::step`): `"retrieve"` (the retriever's error).
/// Thread-safety: as the retriever's const `retrieve`.

#include "gvla/core/stage.hpp"
#include "gvla/knowledge/concepts.hpp"
#include "gvla/knowledge/item.hpp"

#include <cstddef>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Settings of the retrieve stage.
struct retrieve_settings {
  std::size_t k{3};               ///< items retrieved (0 = none, the stage does not call the retriever)
  render_options render{};        ///< how the items are rendered into the prompt

  /// @brief Nothing, or `knowledge_errc::invalid_settings` naming the field: `k` above
  /// 4096 (a retriever asked for millions of items is a typo, not a request), or an
  /// invalid `render` (see `render_options::validate`).
  [[nodiscard]] result<void> validate() const {
    if (k > 4096)
      return setting_error(knowledge_errc::invalid_settings, "retrieve_settings::k", "must be in [0, 4096]",
                           std::to_string(k));
    return nested_settings(knowledge_errc::invalid_settings, "retrieve_settings::render", render.validate());
  }
};

/// @brief What the `retrieve` stage produced.
struct retrieve_report {
  std::vector<scored_item> items;  ///< best first
  std::string block;               ///< `render_knowledge(items)`, empty when there is none
};

/// @brief Stage `retrieve` (see the file doc).
/// Example: `auto known = gvla::retrieve_stage(bank, "put the cup on the mat", {.k = 3});`
template <class Retriever>
[[nodiscard]] stage_result<retrieve_report> retrieve_stage(const Retriever& retriever, std::string_view instruction,
                                                           const retrieve_settings& settings = {}) {
  static_assert(knowledge_retriever<Retriever>,
                "gvla::retrieve_stage: the retriever must model gvla::knowledge_retriever (or be gvla::no_knowledge)");
  stage_result<retrieve_report> out;
  if (settings.k == 0) return out;
  auto items = retriever.retrieve(instruction, settings.k);
  if (!items) return std::move(out.fail("retrieve", std::move(items.error())));
  out.report.items = std::move(*items);
  if (!out.report.items.empty()) out.report.block = render_knowledge(out.report.items, settings.render);
  return out;
}

}  // namespace gvla
