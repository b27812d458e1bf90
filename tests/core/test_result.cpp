// SPDX-License-Identifier: Apache-2.0
#include "gvla/core/result.hpp"

#include <doctest/doctest.h>

#include <ostream>

#include <string>
#include <system_error>

using namespace gvla;

namespace {
result<int> half(int v) {
  if (v % 2) return make_error(core_errc::invalid_argument, "odd", 3, 7);
  return v / 2;
}
}  // namespace

TEST_CASE("result: value and error channels") {
  auto a = half(8);
  REQUIRE(a);
  CHECK(*a == 4);
  auto b = half(3);
  REQUIRE_FALSE(b);
  CHECK(b.error().code == core_errc::invalid_argument);
  CHECK(b.error().code != core_errc::shape_mismatch);
  CHECK(b.error().message == "odd");
  CHECK(b.error().offset == 3u);
  CHECK(b.error().index == 7u);
  auto c = half(8).and_then(half).and_then(half);
  REQUIRE(c);
  CHECK(*c == 1);
  auto d = half(8).and_then(half).and_then(half).and_then(half);
  REQUIRE_FALSE(d);
  CHECK(d.error().code == core_errc::invalid_argument);
  result<void> ok{};
  CHECK(ok.has_value());
  result<void> bad = forward_error(b.error());
  REQUIRE_FALSE(bad);
  CHECK(bad.error().message == "odd");
  CHECK(bad.error().offset == 3u);
}

TEST_CASE("error::what formats category, code, message, offset and index") {
  CHECK(half(3).error().what() == "gvla.core: invalid argument: odd (at byte 3) (index 7)");
  const error e{make_error_code(core_errc::no_valid_depth), "", std::nullopt, std::nullopt};
  CHECK(e.what() == "gvla.core: no valid depth");
  const error f{make_error_code(core_errc::io_error), "x", std::nullopt, 0};
  CHECK(f.what() == "gvla.core: i/o error: x (index 0)");
}

TEST_CASE("core_errc is a registered error-code enum with a name for every value") {
  static_assert(std::is_error_code_enum_v<core_errc>);
  const std::pair<core_errc, const char*> all[] = {
      {core_errc::invalid_argument, "invalid argument"}, {core_errc::shape_mismatch, "shape mismatch"},
      {core_errc::empty_input, "empty input"},           {core_errc::no_valid_depth, "no valid depth"},
      {core_errc::too_few_points, "too few points"},     {core_errc::out_of_range, "out of range"},
      {core_errc::buffer_too_small, "buffer too small"}, {core_errc::too_large, "too large"},
      {core_errc::io_error, "i/o error"},                {core_errc::bad_format, "bad format"},
  };
  int expected_value = 1;
  for (const auto& [code, text] : all) {
    const std::error_code ec = code;  // implicit, via is_error_code_enum
    CHECK(ec.value() == expected_value++);
    CHECK(ec.message() == text);
    CHECK(std::string(ec.category().name()) == "gvla.core");
    CHECK(describe(code) == text);
  }
  CHECK(describe(static_cast<core_errc>(200)) == "unknown core error");
  CHECK(make_error_code(core_errc::bad_format).category() == make_error_code(core_errc::io_error).category());
  CHECK(std::error_code(core_errc::io_error) != std::error_code(EIO, std::generic_category()));
}
