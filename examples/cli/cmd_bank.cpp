// SPDX-License-Identifier: Apache-2.0
// gvla bank add|search|import|stats --bank FILE: the knowledge bank from scripts.
#include "cli.hpp"

#include "gvla/knowledge/bank.hpp"
#include "gvla/text/json_reader.hpp"

#include <algorithm>
#include <chrono>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>

namespace {

using gvla::cli::args;
using nlohmann::json;

json issue_json(const gvla::error& e) {
  json j{{"code", e.code.message()}, {"message", e.message}};
  if (e.index) j["line"] = *e.index;
  if (e.offset) j["offset"] = *e.offset;
  return j;
}

json item_json(const gvla::knowledge_item& it) {
  return json{{"id", it.id},           {"title", it.title},
              {"description", it.description}, {"content", it.content},
              {"outcome", std::string(gvla::to_string(it.source_outcome))},
              {"task", it.source_task}, {"tags", it.tags},
              {"created_unix_ms", it.created_unix_ms}, {"rev", it.revision}};
}

gvla::result<gvla::knowledge_item> item_from(const json& j, std::size_t index) {
  auto bad = [index](std::string m) { return gvla::make_error(gvla::knowledge_errc::bad_item, std::move(m), std::nullopt, index); };
  if (!j.is_object()) return bad("an item must be a JSON object");
  // Every key is one of these (a misspelt field is refused, never dropped); "source_task" is
  // the library's and the Python API's name of the bank file's "task". "rev" and "score",
  // which `bank search` writes, are read and ignored, so a hit can be added to another bank.
  if (auto k = gvla::text::first_unknown_key(j, {"id", "title", "description", "content", "task", "source_task",
                                                 "outcome", "tags", "created_unix_ms", "rev", "score"}))
    return bad("unknown key " + gvla::cli::quoted_arg(*k) +
               " (the keys: id, title, description, content, task, source_task, outcome, tags, created_unix_ms)");
  gvla::knowledge_item it;
  for (const char* k : {"id", "title", "description", "content", "task", "source_task", "outcome"})
    if (j.contains(k) && !j[k].is_string()) return bad(std::string("\"") + k + "\" must be a string");
  if (j.contains("task") && j.contains("source_task") && j["task"] != j["source_task"])
    return bad("\"task\" and \"source_task\" name the same field and differ: give one");
  it.id = j.value("id", "");
  it.title = j.value("title", "");
  it.description = j.value("description", "");
  it.content = j.value("content", "");
  it.source_task = j.value("task", j.value("source_task", ""));
  const std::string oc = j.value("outcome", "success");
  if (oc == "success") it.source_outcome = gvla::outcome::success;
  else if (oc == "failure") it.source_outcome = gvla::outcome::failure;
  else return bad("\"outcome\" must be \"success\" or \"failure\"");
  if (j.contains("tags")) {
    if (!j["tags"].is_array()) return bad("\"tags\" must be an array of strings");
    for (const auto& t : j["tags"]) {
      if (!t.is_string()) return bad("\"tags\" must be an array of strings");
      it.tags.push_back(t.get<std::string>());
    }
  }
  if (j.contains("created_unix_ms")) {
    const auto& t = j["created_unix_ms"];  // milliseconds since 1970: not before it, not past int64
    if (!t.is_number_integer() || (t.is_number_unsigned() && t.get<std::uint64_t>() > static_cast<std::uint64_t>(INT64_MAX)) ||
        (!t.is_number_unsigned() && t.get<std::int64_t>() < 0))
      return bad("\"created_unix_ms\" must be an integer in [0, 2^63)");
    it.created_unix_ms = j["created_unix_ms"].get<std::int64_t>();
  } else {
    it.created_unix_ms = std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
  }
  return it;
}

int run_bank(const args& a, std::ostream& out, std::ostream& err) {
  if (a.positional().size() != 1) return gvla::cli::usage_error(err, "expected one action: add, search, import or stats");
  const std::string action = a.positional()[0];
  const auto file = a.get("bank");
  if (!file) return gvla::cli::usage_error(err, "--bank FILE is required");
  bool bad = false;
  const auto dim = a.number<long>("dim", bad).value_or(384);
  const auto k = a.number<long>("k", bad).value_or(5);
  const auto threshold = a.number<double>("threshold", bad).value_or(0.95);
  if (bad) return gvla::cli::usage_error(err, "--dim and --k take integers, --threshold a number" + a.number_problem());
  if (dim < 1 || dim > 8192) return gvla::cli::usage_error(err, "--dim must be in [1, 8192]");
  if (k < 0 || k > 100000) return gvla::cli::usage_error(err, "--k must be in [0, 100000]");
  gvla::bank_settings s;
  const std::string embed = a.get_or("embed", "task");
  if (embed == "task") s.embed = gvla::embed_field::source_task;
  else if (embed == "text") s.embed = gvla::embed_field::item_text;
  else return gvla::cli::usage_error(err, "--embed must be task or text");
  const std::string dedup = a.get_or("dedup", "off");
  if (dedup == "off") s.dedup = gvla::dedup_rule::off;
  else if (dedup == "skip") s.dedup = gvla::dedup_rule::skip;
  else if (dedup == "merge") s.dedup = gvla::dedup_rule::merge;
  else return gvla::cli::usage_error(err, "--dedup must be off, skip or merge");
  s.dedup_threshold = static_cast<float>(threshold);
  if (action != "add" && action != "search" && action != "import" && action != "stats")
    return gvla::cli::usage_error(err, "unknown action '" + action + "' (add, search, import, stats)");

  gvla::jsonl_options jo;
  jo.strict = a.has("strict");
  gvla::knowledge_bank<> bank(s, gvla::hashing_embedder(gvla::hashing_embedder_settings{.dimension = static_cast<std::size_t>(dim)}));
  // search and stats only read: the file is not opened for writing, so it is never created,
  // repaired or changed by them (a FIFO is read, not opened for appending).
  const bool read_only = action == "search" || action == "stats";
  auto loaded = read_only ? bank.read_file(*file, jo) : bank.open_file(*file, jo);
  if (!loaded) return gvla::cli::fail(err, loaded.error());
  json issues = json::array();
  for (const auto& e : loaded->issues) issues.push_back(issue_json(e));

  if (action == "stats") {
    const auto st = bank.stats();
    out << json{{"bank", *file}, {"items", st.items}, {"successes", st.successes}, {"failures", st.failures},
                {"dimension", st.dimension}, {"lines", loaded->lines}, {"torn_tail", loaded->torn_tail}, {"issues", issues}}
               .dump(2, ' ', false, gvla::cli::replace_invalid)
        << "\n";
    return 0;
  }
  if (action == "search") {
    const auto q = a.get("query");
    if (!q) return gvla::cli::usage_error(err, "search needs --query TEXT");
    auto hits = bank.retrieve(*q, static_cast<std::size_t>(k));
    if (!hits) return gvla::cli::fail(err, hits.error());
    json h = json::array();
    for (const auto& x : *hits) {
      json j = item_json(x.item);
      j["score"] = x.score;
      h.push_back(std::move(j));
    }
    json o{{"query", *q}, {"k", k}, {"hits", h}, {"issues", issues}};
    if (a.has("render")) o["prompt_block"] = gvla::render_knowledge(*hits);
    out << o.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
    return 0;
  }
  if (action == "add") {
    std::string text;
    if (auto item = a.get("item")) {
      text = *item;
    } else {
      auto in = gvla::cli::read_input("");
      if (!in) return gvla::cli::fail(err, in.error());
      text = std::move(*in);
    }
    auto parsed = gvla::text::read_json(text, {}, "the item");
    if (!parsed) {
      gvla::error e = std::move(parsed.error());
      if (e.code == gvla::core_errc::bad_format) e.code = gvla::knowledge_errc::bad_item;
      return gvla::cli::fail(err, e);
    }
    const json& j = *parsed;
    std::vector<gvla::knowledge_item> items;
    const std::size_t n = j.is_array() ? j.size() : 1;  // one item or an array of items (no copy of the tree)
    for (std::size_t i = 0; i < n; ++i) {
      auto it = item_from(j.is_array() ? j[i] : j, i);
      if (!it) return gvla::cli::fail(err, it.error());
      items.push_back(std::move(*it));
    }
    auto r = bank.add_batch(std::move(items));
    if (!r) return gvla::cli::fail(err, r.error());
    json added = json::array();
    for (const auto& x : *r) added.push_back(json{{"id", x.id}, {"action", std::string(gvla::to_string(x.action))}});
    out << json{{"added", added}, {"items", bank.size()}, {"issues", issues}}.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
    return 0;
  }
  // import: items from another JSONL bank file; ids already present are skipped.
  const auto from = a.get("from");
  if (!from) return gvla::cli::usage_error(err, "import needs --from FILE.jsonl");
  auto src = gvla::load_jsonl(*from, jo);
  if (!src) return gvla::cli::fail(err, src.error());
  std::vector<gvla::knowledge_item> items;
  std::size_t existing = 0;
  for (auto& it : src->items) {
    if (bank.find(it.id)) {
      ++existing;
      continue;
    }
    if (it.embedding.size() != bank.dimension()) it.embedding.clear();  // recompute with this bank's embedder
    items.push_back(std::move(it));
  }
  const std::size_t n = items.size();
  auto r = bank.add_batch(std::move(items));
  if (!r) return gvla::cli::fail(err, r.error());
  json src_issues = json::array();
  for (const auto& e : src->issues) src_issues.push_back(issue_json(e));
  out << json{{"imported", n}, {"skipped_existing", existing}, {"items", bank.size()}, {"source_issues", src_issues}, {"issues", issues}}
             .dump(2, ' ', false, gvla::cli::replace_invalid)
      << "\n";
  return 0;
}

const gvla::cli::registrar reg{gvla::cli::command{
    "bank",
    "the knowledge bank: add, search, import, stats (JSON Lines file)",
    "usage: gvla bank <add|search|import|stats> --bank FILE [options]\n"
    "\n"
    "The knowledge bank is a JSON Lines file (one item per line, created when missing). Items are\n"
    "embedded with the weight-free hashing embedder and retrieved by exact cosine similarity.\n"
    "\n"
    "actions:\n"
    "  add      add items: --item JSON (an object or an array of objects), or JSON on stdin.\n"
    "           fields: title, content (required), description, outcome (success|failure),\n"
    "           task (or source_task, the library's name; not both with different values),\n"
    "           tags, id, created_unix_ms; rev and score (a search hit's) are ignored; any\n"
    "           other key is refused (bad item).\n"
    "           Prints {added: [{id, action}], items}.\n"
    "  search   --query TEXT [--k 5] [--render]: the k most similar items, best first, with\n"
    "           their scores; --render adds the block the planner's prompt injects.\n"
    "  import   --from OTHER.jsonl: add the items of another bank file (ids already present are\n"
    "           skipped). Prints {imported, skipped_existing, items, source_issues}.\n"
    "  stats    counts (items, successes, failures), lines, torn tail, skipped lines.\n"
    "\n"
    "options:\n"
    "  --bank FILE        the bank file (required)\n"
    "  --embed task|text  what is embedded: the item's source task (default) or its text\n"
    "  --dim N            embedding dimension, 1..8192 (default 384; must match stored embeddings)\n"
    "  --dedup off|skip|merge  near-duplicate rule on add (default off: pure addition)\n"
    "  --threshold C      cosine for the near-duplicate rule (default 0.95)\n"
    "  --strict           a corrupt line fails the load (default: reported in \"issues\", skipped)\n"
    "\n"
    "Errors are JSON on stderr: exit 1 for bad data (gvla.knowledge codes), 2 for bad usage.\n",
    {"bank", "item", "query", "k", "from", "embed", "dim", "dedup", "threshold"},
    {"strict", "render"},
    run_bank}};

}  // namespace
