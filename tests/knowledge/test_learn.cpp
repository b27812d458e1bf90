// SPDX-License-Identifier: Apache-2.0
#include "gvla/knowledge/learn.hpp"

#include "gvla/backends/scripted_llm.hpp"
#include "gvla/knowledge/bank.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <ostream>

namespace {

const gvla::episode_summary ep{"put the cube in the bowl", "cube (0.2,0.3,0.1); bowl (0.6,0.5,0.1)",
                       "(0.2,0.3,0.2) (0.2,0.3,0.1) Close Gripper (0.6,0.5,0.2) Open Gripper", {"tabletop"}};

const char* items2 =
    "# Memory Item 1\n## Title Lift before moving\n## Description Raise the object first.\n## Content Lift 10 cm before moving sideways.\n"
    "# Memory Item 2\n## Title Release above the bowl\n## Description Open over the target.\n## Content Open the gripper above the bowl centre.\n";

}  // namespace

TEST_CASE("learn: judge -> extract -> consolidate, returns what it added") {
  gvla::scripted_llm llm;
  llm.then_text("Thoughts: The cube was grasped and released above the bowl.\nStatus: success").then_text(items2);
  gvla::knowledge_bank<> bank;
  gvla::learn_options opt;
  opt.created_unix_ms = 1700000000000;
  opt.tags = {"run-1"};
  auto rep = gvla::learn(ep, llm, bank, opt).value();
  CHECK(rep.verdict.status == gvla::outcome::success);
  REQUIRE(rep.items.size() == 2);
  REQUIRE(rep.added.size() == 2);
  CHECK(rep.added[0].action == gvla::add_action::added);
  CHECK(rep.items[0].title == "Lift before moving");
  CHECK(rep.items[0].source_task == ep.task);
  CHECK(rep.items[0].source_outcome == gvla::outcome::success);
  CHECK(rep.items[0].tags == std::vector<std::string>{"tabletop", "run-1"});
  CHECK(rep.items[0].created_unix_ms == 1700000000000);
  CHECK(rep.items[0].id == gvla::make_item_id(rep.items[0]));
  CHECK(bank.size() == 2);
  // The judge saw the episode; the extractor saw the verdict.
  const auto reqs = llm.requests();
  REQUIRE(reqs.size() == 2);
  CHECK(reqs[0].messages[1].content.find("Close Gripper") != std::string::npos);
  CHECK(reqs[1].messages[0].content.find("SUCCEEDED") != std::string::npos);
  // Retrieval for a similar task returns them, and the planner's block reads them.
  auto hits = bank.retrieve("put the ball in the bowl", 5).value();
  REQUIRE(hits.size() == 2);
  CHECK(gvla::render_knowledge(hits).find("## Knowledge 1: Lift before moving (from a successful task") != std::string::npos);
}

TEST_CASE("learn: a failure yields pitfalls; the null retriever discards") {
  gvla::scripted_llm llm;
  llm.then_text("{\"thoughts\": \"gripper never closed\", \"status\": \"failure\"}")
      .then_text("# Memory Item 1\n## Title Close first\n## Description Close before lifting.\n## Content Always close.\n"
                 "# Memory Item 1\n## Title Close first\n## Description Close before lifting.\n## Content Always close.\n");
  gvla::no_knowledge none;
  auto rep = gvla::learn(ep, llm, none, gvla::learn_options{.created_unix_ms = 5}).value();
  CHECK(rep.verdict.status == gvla::outcome::failure);
  REQUIRE(rep.items.size() == 1);  // the repeated item is kept once
  CHECK(rep.items[0].source_outcome == gvla::outcome::failure);
  CHECK(rep.added[0].action == gvla::add_action::discarded);
  CHECK(llm.requests()[1].messages[0].content.find("FAILED") != std::string::npos);
}

TEST_CASE("learn: an unparseable judge adds nothing and says why") {
  gvla::scripted_llm llm;
  llm.then_text("I think it went fine overall.", gvla::finish_reason::length).then_text(items2);
  gvla::knowledge_bank<> bank;
  auto r = gvla::learn(ep, llm, bank);
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().code == gvla::knowledge_errc::judge_unparseable);
  CHECK(r.error().message.find("missing field") != std::string::npos);
  CHECK(r.error().message.find("token limit") != std::string::npos);
  CHECK(r.error().offset == 0u);
  CHECK(bank.size() == 0);
  CHECK(llm.calls() == 1);  // no extraction after a failed judge
}

TEST_CASE("learn: extraction and backend failures add nothing") {
  gvla::knowledge_bank<> bank;
  {
    gvla::scripted_llm llm;
    llm.then_text("Thoughts: ok\nStatus: success").then_text("Just lift it.");
    auto r = gvla::learn(ep, llm, bank);
    CHECK(r.error().code == gvla::knowledge_errc::extraction_unparseable);
  }
  {
    gvla::scripted_llm llm;
    llm.then_error(gvla::backend_errc::timeout, "slow");
    CHECK(gvla::learn(ep, llm, bank).error().code == gvla::backend_errc::timeout);
  }
  {
    gvla::scripted_llm llm;
    llm.then_text("Thoughts: ok\nStatus: success").then_error(gvla::backend_errc::unavailable);
    CHECK(gvla::learn(ep, llm, bank).error().code == gvla::backend_errc::unavailable);
  }
  {
    // A bank error names the item.
    gvla::scripted_llm llm;
    llm.then_text("Thoughts: ok\nStatus: success").then_text(items2);
    gvla::learn_options opt;
    opt.created_unix_ms = 1;
    REQUIRE(gvla::learn(ep, llm, bank, opt).has_value());
    gvla::scripted_llm again;
    again.then_text("Thoughts: ok\nStatus: success").then_text(items2);
    auto r = gvla::learn(ep, again, bank, opt);
    CHECK(r.error().code == gvla::knowledge_errc::duplicate_id);
    CHECK(r.error().index == 0u);
  }
  CHECK(bank.size() == 2);
}

TEST_CASE("learn_options::validate: every field, and learn() returns the error before any call") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::knowledge_errc::invalid_settings;
  CHECK(gvla::learn_options{}.validate());
  gvla::learn_options o;
  std::string field;
  SUBCASE("max_items") {
    field = "learn_options::max_items";
    o.max_items = 0;
  }
  SUBCASE("judge_options") {
    field = "learn_options::judge_options: completion_options::temperature";
    o.judge_options.temperature = -1.0;
  }
  SUBCASE("extract_options") {
    field = "learn_options::extract_options: completion_options::max_tokens";
    o.extract_options.max_tokens = 0;
  }
  SUBCASE("created_unix_ms") {
    field = "learn_options::created_unix_ms";
    o.created_unix_ms = -1;
  }
  SUBCASE("tags") {
    field = "learn_options::tags[1]";
    o.tags = {"run-1", ""};
  }
  SUBCASE("limits") {
    field = "learn_options::limits.max_depth";
    o.limits.max_depth = 0;
  }
  check_setting_error(o.validate(), bad, field);
  gvla::scripted_llm llm;
  llm.then_text("Thoughts: fine.\nStatus: success").then_text(items2);
  gvla::knowledge_bank<> bank;
  check_setting_error(gvla::learn(ep, llm, bank, o), bad, field);
  CHECK(llm.remaining() == 2);
  CHECK(bank.size() == 0);
}
