// SPDX-License-Identifier: Apache-2.0
#pragma once
// Helpers shared by tests of several areas. Test files of one area are compiled as one
// translation unit (a unity build), so a helper used by two files lives here or in the
// area's own *_test_util.hpp, never as two file-local copies.

#include "gvla/text/answer.hpp"

#include <limits>
#include <vector>

namespace gvla::test {

inline constexpr float nan_f = std::numeric_limits<float>::quiet_NaN();
inline constexpr float inf_f = std::numeric_limits<float>::infinity();
inline constexpr double nan_d = std::numeric_limits<double>::quiet_NaN();
inline constexpr double inf_d = std::numeric_limits<double>::infinity();

/// @brief Whether a parser reported a warning of kind `k`.
[[nodiscard]] inline bool has_warning(const std::vector<parse_warning>& w, warning_kind k) {
  for (const auto& x : w)
    if (x.kind == k) return true;
  return false;
}

}  // namespace gvla::test
