// SPDX-License-Identifier: Apache-2.0
#include "gvla/llm/concepts.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <limits>

TEST_CASE("completion_options::validate: every field") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::backend_errc::invalid_settings;
  CHECK(gvla::completion_options{}.validate());
  gvla::completion_options o;
  o.temperature = 0.0;
  o.max_tokens = 1;
  o.stop = {"</ans>"};
  o.seed = 0;
  o.constraint = {gvla::output_constraint::kind::gbnf, "root ::= \"a\""};
  CHECK(o.validate());
  SUBCASE("temperature") {
    for (double t : {-0.1, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
      o.temperature = t;
      check_setting_error(o.validate(), bad, "completion_options::temperature");
    }
  }
  SUBCASE("max_tokens") {
    o.max_tokens = 0;
    check_setting_error(o.validate(), bad, "completion_options::max_tokens");
    o.max_tokens = -5;
    check_setting_error(o.validate(), bad, "completion_options::max_tokens");
  }
  SUBCASE("stop") {
    o.stop = {"</ans>", ""};
    check_setting_error(o.validate(), bad, "completion_options::stop[1]");
  }
  SUBCASE("seed: any value") {
    o.seed = std::numeric_limits<std::uint64_t>::max();
    CHECK(o.validate());
  }
  SUBCASE("constraint.text") {
    o.constraint.text.clear();
    check_setting_error(o.validate(), bad, "completion_options::constraint.text");
    o.constraint.type = gvla::output_constraint::kind::json_schema;
    check_setting_error(o.validate(), bad, "completion_options::constraint.text");
    o.constraint.type = gvla::output_constraint::kind::none;  // no constraint needs no text
    CHECK(o.validate());
  }
  SUBCASE("constraint.type") {
    o.constraint.type = static_cast<gvla::output_constraint::kind>(9);
    check_setting_error(o.validate(), bad, "completion_options::constraint.type");
  }
}
