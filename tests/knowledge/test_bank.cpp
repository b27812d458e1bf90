// SPDX-License-Identifier: Apache-2.0
#include "gvla/knowledge/bank.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <ostream>

#include <algorithm>
#include <atomic>
#include <random>
#include <set>
#include <thread>

namespace {

gvla::knowledge_item item(std::string task, std::string title = "t", std::string content = "c") {
  gvla::knowledge_item it;
  it.title = std::move(title);
  it.content = std::move(content);
  it.source_task = std::move(task);
  return it;
}

/// A fixed-vector embedder for exact tests: "e<i>" -> unit vector i, anything else -> a hash.
struct table_embedder {
  std::size_t dim{4};
  [[nodiscard]] std::size_t dimension() const { return dim; }
  [[nodiscard]] gvla::result<std::vector<float>> embed(std::string_view t) const {
    if (t == "fail") return gvla::make_error(gvla::knowledge_errc::io_error, "embedder down");
    if (t == "short") return std::vector<float>(dim - 1, 1.0f);
    std::vector<float> v(dim, 0.0f);
    if (t.size() == 2 && t[0] == 'e') v[static_cast<std::size_t>(t[1] - '0') % dim] = 1.0f;
    else v[0] = 1.0f, v[1] = 1.0f;
    return v;
  }
};
static_assert(gvla::embedder<table_embedder>);

}  // namespace

TEST_CASE("retrieve: exact top-k against a brute-force oracle") {
  constexpr std::size_t dim = 24, n = 500;
  gvla::knowledge_bank<> bank(gvla::bank_settings{}, gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = dim}));
  std::mt19937 rng{42};
  std::normal_distribution<float> g;
  std::vector<std::vector<float>> rows;
  for (std::size_t i = 0; i < n; ++i) {
    auto it = item("task " + std::to_string(i));
    it.embedding.resize(dim);
    for (auto& x : it.embedding) x = g(rng);
    rows.push_back(it.embedding);
    REQUIRE(bank.add(it).has_value());
  }
  for (int q = 0; q < 20; ++q) {
    std::vector<float> qv(dim);
    for (auto& x : qv) x = g(rng);
    auto hits = bank.retrieve_by_vector(qv, 7).value();
    // Oracle: cosine in double, sorted desc, index asc.
    std::vector<std::pair<double, std::size_t>> all;
    double qn = 0;
    for (float x : qv) qn += double(x) * x;
    for (std::size_t i = 0; i < n; ++i) {
      double d = 0, rn = 0;
      for (std::size_t k = 0; k < dim; ++k) d += double(rows[i][k]) * qv[k], rn += double(rows[i][k]) * rows[i][k];
      all.push_back({d / std::sqrt(rn * qn), i});
    }
    std::sort(all.begin(), all.end(), [](auto a, auto b) { return a.first > b.first || (a.first == b.first && a.second < b.second); });
    REQUIRE(hits.size() == 7);
    for (std::size_t r = 0; r < 7; ++r) {
      CHECK(hits[r].item.source_task == "task " + std::to_string(all[r].second));
      CHECK(hits[r].score == doctest::Approx(all[r].first).epsilon(1e-5));
      CHECK(hits[r].item.embedding.empty());
    }
  }
}

TEST_CASE("retrieve: ties in insertion order, k = 0, k > n, empty bank") {
  gvla::knowledge_bank<table_embedder> bank;
  CHECK(bank.retrieve("e1", 5).value().empty());
  CHECK(bank.retrieve("e1", 0).value().empty());
  for (const char* t : {"e2", "e1", "e1", "e3", "e1"}) REQUIRE(bank.add(item(t, std::string("title ") + t, std::to_string(bank.size()))).has_value());
  auto hits = bank.retrieve("e1", 2).value();
  REQUIRE(hits.size() == 2);
  CHECK(hits[0].item.content == "1");
  CHECK(hits[1].item.content == "2");
  CHECK(hits[0].score == 1.0f);
  hits = bank.retrieve("e1", 100).value();
  REQUIRE(hits.size() == 5);
  CHECK(hits[2].item.content == "4");
  CHECK(hits[3].item.content == "0");  // score 0 ties: insertion order
  CHECK(hits[4].item.content == "3");
  CHECK(bank.retrieve("e1", 0).value().empty());
}

TEST_CASE("errors: dimension mismatch, bad embedding, embedder failure, duplicate id, bad item") {
  gvla::knowledge_bank<table_embedder> bank;
  auto it = item("e1");
  it.embedding = {1, 2, 3};
  CHECK(bank.add(it).error().code == gvla::knowledge_errc::dimension_mismatch);
  std::vector<float> q3{1, 2, 3};
  CHECK(bank.retrieve_by_vector(q3, 1).error().code == gvla::knowledge_errc::dimension_mismatch);
  std::vector<float> qn{1, std::numeric_limits<float>::quiet_NaN(), 0, 0};
  CHECK(bank.retrieve_by_vector(qn, 1).error().code == gvla::knowledge_errc::bad_embedding);
  it.embedding = {1, 0, std::numeric_limits<float>::infinity(), 0};
  CHECK(bank.add(it).error().code == gvla::knowledge_errc::bad_embedding);
  CHECK(bank.add(item("fail")).error().code == gvla::knowledge_errc::io_error);
  CHECK(bank.add(item("short")).error().code == gvla::knowledge_errc::bad_embedding);
  CHECK(bank.retrieve("short", 1).error().code == gvla::knowledge_errc::bad_embedding);
  CHECK(bank.retrieve("fail", 1).error().code == gvla::knowledge_errc::io_error);
  CHECK(bank.add(item("e1", "")).error().code == gvla::knowledge_errc::bad_item);
  auto ok = bank.add(item("e1"));
  REQUIRE(ok.has_value());
  CHECK(ok->action == gvla::add_action::added);
  CHECK(ok->id == gvla::make_item_id(item("e1")));
  CHECK(bank.add(item("e1")).error().code == gvla::knowledge_errc::duplicate_id);
  CHECK(bank.size() == 1);
  // A batch is all or nothing; the error's index is the bad item.
  std::vector<gvla::knowledge_item> batch{item("e2"), item("e3", "")};
  auto br = bank.add_batch(batch);
  CHECK(br.error().code == gvla::knowledge_errc::bad_item);
  CHECK(br.error().index == 1u);
  CHECK(bank.size() == 1);
  std::vector<gvla::knowledge_item> dup{item("e2", "x"), item("e2", "x")};
  br = bank.add_batch(dup);
  CHECK(br.error().code == gvla::knowledge_errc::duplicate_id);
  CHECK(br.error().index == 1u);
  CHECK(bank.size() == 1);
}

TEST_CASE("what is embedded is configurable") {
  gvla::knowledge_bank<> by_task;
  gvla::knowledge_bank<> by_text(gvla::bank_settings{.embed = gvla::embed_field::item_text});
  auto a = item("stack the blocks", "drawer handle", "pull the drawer handle straight out");
  auto b = item("open the drawer", "block tower", "place each block centred on the one below");
  for (auto* bank : {&by_task, &by_text}) {
    REQUIRE(bank->add(a).has_value());
    REQUIRE(bank->add(b).has_value());
  }
  CHECK(by_task.retrieve("open the drawer", 1).value()[0].item.source_task == "open the drawer");
  CHECK(by_text.retrieve("pull the drawer handle", 1).value()[0].item.source_task == "stack the blocks");
}

TEST_CASE("near-duplicate rule: off by default, skip, merge") {
  auto a = item("e1", "A", "first");
  a.tags = {"x"};
  auto b = item("e1", "B", "second");
  b.tags = {"x", "y"};
  {
    gvla::knowledge_bank<table_embedder> bank;
    REQUIRE(bank.add(a).has_value());
    REQUIRE(bank.add(b).has_value());
    CHECK(bank.size() == 2);
  }
  {
    gvla::knowledge_bank<table_embedder> bank(gvla::bank_settings{.dedup = gvla::dedup_rule::skip, .dedup_threshold = 0.99f});
    const auto ra = bank.add(a).value();
    const auto rb = bank.add(b).value();
    CHECK(rb.action == gvla::add_action::skipped);
    CHECK(rb.id == ra.id);
    CHECK(bank.size() == 1);
    CHECK(bank.add(item("e2", "C", "other")).value().action == gvla::add_action::added);
  }
  {
    gvla::knowledge_bank<table_embedder> bank(gvla::bank_settings{.dedup = gvla::dedup_rule::merge, .dedup_threshold = 0.99f});
    const auto ra = bank.add(a).value();
    const auto rb = bank.add(b).value();
    CHECK(rb.action == gvla::add_action::merged);
    CHECK(rb.id == ra.id);
    REQUIRE(bank.size() == 1);
    const auto m = bank.find(ra.id).value();
    CHECK(m.content == "first\nsecond");
    CHECK(m.tags == std::vector<std::string>{"x", "y"});
    CHECK(m.revision == 1);
    // Within a batch too.
    std::vector<gvla::knowledge_item> batch{item("e2", "C", "c1"), item("e2", "D", "c2"), item("e1", "E", "third")};
    auto rs = bank.add_batch(batch).value();
    CHECK(rs[0].action == gvla::add_action::added);
    CHECK(rs[1].action == gvla::add_action::merged);
    CHECK(rs[1].id == rs[0].id);
    CHECK(rs[2].action == gvla::add_action::merged);
    CHECK(rs[2].id == ra.id);
    CHECK(bank.size() == 2);
    CHECK(bank.find(ra.id)->content == "first\nsecond\nthird");
    CHECK(bank.find(rs[0].id)->content == "c1\nc2");
  }
}

TEST_CASE("stats and items") {
  gvla::knowledge_bank<table_embedder> bank;
  auto f = item("e1", "F");
  f.source_outcome = gvla::outcome::failure;
  REQUIRE(bank.add(item("e0")).has_value());
  REQUIRE(bank.add(f).has_value());
  CHECK(bank.stats() == gvla::bank_stats{2, 1, 1, 4, false});
  CHECK(bank.items().size() == 2);
  CHECK(bank.items()[1].title == "F");
  CHECK_FALSE(bank.find("nope").has_value());
}

TEST_CASE("8 threads retrieving and adding concurrently lose no item") {
  gvla::knowledge_bank<> bank(gvla::bank_settings{}, gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = 64}));
  constexpr int threads = 8, per = 150;
  std::atomic<int> bad{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t)
    pool.emplace_back([&, t] {
      for (int i = 0; i < per; ++i) {
        if (!bank.add(item("task " + std::to_string(t) + " " + std::to_string(i))).has_value()) ++bad;
        auto hits = bank.retrieve("task " + std::to_string((t + 1) % threads), 5);
        if (!hits || hits->size() > 5) ++bad;
        else
          for (std::size_t k = 1; k < hits->size(); ++k)
            if ((*hits)[k - 1].score < (*hits)[k].score) ++bad;
      }
    });
  for (auto& th : pool) th.join();
  CHECK(bad.load() == 0);
  REQUIRE(bank.size() == threads * per);
  std::set<std::string> tasks;
  for (const auto& it : bank.items()) tasks.insert(it.source_task);
  CHECK(tasks.size() == threads * per);
  CHECK(bank.retrieve("task 3 77", 1).value()[0].item.source_task == "task 3 77");
}

TEST_CASE("bank_settings::validate: every field, and the bank's operations return the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::knowledge_errc::invalid_settings;
  CHECK(gvla::bank_settings{}.validate());
  gvla::bank_settings s;
  std::string field;
  SUBCASE("embed") {
    field = "bank_settings::embed";
    s.embed = static_cast<gvla::embed_field>(2);
  }
  SUBCASE("dedup") {
    field = "bank_settings::dedup";
    s.dedup = static_cast<gvla::dedup_rule>(3);
  }
  SUBCASE("dedup_threshold") {
    field = "bank_settings::dedup_threshold";
    s.dedup_threshold = std::numeric_limits<float>::quiet_NaN();
    check_setting_error(s.validate(), bad, field);
    s.dedup_threshold = 1.5f;
  }
  SUBCASE("limits.max_title_bytes") {
    field = "bank_settings::limits.max_title_bytes";
    s.limits.max_title_bytes = 0;
  }
  SUBCASE("limits.max_content_bytes") {
    field = "bank_settings::limits.max_content_bytes";
    s.limits.max_content_bytes = 0;
  }
  SUBCASE("limits.max_id_bytes") {
    field = "bank_settings::limits.max_id_bytes";
    s.limits.max_id_bytes = 15;
  }
  SUBCASE("limits: the other fields take any value") {
    s.limits.max_description_bytes = 0;
    s.limits.max_task_bytes = 0;
    s.limits.max_tags = 0;
    s.limits.max_tag_bytes = 0;
    CHECK(s.validate());
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    gvla::knowledge_bank<table_embedder> bank(s);  // constructing does not throw
    check_setting_error(bank.add(item("e1")), bad, field);
    check_setting_error(bank.add_batch({item("e1"), item("e2")}), bad, field);
    check_setting_error(bank.retrieve("e1", 3), bad, field);
    const std::vector<float> q{1, 0, 0, 0};
    check_setting_error(bank.retrieve_by_vector(q, 3), bad, field);
    CHECK(bank.size() == 0);
  }
}

TEST_CASE("knowledge_bank: an embedder of dimension 0 is an error of every operation, not an exception") {
  gvla::knowledge_bank<table_embedder> bank(gvla::bank_settings{}, table_embedder{0});
  gvla::test::check_setting_error(bank.add(item("e1")), gvla::knowledge_errc::invalid_settings, "dimension()");
  gvla::test::check_setting_error(bank.retrieve("e1", 1), gvla::knowledge_errc::invalid_settings, "dimension()");
}
