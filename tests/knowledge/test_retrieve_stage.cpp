// SPDX-License-Identifier: Apache-2.0
#include "gvla/knowledge/retrieve_stage.hpp"

#include "gvla/knowledge/bank.hpp"

#include <doctest/doctest.h>

#include "test_util.hpp"

#include <string>

namespace {

struct counting_retriever {
  mutable int calls{0};
  [[nodiscard]] gvla::result<std::vector<gvla::scored_item>> retrieve(std::string_view, std::size_t) const {
    ++calls;
    return gvla::make_error(gvla::knowledge_errc::dimension_mismatch, "index broken");
  }
  [[nodiscard]] gvla::result<gvla::add_report> add(gvla::knowledge_item) {
    return gvla::make_error(gvla::knowledge_errc::dimension_mismatch, "index broken");
  }
};

}  // namespace

TEST_CASE("retrieve_stage: items best first and their prompt block") {
  gvla::knowledge_bank<> bank;
  REQUIRE(bank.add({.title = "Approach cups from above", .content = "Grasp the rim from above.", .source_task = "pick the cup"}));
  REQUIRE(bank.add({.title = "Open the drawer slowly", .content = "Pull along the rail.", .source_task = "open the drawer"}));
  const auto r = gvla::retrieve_stage(bank, "pick up the cup", {.k = 2});
  REQUIRE(r.ok());
  REQUIRE(r.report.items.size() == 2);
  CHECK(r.report.items[0].score >= r.report.items[1].score);
  CHECK(r.report.block == gvla::render_knowledge(r.report.items));
  CHECK(r.report.block.find("Approach cups from above") != std::string::npos);
  CHECK(r.report.block.find("Open the drawer slowly") != std::string::npos);
}

TEST_CASE("retrieve_stage: k = 0 does not call the retriever; its error names the step") {
  counting_retriever c;
  const auto none = gvla::retrieve_stage(c, "q", {.k = 0});
  CHECK(none.ok());
  CHECK(c.calls == 0);
  CHECK(none.report.block.empty());
  const auto bad = gvla::retrieve_stage(c, "q", {.k = 2});
  REQUIRE_FALSE(bad.ok());
  CHECK(bad.failure->step == "retrieve");
  CHECK(bad.failure->error.code == gvla::knowledge_errc::dimension_mismatch);
  CHECK(gvla::retrieve_stage(gvla::no_knowledge{}, "q").report.items.empty());
}

TEST_CASE("retrieve_settings::validate: k at most 4096, the render options' own check") {
  CHECK(gvla::retrieve_settings{}.validate().has_value());
  CHECK(gvla::retrieve_settings{.k = 4096, .render = {}}.validate().has_value());
  gvla::test::check_setting_error(gvla::retrieve_settings{.k = 4097, .render = {}}.validate(), gvla::knowledge_errc::invalid_settings,
                      "retrieve_settings::k");
  gvla::retrieve_settings bad_header;
  bad_header.render.header = "\xc3";
  gvla::test::check_setting_error(bad_header.validate(), gvla::knowledge_errc::invalid_settings,
                      "retrieve_settings::render: render_options::header");
}
