// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Locale-free number formatting for every text gvla builds (messages, prompts,
/// answers): the result of `std::to_chars` is always checked, so no byte of an
/// unwritten buffer ever reaches the text.
///
/// Guarantees, for every `double` (±0, denormals, ±1e308, NaN, ±inf):
///  - the appended text is printable ASCII (`-`, `.`, digits, or `nan` / `inf` / `-inf`);
///  - finite values are in fixed notation with exactly `decimals` decimals (clamped to
///    [0, `max_fixed_decimals`]); the buffer holds the 309 integer digits of `DBL_MAX`,
///    so fixed notation never fails; were it to fail, the shortest round-trip form is
///    used instead (never partial text).
///
/// Thread-safety: pure functions.

#include "gvla/core/config.hpp"
#include <algorithm>
#include <charconv>
#include <cmath>
#include <string>
#include <system_error>

namespace gvla::text {

/// @brief Most decimals `append_fixed` prints (more are clamped to this).
inline constexpr int max_fixed_decimals = 17;

/// @brief Appends `v` in fixed notation with `decimals` decimals; `nan`, `inf`, `-inf` for
/// non-finite values.
/// @param[in,out] out the text to append to.
/// @param[in] v any double.
/// @param[in] decimals digits after the point, clamped to [0, `max_fixed_decimals`].
/// Example: `std::string s; gvla::text::append_fixed(s, 1e308, 3);` appends 309 digits and ".000".
GVLA_INLINE void append_fixed(std::string& out, double v, int decimals)
#if GVLA_HEADER_BODIES
{
  if (std::isnan(v)) {
    out += "nan";
    return;
  }
  if (std::isinf(v)) {
    out += v > 0 ? "inf" : "-inf";
    return;
  }
  decimals = std::clamp(decimals, 0, max_fixed_decimals);
  // sign + 309 integer digits (DBL_MAX) + point + decimals, with room to spare.
  char buf[1 + 309 + 1 + max_fixed_decimals + 16];
  auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::fixed, decimals);
  if (r.ec != std::errc{}) r = std::to_chars(buf, buf + sizeof buf, v);  // shortest form: at most 24 chars
  if (r.ec != std::errc{}) {
    out += "nan";  // unreachable for a double; never append unwritten bytes
    return;
  }
  out.append(buf, r.ptr);
}
#else
;
#endif

/// @brief Appends `v` in the shortest form that reads back exactly (`1e+308`, `5e-324`);
/// `nan`, `inf`, `-inf` for non-finite values.
GVLA_INLINE void append_shortest(std::string& out, double v)
#if GVLA_HEADER_BODIES
{
  if (std::isnan(v)) {
    out += "nan";
    return;
  }
  if (std::isinf(v)) {
    out += v > 0 ? "inf" : "-inf";
    return;
  }
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  if (r.ec != std::errc{}) {
    out += "nan";
    return;
  }
  out.append(buf, r.ptr);
}
#else
;
#endif

/// @brief Appends the decimal form of an integer (checked like the others).
template <class I>
inline void append_integer(std::string& out, I v) {
  char buf[48];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  if (r.ec == std::errc{}) out.append(buf, r.ptr);
}

}  // namespace gvla::text
