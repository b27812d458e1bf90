// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `result<T>` and `error`: the channel for expected data failures.
///
/// gvla has three error channels (see README, "Errors"):
///  1. programmer errors (a contract violated by the calling code, e.g. two
///     views whose sizes must agree but do not, when the function documents
///     it as a precondition) are debug assertions or `std::invalid_argument`;
///  2. bad data from models or users (unparseable text, an empty mask, a frame
///     with no valid depth, no collision-free grasp) is a `result<T>` holding an
///     `error` with a specific code;
///  3. environment failures (out of memory, an unwritable file where the
///     function documents it) are exceptions.
///
/// Error codes are `std::error_code`s. Every area has its own enum (e.g.
/// `gvla::core_errc`, `gvla::parse_errc`) registered as an error-code enum, so
/// callers compare with `err.code == gvla::core_errc::no_valid_depth`.

#include <tl/expected.hpp>

#include <charconv>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <utility>

namespace gvla {

/// @brief One failure: a specific code, a human message, and where it happened.
///
/// `offset` is the byte offset into the text that was parsed (for parsers);
/// `index` is the element (point, step, candidate, line, ...) the failure is
/// about, when there is one. Both are optional and documented per function.
struct error {
  std::error_code code;
  std::string message;
  std::optional<std::size_t> offset{};
  std::optional<std::size_t> index{};

  /// @brief "category.code: message (at byte N) (index N)", for logs.
  [[nodiscard]] std::string what() const {
    std::string s = code.category().name();
    s += ": ";
    s += code.message();
    if (!message.empty()) {
      s += ": ";
      s += message;
    }
    if (offset) s += " (at byte " + std::to_string(*offset) + ")";
    if (index) s += " (index " + std::to_string(*index) + ")";
    return s;
  }
};

/// @brief The value or the error. An alias of `tl::expected<T, error>`
/// (`has_value()`, `value()`, `error()`, `and_then`, `map`, ...).
///
/// Every function that returns a `result` is `[[nodiscard]]`.
template <class T>
using result = tl::expected<T, error>;

/// @brief The `unexpected` half, so `return make_error(...)` converts to any `result<T>`.
template <class E, std::enable_if_t<std::is_error_code_enum_v<E>, int> = 0>
[[nodiscard]] inline tl::unexpected<error> make_error(E code, std::string message = {},
                                                      std::optional<std::size_t> offset = {},
                                                      std::optional<std::size_t> index = {}) {
  return tl::unexpected<error>(error{make_error_code(code), std::move(message), offset, index});
}

/// @brief Re-wraps an existing error (for forwarding a failure up a level).
[[nodiscard]] inline tl::unexpected<error> forward_error(error e) {
  return tl::unexpected<error>(std::move(e));
}

/// @brief The error of one setting outside its domain, as every `validate()` of an
/// options struct returns it: "<field> <requirement>, got <value>", e.g.
/// `setting_error(core_errc::invalid_settings, "lookup_options::radius", "must be in [0, 32]", r)`.
/// Numbers print in the shortest round-trip form ("nan", "inf", "-1", "0.25"); text is quoted.
template <class E, class V, std::enable_if_t<std::is_error_code_enum_v<E>, int> = 0>
[[nodiscard]] tl::unexpected<error> setting_error(E code, std::string_view field, std::string_view requirement,
                                                  const V& got) {
  std::string m(field);
  m += ' ';
  m += requirement;
  m += ", got ";
  if constexpr (std::is_same_v<V, bool>) {
    m += got ? "true" : "false";
  } else if constexpr (std::is_enum_v<V>) {
    m += std::to_string(static_cast<long long>(got));
  } else if constexpr (std::is_arithmetic_v<V>) {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, got);
    m.append(buf, r.ptr);
  } else {
    m += '"';
    m += std::string_view(got);
    m += '"';
  }
  return make_error(code, std::move(m));
}

/// @brief For a settings struct that holds another struct's settings: nothing when
/// `nested` holds a value, else its message re-coded as `code` with `field` in front
/// ("planner_settings::options: completion_options::max_tokens must be >= 1, got 0").
template <class E, std::enable_if_t<std::is_error_code_enum_v<E>, int> = 0>
[[nodiscard]] result<void> nested_settings(E code, std::string_view field, const result<void>& nested) {
  if (nested) return {};
  return make_error(code, std::string(field) + ": " + nested.error().message);
}

namespace detail {

/// @brief A `std::error_category` for an area's enum. The enum supplies, by ADL,
/// `category_name(E)` (a string literal) and `describe(E)` (a short text).
template <class E>
class enum_category final : public std::error_category {
 public:
  [[nodiscard]] const char* name() const noexcept override { return category_name(E{}); }
  [[nodiscard]] std::string message(int v) const override {
    return std::string(describe(static_cast<E>(v)));
  }
  [[nodiscard]] static const enum_category& instance() noexcept {
    static const enum_category c;
    return c;
  }
};

}  // namespace detail

/// @brief Codes of the core and geometry areas (views, camera, clouds, lift kernels).
enum class core_errc : std::uint8_t {
  invalid_argument = 1,  ///< a parameter is outside its documented domain (NaN focal length, k = 0, ...)
  shape_mismatch,        ///< two views/buffers that must agree in size do not
  empty_input,           ///< an empty mask, cloud or image where one is needed
  no_valid_depth,        ///< no valid depth where some is needed (all invalid window / mask)
  too_few_points,        ///< fewer valid points than asked for
  out_of_range,          ///< a coordinate outside the image / workspace / valid domain
  buffer_too_small,      ///< a caller-provided output buffer cannot hold the result
  too_large,             ///< a size beyond the documented limits (absurd image size, ...)
  io_error,              ///< a file could not be opened, read or written
  bad_format,            ///< a file or document is truncated or not of the expected format
  invalid_settings,      ///< a field of an options struct is outside its documented domain (`validate()`)
};

[[nodiscard]] constexpr const char* category_name(core_errc) noexcept { return "gvla.core"; }

[[nodiscard]] constexpr std::string_view describe(core_errc e) noexcept {
  switch (e) {
    case core_errc::invalid_argument: return "invalid argument";
    case core_errc::shape_mismatch: return "shape mismatch";
    case core_errc::empty_input: return "empty input";
    case core_errc::no_valid_depth: return "no valid depth";
    case core_errc::too_few_points: return "too few points";
    case core_errc::out_of_range: return "out of range";
    case core_errc::buffer_too_small: return "buffer too small";
    case core_errc::too_large: return "too large";
    case core_errc::io_error: return "i/o error";
    case core_errc::bad_format: return "bad format";
    case core_errc::invalid_settings: return "invalid settings";
  }
  return "unknown core error";
}

[[nodiscard]] inline std::error_code make_error_code(core_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<core_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::core_errc> : std::true_type {};
