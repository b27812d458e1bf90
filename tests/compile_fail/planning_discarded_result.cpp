// SPDX-License-Identifier: Apache-2.0
// A parse result may not be ignored ([[nodiscard]]), here promoted to an error.
// expect: (ignoring return value|nodiscard)
#pragma GCC diagnostic error "-Wunused-result"
#include "gvla/planning/path_parser.hpp"

int main() {
  gvla::parse_path("<ans>[(0.1, 0.2, 0.3)]</ans>");
}
