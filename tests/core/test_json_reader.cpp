// SPDX-License-Identifier: Apache-2.0
#include "gvla/text/json_reader.hpp"

#include <doctest/doctest.h>

#include <string>

#include <sys/resource.h>

using gvla::core_errc;
using gvla::text::json_limits;
using gvla::text::read_json;

TEST_CASE("read_json: documents parse as nlohmann would, with unicode and numbers") {
  const std::string text = R"( {"a": [1, -2, 3.5, 18446744073709551615, true, null, "x\u00e9\n"], "b": {"c": {}}, "a2": [], "a\u0000": 7} )";
  auto j = read_json(text);
  REQUIRE(j.has_value());
  CHECK(*j == nlohmann::json::parse(text));
  CHECK((*j)[std::string("a\0", 2)] == 7);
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

TEST_CASE("read_json: a member name twice in one object is bad_format at the second name") {
  struct row {
    std::string text;
    std::size_t offset;  // of the second name's opening quote
  };
  const std::string deep = R"([{"a": 1}, {"b": {"c": [1, {"a": 0, "a": 0}]}}])";
  const std::string nested = R"({"cam": {"fx": 600, "fy": 600, "fx": 900}})";
  const std::string escaped = R"({"k\"ey": 1, "x": {"k\"ey": 2}, "k\u0022ey": 3})";  // the same name written two ways
  for (const row& r : {row{R"({"a": 1, "a": 2})", 9}, row{nested, nested.rfind("\"fx\"")},
                       row{deep, deep.rfind("\"a\"")}, row{escaped, escaped.rfind("\"k")}}) {
    CAPTURE(r.text);
    auto j = read_json(r.text, {}, "camera JSON");
    REQUIRE_FALSE(j.has_value());
    CHECK(j.error().code == core_errc::bad_format);
    CHECK(j.error().offset == r.offset);
    CHECK(j.error().message.find("camera JSON") == 0);
    CHECK(j.error().message.find("twice") != std::string::npos);
  }
  // The same name in different objects, and strings that look like names, are fine.
  CHECK(read_json(R"({"a": {"a": 1}, "b": [{"a": 2}, {"a": 3}], "c": "a", "d": ["a", "a"]})").has_value());
  // A name shown in the message is printable, and bounded.
  auto u = read_json("{\"\\u0001" + std::string(200, 'x') + "\": 1, \"\\u0001" + std::string(200, 'x') + "\": 2}");
  REQUIRE_FALSE(u.has_value());
  CHECK(u.error().message.size() < 200);
  for (char c : u.error().message) CHECK((static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) < 0x7F));
  CHECK_FALSE(gvla::text::first_duplicate_member(R"({"a": {"b": 1}, "b": 2})"));
  const auto d = gvla::text::first_duplicate_member(R"({"a": {"b": 1, "b": 2}})");
  REQUIRE(d);
  CHECK(d->first == 15u);
  CHECK(d->second == "b");
}
