// SPDX-License-Identifier: Apache-2.0
// C1 (a): a file that includes only the umbrella header.
#include <gvla/gvla.hpp>

int main() { return 0; }
