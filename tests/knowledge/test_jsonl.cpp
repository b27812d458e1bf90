// SPDX-License-Identifier: Apache-2.0
#include "gvla/knowledge/bank.hpp"
#include "gvla/knowledge/jsonl.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <ostream>

#include <cstdio>
#include <fstream>
#include <random>
#include <set>

#include <sys/stat.h>
#include <sstream>
#include <thread>
#include <cstring>

#include <csignal>
#include <map>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

namespace {

std::string tmp_path(const std::string& name) {
  std::string p = std::string(GVLA_TEST_BINARY_DIR) + "/knowledge_" + name + "_" + std::to_string(::getpid()) + ".jsonl";
  std::remove(p.c_str());
  return p;
}

std::string slurp(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

void spit(const std::string& p, const std::string& data) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f << data;
}

gvla::knowledge_item make(const std::string& id, std::size_t emb = 0) {
  gvla::knowledge_item it;
  it.id = id;
  it.title = "title " + id;
  it.description = "desc";
  it.content = "content of " + id;
  it.source_task = "task " + id;
  it.source_outcome = id.size() % 2 ? gvla::outcome::failure : gvla::outcome::success;
  it.tags = {"a", id};
  it.created_unix_ms = 1700000000000 + static_cast<std::int64_t>(id.size());
  for (std::size_t k = 0; k < emb; ++k) it.embedding.push_back(static_cast<float>((k * 7 + id.size()) % 13) / 13.0f - 0.4f);
  return it;
}

std::string line(const gvla::knowledge_item& it) { return gvla::item_to_json_line(it); }

}  // namespace

TEST_CASE("a line round-trips exactly, embedding bits included") {
  auto it = make("abc", 5);
  it.embedding[1] = 0.1f;
  it.embedding[2] = -1e-30f;
  it.revision = 3;
  const auto s = line(it);
  CHECK(s.back() == '\n');
  CHECK(s.find('\n') == s.size() - 1);
  CHECK(s.rfind("{\"content\":", 0) == 0);
  auto back = gvla::item_from_json_line(std::string_view(s).substr(0, s.size() - 1));
  REQUIRE(back.has_value());
  CHECK(*back == it);
  // Without the embedding.
  auto no = gvla::item_from_json_line(gvla::item_to_json_line(it, false));
  CHECK(no->embedding.empty());
}

TEST_CASE("bad lines: each gets its code") {
  using gvla::knowledge_errc;
  const auto code = [](std::string_view s) { return gvla::item_from_json_line(s).error().code; };
  CHECK(code("not json") == knowledge_errc::corrupt_line);
  CHECK(code("[1,2]") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"id":"a","title":"t","content":"c","outcome":"success"})") == knowledge_errc::corrupt_line);  // no v
  CHECK(code(R"({"v":2,"id":"a"})") == knowledge_errc::unsupported_version);
  CHECK(code(R"({"v":0,"id":"a","title":"t","content":"c","outcome":"success"})") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"v":1,"title":"t","content":"c","outcome":"success"})") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"v":1,"id":"a","title":"t","content":"c","outcome":"maybe"})") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"v":1,"id":"a","title":5,"content":"c","outcome":"success"})") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"v":1,"id":"a","title":"t","content":"","outcome":"success"})") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"v":1,"id":"a","title":"t","content":"c","outcome":"success","tags":[1]})") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"v":1,"id":"a","title":"t","content":"c","outcome":"success","rev":-1})") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"v":1,"id":"a","title":"t","content":"c","outcome":"success","embedding":["x"]})") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"v":1,"id":"a","title":"t","content":"c","outcome":"success","embedding":[1e300]})") == knowledge_errc::corrupt_line);
  CHECK(code(R"({"v":1,"id":"a","title":"t","content":"c","outcome":"success","x":[[[[[[1]]]]]]})") == knowledge_errc::corrupt_line);
  CHECK(code(std::string(100000, '[')) == knowledge_errc::corrupt_line);
  // created_unix_ms: an int64 of milliseconds since 1970, never wrapped.
  for (const char* t : {"18446744073709551615", "9223372036854775808", "1.5"})
    CHECK(code(std::string(R"({"v":1,"id":"a","title":"t","content":"c","outcome":"success","created_unix_ms":)") + t + "}") ==
          knowledge_errc::corrupt_line);
  const auto largest = gvla::item_from_json_line(
      R"({"v":1,"id":"a","title":"t","content":"c","outcome":"success","created_unix_ms":9223372036854775807})");
  REQUIRE(largest.has_value());
  CHECK(largest->created_unix_ms == INT64_MAX);
  const auto negative =
      gvla::item_from_json_line(R"({"v":1,"id":"a","title":"t","content":"c","outcome":"success","created_unix_ms":-5})");
  REQUIRE(negative.has_value());
  CHECK(negative->created_unix_ms == -5);  // as stored: what is written is read back
  // A field twice is a corrupt line (at the second name), not last-wins.
  const std::string twice = R"({"v":1,"id":"a","title":"t","description":"","content":"c","outcome":"success","description":"x"})";
  const auto dup = gvla::item_from_json_line(twice);
  REQUIRE_FALSE(dup.has_value());
  CHECK(dup.error().code == knowledge_errc::corrupt_line);
  CHECK(dup.error().offset == twice.rfind("\"description\""));
  CHECK(dup.error().message.find("description") != std::string::npos);
  gvla::jsonl_options small;
  small.max_line_bytes = 10;
  CHECK(gvla::item_from_json_line(line(make("a")), small).error().code == knowledge_errc::too_large);
}

TEST_CASE("parse_jsonl: torn tail, corrupt middle line, strict mode, newer version") {
  const std::string a = line(make("a")), b = line(make("bb")), c = line(make("ccc"));
  SUBCASE("torn tail is reported and skipped, the items before it kept") {
    const std::string text = a + b + c.substr(0, c.size() / 2);
    auto r = gvla::parse_jsonl(text).value();
    REQUIRE(r.items.size() == 2);
    CHECK(r.items[1] == make("bb"));
    CHECK(r.torn_tail);
    REQUIRE(r.issues.size() == 1);
    CHECK(r.issues[0].code == gvla::knowledge_errc::torn_line);
    CHECK(r.issues[0].index == 3u);
    CHECK(r.issues[0].offset == a.size() + b.size());
    CHECK(r.valid_bytes == a.size() + b.size());
    gvla::jsonl_options strict;
    strict.strict = true;
    CHECK(gvla::parse_jsonl(text, strict).value().items.size() == 2);  // a crash is not a corruption
  }
  SUBCASE("a whole, valid last line without its newline is read; a cut one is torn") {
    auto r = gvla::parse_jsonl(a + b.substr(0, b.size() - 1)).value();  // a file written by hand
    CHECK(r.items.size() == 2);
    CHECK_FALSE(r.torn_tail);
    CHECK(r.issues.empty());
    CHECK(r.valid_bytes == a.size() + b.size() - 1);
    auto cut = gvla::parse_jsonl(a + b.substr(0, b.size() - 2)).value();  // the closing brace missing
    CHECK(cut.items.size() == 1);
    CHECK(cut.torn_tail);
  }
  SUBCASE("corrupt middle line: reported with its line number, the rest loads") {
    const std::string text = a + "{\"v\":1,garbage\n" + "\n" + b + "\r\n" + c;
    auto r = gvla::parse_jsonl(text).value();
    CHECK(r.items.size() == 3);
    REQUIRE(r.issues.size() == 1);
    CHECK(r.issues[0].code == gvla::knowledge_errc::corrupt_line);
    CHECK(r.issues[0].index == 2u);
    CHECK(r.issues[0].offset == a.size());
    CHECK(r.issues[0].message.rfind("line 2: ", 0) == 0);
    CHECK_FALSE(r.torn_tail);
    gvla::jsonl_options strict;
    strict.strict = true;
    auto e = gvla::parse_jsonl(text, strict);
    REQUIRE_FALSE(e.has_value());
    CHECK(e.error().code == gvla::knowledge_errc::corrupt_line);
    CHECK(e.error().index == 2u);
  }
  SUBCASE("a newer format version is refused in every mode") {
    const std::string text = a + "{\"v\":7,\"id\":\"z\"}\n" + b;
    auto e = gvla::parse_jsonl(text);
    REQUIRE_FALSE(e.has_value());
    CHECK(e.error().code == gvla::knowledge_errc::unsupported_version);
    CHECK(e.error().index == 2u);
    CHECK(e.error().message.find("format version 7") != std::string::npos);
  }
  SUBCASE("revisions replace, repeats are reported") {
    auto a2 = make("a");
    a2.revision = 1;
    a2.content = "merged";
    auto r = gvla::parse_jsonl(a + b + line(a2) + a).value();
    REQUIRE(r.items.size() == 2);
    CHECK(r.items[0].content == "merged");
    REQUIRE(r.issues.size() == 1);
    CHECK(r.issues[0].code == gvla::knowledge_errc::duplicate_id);
    CHECK(r.issues[0].index == 4u);
  }
  CHECK(gvla::parse_jsonl("").value().items.empty());
  CHECK(gvla::load_jsonl("/nonexistent/dir/x.jsonl").error().code == gvla::knowledge_errc::io_error);
}

TEST_CASE("jsonl_file: an append never glues onto a torn line") {
  const auto p = tmp_path("torn");
  const std::string a = line(make("a")), b = line(make("bb"));
  spit(p, a + b.substr(0, 17));
  {
    auto f = gvla::jsonl_file::open(p).value();
    CHECK(slurp(p) == a);  // repaired on open
    spit(p, a + b.substr(0, 9));  // another writer crashes later
    const auto items = std::vector<gvla::knowledge_item>{make("ccc")};
    REQUIRE(f.append(items).has_value());
    CHECK(slurp(p) == a + line(make("ccc")));
    spit(p, "{no newline at all");
    REQUIRE(f.append(items).has_value());
    CHECK(slurp(p) == line(make("ccc")));
  }
  auto r = gvla::load_jsonl(p).value();
  CHECK(r.items.size() == 1);
  CHECK(r.issues.empty());
  std::remove(p.c_str());
  CHECK(gvla::jsonl_file::open("/nonexistent/dir/x.jsonl").error().code == gvla::knowledge_errc::io_error);
}

TEST_CASE("a whole last line without its newline is kept: the writer adds the newline, a reader changes nothing") {
  const auto p = tmp_path("no_newline");
  const std::string a = line(make("a")), b = line(make("bb"));
  const std::string hand = a + b.substr(0, b.size() - 1);  // as an editor may save it
  spit(p, hand);
  {
    gvla::knowledge_bank<> reader;
    const auto r = reader.read_file(p).value();  // search / stats: read only
    CHECK(r.items.size() == 2);
    CHECK(reader.size() == 2);
    CHECK(slurp(p) == hand);  // not repaired, not truncated
  }
  {
    auto f = gvla::jsonl_file::open(p).value();
    CHECK(f.repaired_bytes() == 0);
    CHECK(slurp(p) == a + b);  // the newline added, nothing dropped
    const auto items = std::vector<gvla::knowledge_item>{make("ccc")};
    REQUIRE(f.append(items).has_value());
    CHECK(slurp(p) == a + b + line(make("ccc")));
  }
  // A torn tail: the reader skips and reports it but leaves the file as it is.
  const std::string torn = a + b.substr(0, 9);
  spit(p, torn);
  {
    gvla::knowledge_bank<> reader;
    const auto r = reader.read_file(p).value();
    CHECK(r.items.size() == 1);
    CHECK(r.torn_tail);
    CHECK(slurp(p) == torn);
  }
  // More bytes without a newline than a line may hold: not a torn line of this store, so
  // the writer refuses the file and leaves it whole.
  gvla::jsonl_options small;
  small.max_line_bytes = 64;
  const std::string other = a + std::string(200, 'x');
  spit(p, other);
  CHECK(gvla::jsonl_file::open(p, small).error().code == gvla::knowledge_errc::corrupt_line);
  CHECK(slurp(p) == other);
  // A file above max_file_bytes is refused by the writer before anything is read or cut.
  gvla::jsonl_options tiny;
  tiny.max_file_bytes = 10;
  CHECK(gvla::jsonl_file::open(p, tiny).error().code == gvla::knowledge_errc::too_large);
  CHECK(slurp(p) == other);
  std::remove(p.c_str());
  gvla::knowledge_bank<> reader;
  CHECK(reader.read_file(p).error().code == gvla::knowledge_errc::io_error);  // not created
  CHECK_FALSE(std::ifstream(p).good());
  // Not a regular file (a FIFO nobody writes to, a directory, a device): io_error at once.
  const auto fifo = tmp_path("fifo");
  REQUIRE(::mkfifo(fifo.c_str(), 0600) == 0);
  CHECK(gvla::load_jsonl(fifo).error().code == gvla::knowledge_errc::io_error);
  CHECK(gvla::jsonl_file::open(fifo).error().code == gvla::knowledge_errc::io_error);
  std::remove(fifo.c_str());
  CHECK(gvla::load_jsonl("/dev/zero").error().code == gvla::knowledge_errc::io_error);
  CHECK(gvla::load_jsonl("/tmp").error().code == gvla::knowledge_errc::io_error);
}

TEST_CASE("bank persistence: reopen gives the same bank; options") {
  const auto p = tmp_path("bank");
  std::vector<gvla::scored_item> before;
  {
    gvla::knowledge_bank<> bank;
    auto rep = bank.open_file(p).value();
    CHECK(rep.items.empty());
    CHECK(bank.stats().persistent);
    for (int i = 0; i < 20; ++i) {
      gvla::knowledge_item it;
      it.title = "t" + std::to_string(i);
      it.content = "c";
      it.source_task = "move object " + std::to_string(i % 7) + " left";
      REQUIRE(bank.add(it).has_value());
    }
    std::vector<gvla::knowledge_item> batch(3);
    for (int i = 0; i < 3; ++i) batch[i] = gvla::knowledge_item{.title = "b" + std::to_string(i), .content = "c", .source_task = "batch"};
    REQUIRE(bank.add_batch(batch).has_value());
    before = bank.retrieve("move object 3 left", 6).value();
  }
  {
    gvla::knowledge_bank<> bank;
    auto rep = bank.open_file(p).value();
    CHECK(rep.items.size() == 23);
    CHECK(rep.issues.empty());
    CHECK(bank.size() == 23);
    CHECK(bank.retrieve("move object 3 left", 6).value() == before);
    CHECK_THROWS_AS((void)bank.open_file(p), std::invalid_argument);
  }
  {
    // A bank of another dimension refuses the stored embeddings.
    gvla::knowledge_bank<> other(gvla::bank_settings{}, gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = 8}));
    auto e = other.open_file(p);
    REQUIRE_FALSE(e.has_value());
    CHECK(e.error().code == gvla::knowledge_errc::dimension_mismatch);
    CHECK(e.error().index == 0u);
  }
  {
    // Without stored embeddings they are recomputed on load.
    const auto q = tmp_path("noemb");
    gvla::jsonl_options opt;
    opt.store_embeddings = false;
    {
      gvla::knowledge_bank<> bank;
      REQUIRE(bank.open_file(q, opt).has_value());
      REQUIRE(bank.add(gvla::knowledge_item{.title = "t", .content = "c", .source_task = "open the drawer"}).has_value());
    }
    CHECK(slurp(q).find("embedding") == std::string::npos);
    gvla::knowledge_bank<> bank;
    REQUIRE(bank.open_file(q, opt).has_value());
    CHECK(bank.retrieve("open the drawer", 1).value()[0].score == doctest::Approx(1.0f));
    std::remove(q.c_str());
  }
  {
    // Strict mode propagates a corrupt line; tolerant mode reports it.
    std::ofstream(p, std::ios::app) << "garbage\n";
    gvla::jsonl_options strict;
    strict.strict = true;
    gvla::knowledge_bank<> s;
    CHECK(s.open_file(p, strict).error().code == gvla::knowledge_errc::corrupt_line);
    gvla::knowledge_bank<> t;
    auto rep = t.open_file(p).value();
    CHECK(rep.issues.size() == 1);
    CHECK(t.size() == 23);
  }
  std::remove(p.c_str());
}

TEST_CASE("crash test: SIGKILL at random moments loses no reported item, duplicates or corrupts nothing") {
  const auto p = tmp_path("crash");
  constexpr int rounds = 40;
  constexpr std::size_t emb = 1500;  // ~25 kB lines, so a kill can land inside a write
  std::mt19937 rng{42};
  std::uniform_int_distribution<int> delay_us(1000, 50000);
  std::set<std::string> reported;
  int torn_seen = 0;
  for (int round = 0; round < rounds; ++round) {
    int fds[2];
    REQUIRE(::pipe(fds) == 0);
    const pid_t pid = ::fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
      ::close(fds[0]);
      auto f = gvla::jsonl_file::open(p);
      if (!f) ::_exit(3);
      for (int i = 0; i < 100000; ++i) {
        char id[32];
        std::snprintf(id, sizeof id, "r%03d-%05d", round, i);
        const std::vector<gvla::knowledge_item> one{make(id, emb)};
        if (!f->append(one)) ::_exit(4);
        char rec[16] = {};
        std::memcpy(rec, id, std::strlen(id));
        if (::write(fds[1], rec, sizeof rec) != static_cast<ssize_t>(sizeof rec)) ::_exit(5);
      }
      ::_exit(0);
    }
    ::close(fds[1]);
    char rec[16];
    // Wait for the child's first reported item (so every round writes), then kill at a random moment.
    if (::read(fds[0], rec, sizeof rec) == static_cast<ssize_t>(sizeof rec)) reported.insert(std::string(rec, strnlen(rec, 16)));
    ::usleep(static_cast<useconds_t>(delay_us(rng)));
    ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    CHECK((WIFSIGNALED(status) || (WIFEXITED(status) && WEXITSTATUS(status) == 0)));
    while (::read(fds[0], rec, sizeof rec) == static_cast<ssize_t>(sizeof rec)) reported.insert(std::string(rec, strnlen(rec, 16)));
    ::close(fds[0]);
    const auto text = slurp(p);
    if (!text.empty() && text.back() != '\n') ++torn_seen;
    if (round % 10 == 9) {  // and a deterministic torn line, as a crash mid-write leaves it
      std::ofstream(p, std::ios::app | std::ios::binary) << line(make("torn", emb)).substr(0, 5000);
      ++torn_seen;
    }
  }
  MESSAGE("items reported: " << reported.size() << ", torn tails seen: " << torn_seen);
  CHECK(reported.size() >= static_cast<std::size_t>(rounds));
  CHECK(torn_seen >= rounds / 10);
  auto r = gvla::load_jsonl(p).value();
  for (const auto& e : r.issues) CHECK(e.code == gvla::knowledge_errc::torn_line);  // only the very last line may be torn
  CHECK(r.issues.size() <= 1);
  std::set<std::string> ids;
  for (const auto& it : r.items) {
    CHECK(ids.insert(it.id).second);  // no duplicates
    CHECK(it == make(it.id, emb));    // no corruption
  }
  std::size_t missing = 0;
  for (const auto& id : reported) missing += ids.count(id) ? 0 : 1;
  CHECK(missing == 0);
  std::remove(p.c_str());
}

TEST_CASE("two processes appending to one file do not interleave lines") {
  const auto p = tmp_path("procs");
  constexpr int per = 150;
  constexpr std::size_t emb = 800;
  pid_t pids[2];
  for (int c = 0; c < 2; ++c) {
    pids[c] = ::fork();
    REQUIRE(pids[c] >= 0);
    if (pids[c] == 0) {
      gvla::jsonl_options opt;
      opt.sync = gvla::fsync_mode::none;
      auto f = gvla::jsonl_file::open(p, opt);
      if (!f) ::_exit(3);
      for (int i = 0; i < per; ++i) {
        const std::vector<gvla::knowledge_item> one{make("p" + std::to_string(c) + "-" + std::to_string(i), emb)};
        if (!f->append(one)) ::_exit(4);
      }
      ::_exit(0);
    }
  }
  for (pid_t pid : pids) {
    int status = 0;
    ::waitpid(pid, &status, 0);
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == 0);
  }
  auto r = gvla::load_jsonl(p).value();
  CHECK(r.issues.empty());
  CHECK(r.items.size() == 2 * per);
  for (const auto& it : r.items) CHECK(it == make(it.id, emb));
  std::remove(p.c_str());
}

TEST_CASE("threads adding to one persistent bank: every item on disk once") {
  const auto p = tmp_path("threads");
  {
    gvla::knowledge_bank<> bank(gvla::bank_settings{}, gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = 32}));
    gvla::jsonl_options opt;
    opt.sync = gvla::fsync_mode::none;
    REQUIRE(bank.open_file(p, opt).has_value());
    std::vector<std::thread> pool;
    for (int t = 0; t < 8; ++t)
      pool.emplace_back([&bank, t] {
        for (int i = 0; i < 50; ++i) {
          (void)bank.add(gvla::knowledge_item{.title = "t", .content = std::to_string(t * 1000 + i), .source_task = "task"});
          (void)bank.retrieve("task", 3);
        }
      });
    for (auto& th : pool) th.join();
    CHECK(bank.size() == 400);
  }
  auto r = gvla::load_jsonl(p).value();
  CHECK(r.issues.empty());
  CHECK(r.items.size() == 400);
  std::remove(p.c_str());
}

TEST_CASE("jsonl_options::validate: every field, and every reader / writer returns the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::knowledge_errc::invalid_settings;
  CHECK(gvla::jsonl_options{}.validate());
  gvla::jsonl_options o;
  std::string field;
  SUBCASE("sync") {
    field = "jsonl_options::sync";
    o.sync = static_cast<gvla::fsync_mode>(2);
  }
  SUBCASE("max_line_bytes") {
    field = "jsonl_options::max_line_bytes";
    o.max_line_bytes = 0;
  }
  SUBCASE("max_file_bytes") {
    field = "jsonl_options::max_file_bytes";
    o.max_file_bytes = 0;
  }
  SUBCASE("max_depth") {
    field = "jsonl_options::max_depth";
    o.max_depth = 1;
  }
  SUBCASE("limits") {
    field = "jsonl_options::limits.max_id_bytes";
    o.limits.max_id_bytes = 0;
  }
  SUBCASE("store_embeddings and strict: both values") {
    o.store_embeddings = false;
    o.strict = true;
    CHECK(o.validate());
  }
  if (!field.empty()) {
    check_setting_error(o.validate(), bad, field);
    const std::string p = tmp_path("bad_options");
    const std::string l = line(make("x1"));
    check_setting_error(gvla::item_from_json_line(l, o), bad, field);
    check_setting_error(gvla::parse_jsonl(l + "\n", o), bad, field);
    spit(p, l + "\n");
    check_setting_error(gvla::load_jsonl(p, o), bad, field);
    std::remove(p.c_str());
    check_setting_error(gvla::jsonl_file::open(p, o), bad, field);
    gvla::knowledge_bank<> bank;
    check_setting_error(bank.open_file(p, o), bad, field);
    CHECK_FALSE(std::ifstream(p).good());  // nothing was created
  }
}

TEST_CASE("a batch persists all or nothing: an unfinished batch is dropped on load and by the next writer") {
  const auto p = tmp_path("batch_torn");
  {
    auto f = gvla::jsonl_file::open(p).value();
    const std::vector<gvla::knowledge_item> one{make("solo")};
    REQUIRE(f.append(one));
    const std::vector<gvla::knowledge_item> three{make("b0"), make("b1"), make("b2")};
    REQUIRE(f.append(three));
  }
  const std::string full = slurp(p);
  CHECK(full.find("\"batch\":[2,3]}\n") != std::string::npos);
  auto all = gvla::load_jsonl(p).value();
  CHECK(all.items.size() == 4);
  CHECK(all.issues.empty());
  // A crash after the first two complete lines of the batch (as a kill mid-write leaves it).
  const auto cut = full.find("\"batch\":[1,3]}\n") + std::strlen("\"batch\":[1,3]}\n");
  for (const std::size_t keep : {cut, cut + 100}) {  // two complete batch lines; or those plus a torn third
    CAPTURE(keep);
    spit(p, full.substr(0, keep));
    auto r = gvla::load_jsonl(p).value();
    REQUIRE(r.items.size() == 1);
    CHECK(r.items[0].id == "solo");
    CHECK(r.torn_tail);
    CHECK(r.valid_bytes == full.find('\n') + 1);  // just after the "solo" line
    // The bank's open repairs the tail and says so in its report (stats shows torn_tail).
    gvla::knowledge_bank<> bank(gvla::bank_settings{}, gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = 16}));
    auto rep = bank.open_file(p);
    REQUIRE(rep);
    CHECK(rep->torn_tail);
    REQUIRE_FALSE(rep->issues.empty());
    CHECK(rep->issues.front().code == gvla::knowledge_errc::torn_line);
    CHECK(bank.size() == 1);
    CHECK(slurp(p) == full.substr(0, r.valid_bytes));  // the partial batch is gone from the file
  }
  // A clean open repairs nothing and reports no torn tail.
  gvla::knowledge_bank<> bank(gvla::bank_settings{}, gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = 16}));
  auto rep = bank.open_file(p);
  REQUIRE(rep);
  CHECK_FALSE(rep->torn_tail);
  std::remove(p.c_str());
}

TEST_CASE("crash test: SIGKILL during batch adds leaves only whole batches") {
  const auto p = tmp_path("batch_crash");
  constexpr int rounds = 20;
  constexpr std::size_t emb = 1500;  // ~25 kB lines: a 3-line batch is ~75 kB, so a kill can land inside the write
  std::mt19937 rng{7};
  std::uniform_int_distribution<int> delay_us(1000, 30000);
  std::set<std::string> reported;
  for (int round = 0; round < rounds; ++round) {
    int fds[2];
    REQUIRE(::pipe(fds) == 0);
    const pid_t pid = ::fork();
    REQUIRE(pid >= 0);
    if (pid == 0) {
      ::close(fds[0]);
      gvla::jsonl_options opt;
      opt.sync = gvla::fsync_mode::none;
      auto f = gvla::jsonl_file::open(p, opt);
      if (!f) ::_exit(3);
      for (int i = 0; i < 100000; ++i) {
        std::vector<gvla::knowledge_item> batch;
        for (int k = 0; k < 3; ++k) {
          char id[48];
          std::snprintf(id, sizeof id, "r%02d-%05d-%d", round, i, k);
          batch.push_back(make(id, emb));
        }
        if (!f->append(batch)) ::_exit(4);
        char rec[16] = {};
        std::memcpy(rec, batch[0].id.data(), std::min<std::size_t>(batch[0].id.size(), 15));
        if (::write(fds[1], rec, sizeof rec) != static_cast<ssize_t>(sizeof rec)) ::_exit(5);
      }
      ::_exit(0);
    }
    ::close(fds[1]);
    char rec[16];
    if (::read(fds[0], rec, sizeof rec) == static_cast<ssize_t>(sizeof rec)) reported.insert(std::string(rec, strnlen(rec, 16)));
    ::usleep(static_cast<useconds_t>(delay_us(rng)));
    ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    while (::read(fds[0], rec, sizeof rec) == static_cast<ssize_t>(sizeof rec)) reported.insert(std::string(rec, strnlen(rec, 16)));
    ::close(fds[0]);
  }
  auto r = gvla::load_jsonl(p).value();
  std::map<std::string, int> per_batch;
  for (const auto& it : r.items) ++per_batch[it.id.substr(0, it.id.size() - 2)];
  std::size_t whole = 0;
  for (const auto& batch : per_batch) {  // no structured binding: clang 14 cannot capture one (CAPTURE)
    const std::string& b = batch.first;
    const int n = batch.second;
    CAPTURE(b);
    CHECK(n == 3);  // never a part of a batch
    whole += n == 3;
  }
  for (const auto& id : reported) CHECK(per_batch.count(id.substr(0, id.size() - 2)) == 1);  // acknowledged batches all there
  MESSAGE("whole batches on disk: " << whole << ", acknowledged: " << reported.size());
  std::remove(p.c_str());
}

namespace {
int failing_fsync(int) {
  errno = EIO;
  return -1;
}
}  // namespace

TEST_CASE("injected faults: a failing fsync or a full disk takes the lines back out, so a retry succeeds") {
  const auto p = tmp_path("faults");
  {
    auto f = gvla::jsonl_file::open(p).value();
    const std::vector<gvla::knowledge_item> one{make("first")};
    REQUIRE(f.append(one));
  }
  const std::string before = slurp(p);
  {
    gvla::jsonl_options bad;
    bad.fsync_fn = failing_fsync;
    gvla::knowledge_bank<> bank(gvla::bank_settings{}, gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = 16}));
    REQUIRE(bank.open_file(p, bad));
    auto r = bank.add(make("x"));
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == gvla::knowledge_errc::io_error);
    CHECK(r.error().message.find("removed again") != std::string::npos);
    CHECK(bank.size() == 1);
    CHECK(slurp(p) == before);  // no phantom line
  }
  {
    gvla::knowledge_bank<> bank(gvla::bank_settings{}, gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = 16}));
    REQUIRE(bank.open_file(p));
    CHECK(bank.add(make("x")).has_value());  // the retry is not a duplicate_id
    CHECK(bank.size() == 2);
  }
  // A file-size limit (RLIMIT_FSIZE) makes the write fail part-way: nothing of the batch stays.
  const std::string two = slurp(p);
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    std::signal(SIGXFSZ, SIG_IGN);
    rlimit lim{};
    lim.rlim_cur = lim.rlim_max = two.size() + 30000;  // room for one 25 kB line of the three
    if (::setrlimit(RLIMIT_FSIZE, &lim) != 0) ::_exit(10);
    auto f = gvla::jsonl_file::open(p);
    if (!f) ::_exit(11);
    const std::vector<gvla::knowledge_item> batch{make("big0", 1500), make("big1", 1500), make("big2", 1500)};
    auto r = f->append(batch);
    ::_exit(r.has_value() ? 12 : (r.error().code == gvla::knowledge_errc::io_error ? 0 : 13));
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
  CHECK(slurp(p) == two);
  CHECK(gvla::load_jsonl(p).value().items.size() == 2);
  std::remove(p.c_str());
}
