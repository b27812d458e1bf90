// SPDX-License-Identifier: Apache-2.0
// Compile-only: the knowledge concepts accept their models and reject near misses.
#include "gvla/knowledge/bank.hpp"
#include "gvla/knowledge/concepts.hpp"
#include "gvla/knowledge/embedder.hpp"

#include <string>

namespace {

struct good_embedder {
  std::size_t dimension() const { return 3; }
  gvla::result<std::vector<float>> embed(std::string_view) const { return std::vector<float>(3); }
};
struct embed_not_const {
  std::size_t dimension() const { return 3; }
  gvla::result<std::vector<float>> embed(std::string_view) { return std::vector<float>(3); }
};
struct embed_returns_vector {  // no error channel
  std::size_t dimension() const { return 3; }
  std::vector<float> embed(std::string_view) const { return {}; }
};
struct embed_no_dimension {
  gvla::result<std::vector<float>> embed(std::string_view) const { return std::vector<float>(3); }
};
struct embed_doubles {
  std::size_t dimension() const { return 3; }
  gvla::result<std::vector<double>> embed(std::string_view) const { return std::vector<double>(3); }
};

struct good_retriever {
  gvla::result<std::vector<gvla::scored_item>> retrieve(std::string_view, std::size_t) const { return {}; }
  gvla::result<gvla::add_report> add(gvla::knowledge_item) { return gvla::add_report{}; }
};
struct retrieve_not_const {
  gvla::result<std::vector<gvla::scored_item>> retrieve(std::string_view, std::size_t) { return {}; }
  gvla::result<gvla::add_report> add(gvla::knowledge_item) { return gvla::add_report{}; }
};
struct no_add {
  gvla::result<std::vector<gvla::scored_item>> retrieve(std::string_view, std::size_t) const { return {}; }
};
struct add_returns_bool {
  gvla::result<std::vector<gvla::scored_item>> retrieve(std::string_view, std::size_t) const { return {}; }
  bool add(gvla::knowledge_item) { return true; }
};
struct retrieve_returns_items {  // unscored
  gvla::result<std::vector<gvla::knowledge_item>> retrieve(std::string_view, std::size_t) const { return {}; }
  gvla::result<gvla::add_report> add(gvla::knowledge_item) { return gvla::add_report{}; }
};

}  // namespace

static_assert(gvla::embedder<gvla::hashing_embedder>);
static_assert(gvla::embedder<good_embedder>);
static_assert(!gvla::embedder<embed_not_const>);
static_assert(!gvla::embedder<embed_returns_vector>);
static_assert(!gvla::embedder<embed_no_dimension>);
static_assert(!gvla::embedder<embed_doubles>);
static_assert(!gvla::embedder<int>);

static_assert(gvla::knowledge_retriever<gvla::no_knowledge>);
static_assert(gvla::knowledge_retriever<gvla::knowledge_bank<>>);
static_assert(gvla::knowledge_retriever<gvla::knowledge_bank<good_embedder>>);
static_assert(gvla::knowledge_retriever<good_retriever>);
static_assert(!gvla::knowledge_retriever<retrieve_not_const>);
static_assert(!gvla::knowledge_retriever<no_add>);
static_assert(!gvla::knowledge_retriever<add_returns_bool>);
static_assert(!gvla::knowledge_retriever<retrieve_returns_items>);
static_assert(!gvla::knowledge_retriever<gvla::hashing_embedder>);
