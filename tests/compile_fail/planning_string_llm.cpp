// SPDX-License-Identifier: Apache-2.0
// A backend that returns a bare string (no error channel, no finish reason) is not an llm_backend.
// expect: (constraints not satisfied|llm_backend)
#include "gvla/planning/planner.hpp"

#include <string>

struct string_llm {
  std::string complete(std::span<const gvla::chat_message>, const gvla::completion_options&) const { return {}; }
};

int main() {
  gvla::planner<string_llm> p;
  (void)p;
}
