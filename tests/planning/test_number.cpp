// SPDX-License-Identifier: Apache-2.0
#include "gvla/text/number.hpp"

#include <doctest/doctest.h>

#include <charconv>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace {

/// The doubles that broke fixed-size buffers: the extremes, denormals, non-finite values.
std::vector<double> extreme_doubles() {
  using L = std::numeric_limits<double>;
  return {0.0,     -0.0,    1e-300,  -1e-300, L::denorm_min(), -L::denorm_min(), L::min(), 1e61,
          -1e61,   1e100,   1e308,   -1e308,  L::max(),        L::lowest(),      L::infinity(),
          -L::infinity(),   L::quiet_NaN(),   -L::quiet_NaN(), L::signaling_NaN(), 0.5, -123.4567};
}

bool printable_ascii(const std::string& s) {
  for (char c : s)
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7E) return false;
  return true;
}

}  // namespace

TEST_CASE("append_fixed: every double gives complete, printable text with the asked decimals") {
  for (const double v : extreme_doubles()) {
    for (const int decimals : {-5, 0, 1, 3, 9, 17, 18, 400}) {
      CAPTURE(v);
      CAPTURE(decimals);
      std::string s = "x=";
      gvla::text::append_fixed(s, v, decimals);
      REQUIRE(s.size() > 2);
      CHECK(printable_ascii(s));
      const std::string num = s.substr(2);
      if (std::isnan(v)) {
        CHECK(num == "nan");
        continue;
      }
      if (std::isinf(v)) {
        CHECK(num == (v > 0 ? "inf" : "-inf"));
        continue;
      }
      const int d = std::clamp(decimals, 0, gvla::text::max_fixed_decimals);
      const auto dot = num.find('.');
      if (d == 0) CHECK(dot == std::string::npos);
      else {
        REQUIRE(dot != std::string::npos);
        CHECK(num.size() - dot - 1 == static_cast<std::size_t>(d));
      }
      // The text reads back as the value rounded to d decimals.
      double back = 0;
      const auto r = std::from_chars(num.data(), num.data() + num.size(), back);
      REQUIRE(r.ec == std::errc{});
      CHECK(r.ptr == num.data() + num.size());
      CHECK(std::abs(back - v) <= std::max(std::abs(v) * 1e-15, std::pow(10.0, -d)));
    }
  }
  std::string big;
  gvla::text::append_fixed(big, 1e308, 3);
  CHECK(big.size() == 309 + 4);
  CHECK(big.substr(0, 4) == "1000");
}

TEST_CASE("append_shortest and append_integer round-trip the extremes") {
  for (const double v : extreme_doubles()) {
    CAPTURE(v);
    std::string s;
    gvla::text::append_shortest(s, v);
    CHECK(printable_ascii(s));
    if (!std::isfinite(v)) continue;
    double back = 1;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), back);
    REQUIRE(r.ec == std::errc{});
    CHECK(back == v);
  }
  std::string s;
  gvla::text::append_integer(s, std::numeric_limits<long long>::min());
  gvla::text::append_integer(s, ' ' - ' ');
  gvla::text::append_integer(s, std::numeric_limits<unsigned long long>::max());
  CHECK(s == "-9223372036854775808018446744073709551615");
}
