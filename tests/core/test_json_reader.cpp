// SPDX-License-Identifier: Apache-2.0
#include "gvla/text/json_reader.hpp"

#include <doctest/doctest.h>

#include <string>

#include <sys/resource.h>

using gvla::core_errc;
using gvla::text::json_limits;
using gvla::text::read_json;

TEST_CASE("read_json: documents parse as nlohmann would, with duplicates, unicode and numbers") {
  const std::string text = R"( {"a": [1, -2, 3.5, 18446744073709551615, true, null, "x\u00e9\n"], "b": {"c": {}}, "a2": [], "a": 7} )";
  auto j = read_json(text);
  REQUIRE(j.has_value());
  CHECK(*j == nlohmann::json::parse(text));
  CHECK((*j)["a"] == 7);  // the last duplicate wins, as in nlohmann
  CHECK(read_json("[[[[]]]]")->dump() == "[[[[]]]]");
  CHECK(read_json("\"s\"")->get<std::string>() == "s");
  CHECK(read_json("0")->get<int>() == 0);
}

TEST_CASE("read_json: syntax errors are bad_format with the byte offset") {
  struct row {
    const char* text;
    std::size_t offset;
  };
  for (const row r : {row{"{\"a\": 1,}", 8}, row{"[1, 2", 5}, row{"", 0}, row{"[1] x", 4}, row{"{\"a\" 1}", 5},
                      row{"[1e400]", 1}}) {
    CAPTURE(r.text);
    auto j = read_json(r.text);
    REQUIRE_FALSE(j.has_value());
    CHECK(j.error().code == core_errc::bad_format);
    REQUIRE(j.error().offset.has_value());
    CHECK(*j.error().offset <= r.offset + 6);
    CHECK(*j.error().offset + 6 >= r.offset);
    for (char c : j.error().message) CHECK((static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) < 0x7F));
  }
  auto bad_utf8 = read_json(std::string("[\"\xff\xfe\"]"));
  REQUIRE_FALSE(bad_utf8.has_value());
  CHECK(bad_utf8.error().code == core_errc::bad_format);
}

TEST_CASE("read_json: depth, size and value limits are checked before the DOM is built") {
  // 2 x 10^5 levels crashed the recursive copies (a 400 KB input).
  const std::string deep = std::string(200000, '[') + std::string(200000, ']');
  auto d = read_json(deep);
  REQUIRE_FALSE(d.has_value());
  CHECK(d.error().code == core_errc::too_large);
  CHECK(d.error().offset == std::optional<std::size_t>(256));
  json_limits lim;
  lim.max_depth = 3;
  CHECK(read_json("[[[1]]]", lim).has_value());
  CHECK(read_json("[[[[1]]]]", lim).error().offset == std::optional<std::size_t>(3));
  CHECK(read_json(R"({"a":{"b":{"c":{}}}})", lim).error().code == core_errc::too_large);
  CHECK(read_json(R"(["[[[[[[", "{{{{"])", lim).has_value());  // brackets inside strings do not count
  CHECK(read_json(R"(["\"[[[[[["])", lim).has_value());        // nor after an escaped quote
  lim = {};
  lim.max_bytes = 10;
  CHECK(read_json("[1,2,3,4,5]", lim).error().code == core_errc::too_large);
  lim = {};
  lim.max_values = 4;
  CHECK(read_json("[1,2,3]", lim).has_value());
  CHECK(read_json("[1,2,3,4]", lim).error().code == core_errc::too_large);
}

TEST_CASE("read_json: peak memory of a hostile document stays within the documented bound") {
  // 16 MiB of "[[],[],...": millions of containers; refused by the value limit at 1 Mi.
  std::string many = "[";
  while (many.size() < (std::size_t{16} << 20)) many += "[],";
  many += "[]]";
  rusage before{};
  ::getrusage(RUSAGE_SELF, &before);
  json_limits lim;
  lim.max_values = std::size_t{1} << 20;
  auto j = read_json(many, lim);
  REQUIRE_FALSE(j.has_value());
  CHECK(j.error().code == core_errc::too_large);
  // Within the limit: 1 Mi empty arrays cost at most ~100 bytes each.
  std::string ok = "[";
  for (int i = 0; i < 500000; ++i) ok += "[],";
  ok += "[]]";
  auto k = read_json(ok, lim);
  REQUIRE(k.has_value());
  CHECK(k->size() == 500001);
  rusage after{};
  ::getrusage(RUSAGE_SELF, &after);
  const long grew_kib = after.ru_maxrss - before.ru_maxrss;
  MESSAGE("peak RSS growth: " << grew_kib << " KiB");
  CHECK(grew_kib < 150 * 1024);  // 100 bytes x 1 Mi values + the text, with room for sanitizers
}
