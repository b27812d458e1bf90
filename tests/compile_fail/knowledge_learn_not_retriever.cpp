// SPDX-License-Identifier: Apache-2.0
// learn() needs a knowledge_retriever: a plain vector of items is not one.
// expect: knowledge_retriever
#include "gvla/backends/scripted_llm.hpp"
#include "gvla/knowledge/learn.hpp"

int main() {
  gvla::scripted_llm llm;
  std::vector<gvla::knowledge_item> items;
  auto r = gvla::learn(gvla::episode_summary{}, llm, items);
  return r.has_value() ? 0 : 1;
}
