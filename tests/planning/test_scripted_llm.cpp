// SPDX-License-Identifier: Apache-2.0
#include "gvla/backends/scripted_llm.hpp"

#include <doctest/doctest.h>

#include <thread>

TEST_CASE("scripted_llm answers in order, records requests, and reports exhaustion") {
  gvla::scripted_llm llm;
  llm.then_text("first").then_error(gvla::backend_errc::timeout, "slow").then_text("cut", gvla::finish_reason::length, "why");
  const std::vector<gvla::chat_message> msgs{{gvla::chat_role::system, "sys"}, {gvla::chat_role::user, "hi"}};
  gvla::completion_options opt;
  opt.temperature = 0.25;
  opt.seed = 7;
  CHECK(llm.remaining() == 3);
  auto a = llm.complete(msgs, opt);
  REQUIRE(a);
  CHECK(a->text == "first");
  CHECK(a->finish == gvla::finish_reason::stop);
  auto b = llm.complete(msgs, {});
  REQUIRE_FALSE(b);
  CHECK(b.error().code == gvla::backend_errc::timeout);
  CHECK(b.error().message == "slow");
  auto c = llm.complete(msgs, {});
  REQUIRE(c);
  CHECK(c->text == "cut");
  CHECK(c->reasoning == "why");
  CHECK(c->finish == gvla::finish_reason::length);
  auto d = llm.complete(msgs, {});
  REQUIRE_FALSE(d);
  CHECK(d.error().code == gvla::backend_errc::internal);
  CHECK(llm.calls() == 4);
  CHECK(llm.remaining() == 0);
  const auto reqs = llm.requests();
  REQUIRE(reqs.size() == 4);
  CHECK(reqs[0].messages == msgs);
  CHECK(reqs[0].options == opt);
  CHECK(reqs[1].options == gvla::completion_options{});
  llm.rewind();
  CHECK(llm.calls() == 0);
  CHECK(llm.remaining() == 3);
  CHECK(llm.complete(msgs, {})->text == "first");
  const gvla::scripted_llm copy = llm;
  CHECK(copy.calls() == 1);
  CHECK(copy.remaining() == 2);
  llm.clear();
  CHECK(llm.remaining() == 0);
}

TEST_CASE("scripted_llm hands out each answer exactly once under concurrent calls") {
  gvla::scripted_llm llm;
  for (int i = 0; i < 64; ++i) llm.then_text(std::to_string(i));
  std::vector<int> seen(64, 0);
  std::mutex m;
  std::vector<std::thread> ts;
  for (int t = 0; t < 4; ++t)
    ts.emplace_back([&] {
      for (int i = 0; i < 16; ++i) {
        auto c = llm.complete({}, {});
        REQUIRE(c);
        std::scoped_lock lock(m);
        ++seen[static_cast<std::size_t>(std::stoi(c->text))];
      }
    });
  for (auto& t : ts) t.join();
  for (int v : seen) CHECK(v == 1);
  CHECK(llm.remaining() == 0);
}
