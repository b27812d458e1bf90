// SPDX-License-Identifier: Apache-2.0
#include "gvla/core/stage.hpp"

#include <doctest/doctest.h>

#include <string>
#include <vector>

using namespace gvla;

TEST_CASE("stage_result: a failure keeps the report and names the step") {
  stage_result<std::vector<int>> r;
  CHECK(r.ok());
  CHECK(static_cast<bool>(r));
  r.report = {1, 2, 3};
  r.fail("select", make_error(core_errc::empty_input, "nothing left"));
  CHECK_FALSE(r.ok());
  REQUIRE(r.failure.has_value());
  CHECK(r.failure->step == "select");
  CHECK(r.failure->error.code == core_errc::empty_input);
  CHECK(r.failure->what().rfind("select: gvla.core:", 0) == 0);
  CHECK(r.failure->what().find("nothing left") != std::string::npos);
  CHECK(r.report == std::vector<int>{1, 2, 3});
}
