// SPDX-License-Identifier: Apache-2.0
#pragma once
// Helpers shared by tests of several areas. Test files of one area are compiled as one
// translation unit (a unity build), so a helper used by two files lives here or in the
// area's own *_test_util.hpp, never as two file-local copies.

#include "gvla/core/result.hpp"
#include "gvla/text/answer.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <string>
#include <string_view>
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

/// @brief Checks that `r` (a `result<T>`) failed with `code` and a message naming `field`
/// (a settings struct's `validate()`, or a function given those settings).
template <class R, class E>
void check_setting_error(const R& r, E code, std::string_view field) {
  CAPTURE(field);
  REQUIRE_FALSE(r.has_value());
  CAPTURE(r.error().message);
  CHECK(r.error().code == code);
  CHECK(r.error().message.find(field) != std::string::npos);
}

}  // namespace gvla::test
