// SPDX-License-Identifier: Apache-2.0
// A bank over a type that is not an embedder (embed returns a plain vector, no error channel).
// expect: constraints not satisfied|embedder
#include "gvla/knowledge/bank.hpp"

struct plain {
  std::size_t dimension() const { return 3; }
  std::vector<float> embed(std::string_view) const { return {}; }
};

int main() {
  gvla::knowledge_bank<plain> bank;
  return static_cast<int>(bank.size());
}
