// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The `embedder` and `knowledge_retriever` concepts, and the `no_knowledge` null
/// policy.

#include "gvla/knowledge/item.hpp"

#include <concepts>
#include <cstddef>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

namespace gvla {

namespace detail {
/// @brief `T` is exactly `R` after dropping references and cv: a plain value that merely
/// converts to `result<...>` (and so has no error channel) does not qualify.
template <class T, class R>
concept returns_exactly = std::same_as<std::remove_cvref_t<T>, R>;
}  // namespace detail

/// @brief Text to a float vector of a fixed dimension (a sentence-embedding model, or
/// the weight-free `hashing_embedder`).
///
/// Requirements, for `const E& e` and `std::string_view text`:
///  1. `e.dimension()` returns the vector length (convertible to `std::size_t`), > 0, and
///     the same value for the whole lifetime of `e`.
///  2. `e.embed(text)` returns `result<std::vector<float>>` (exactly: a plain vector has no error channel) whose value has
///     exactly `e.dimension()` finite elements.
///  3. A failure of the model (a remote embedder that cannot be reached) is an error,
///     never an exception and never a zero vector.
///
/// Semantics the syntax cannot state: `embed` is deterministic for the same text (the
/// bank's persisted embeddings rely on it), const, and callable from several threads at
/// once. The vector need not be normalised: the bank L2-normalises it. An all-zero
/// vector (e.g. for an empty text) is allowed and has similarity 0 with everything.
template <class E>
concept embedder = requires(const E& e, std::string_view text) {
  { e.dimension() } -> std::convertible_to<std::size_t>;
  { e.embed(text) } -> detail::returns_exactly<result<std::vector<float>>>;
};

/// @brief A store of knowledge items that answers "which past experience is relevant".
///
/// Requirements, for `R& r`, `const R& cr`, `std::string_view query`, `std::size_t k`
/// and `knowledge_item item`:
///  1. `cr.retrieve(query, k)` returns `result<std::vector<scored_item>>` (exactly):
///     at most `k` items, best first (descending score); equal scores in a fixed,
///     documented order. `k == 0` and an empty store give an empty vector, not an error.
///  2. `r.add(item)` returns `result<add_report>` (exactly): the item is in the store
///     (or deliberately not, as the report says) when it returns a value.
///  3. Failures (an embedder error, a persistence error, a bad item) are errors with a
///     specific code, never exceptions.
///
/// Semantics the syntax cannot state: `retrieve` is const and may run concurrently with
/// other `retrieve` calls; whether it may run concurrently with `add` is documented by
/// the model (`knowledge_bank`: yes). Returned items are copies: the caller owns them.
template <class R>
concept knowledge_retriever = requires(R& r, const R& cr, std::string_view query, std::size_t k, knowledge_item item) {
  { cr.retrieve(query, k) } -> detail::returns_exactly<result<std::vector<scored_item>>>;
  { r.add(std::move(item)) } -> detail::returns_exactly<result<add_report>>;
};

/// @brief The null retriever: retrieves nothing and keeps nothing. The pipeline uses it
/// when knowledge is off, so the planning stage has no `if`. Stateless and thread-safe.
struct no_knowledge {
  /// @return always an empty vector.
  [[nodiscard]] result<std::vector<scored_item>> retrieve(std::string_view /*query*/, std::size_t /*k*/) const {
    return std::vector<scored_item>{};
  }
  /// @return `{item.id, add_action::discarded}`; the item is dropped.
  [[nodiscard]] result<add_report> add(knowledge_item item) { return add_report{std::move(item.id), add_action::discarded}; }
};

static_assert(knowledge_retriever<no_knowledge>, "no_knowledge must model knowledge_retriever");

}  // namespace gvla
