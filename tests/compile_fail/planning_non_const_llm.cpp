// SPDX-License-Identifier: Apache-2.0
// A backend whose complete() is not const is not an llm_backend: the planner rejects it.
// expect: (constraints not satisfied|llm_backend)
#include "gvla/planning/planner.hpp"

struct non_const_llm {
  gvla::result<gvla::completion> complete(std::span<const gvla::chat_message>, const gvla::completion_options&) {
    return gvla::completion{};
  }
};

int main() {
  gvla::planner<non_const_llm> p;
  (void)p;
}
