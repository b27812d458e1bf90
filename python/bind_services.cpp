// SPDX-License-Identifier: Apache-2.0
/// @file
/// @brief The `gvla` module's knowledge bank (`gvla.KnowledgeBank`). Every C++ call that
/// embeds, searches or touches the file runs with the GIL released.

#include "module_util.hpp"

#include "gvla/knowledge/bank.hpp"
#include "gvla/knowledge/embedder.hpp"
#include "gvla/knowledge/jsonl.hpp"


#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace gvla::python {

namespace {

using namespace pybind11::literals;

// ---------------------------------------------------------------------------------------
// Keyword settings: one table per settings struct, read from **kwargs and shown by settings()
// ---------------------------------------------------------------------------------------

/// @brief One keyword argument: how it sets its field of `S` and how it reads it back.
template <class S>
struct setting {
  const char* name;
  std::function<void(S&, const py::handle&)> set;
  std::function<py::object(const S&)> get;
};

/// @brief A plain field (number, bool, string, optional, map): `py::cast` both ways.
template <class S, class F>
setting<S> field(const char* name, F member) {
  return {name, [member](S& s, const py::handle& v) { member(s) = py::cast<std::decay_t<decltype(member(s))>>(v); },
          [member](const S& s) { return py::cast(member(const_cast<S&>(s))); }};
}

/// @brief An enum field named by strings (an unknown name is a `ValueError`).
template <class S, class F, class E>
setting<S> choice(const char* name, F member, std::vector<std::pair<const char*, E>> names) {
  return {name,
          [name, member, names](S& s, const py::handle& v) {
            const std::string got = py::cast<std::string>(v);
            std::string all;
            for (const auto& [n, e] : names) {
              if (got == n) {
                member(s) = e;
                return;
              }
              all += (all.empty() ? "'" : ", '") + std::string(n) + "'";
            }
            throw py::value_error(std::string(name) + " must be " + all + ", got '" + got + "'");
          },
          [member, names](const S& s) -> py::object {
            for (const auto& [n, e] : names)
              if (member(const_cast<S&>(s)) == e) return py::str(n);
            return py::none();
          }};
}

template <class S>
void apply_kwargs(S& s, const std::vector<setting<S>>& table, const py::kwargs& kw, const char* owner) {
  for (const auto& kv : kw) {
    const std::string k = py::cast<std::string>(kv.first);
    const auto it = std::find_if(table.begin(), table.end(), [&k](const setting<S>& e) { return k == e.name; });
    if (it == table.end()) throw py::type_error(std::string(owner) + "() got an unexpected keyword argument '" + k + "'");
    it->set(s, kv.second);
  }
}

template <class S>
py::dict settings_dict(const S& s, const std::vector<setting<S>>& table) {
  py::dict d;
  for (const auto& e : table) d[e.name] = e.get(s);
  return d;
}

// ---------------------------------------------------------------------------------------
// The knowledge bank
// ---------------------------------------------------------------------------------------

using bank_type = knowledge_bank<hashing_embedder>;

/// @brief Everything `gvla.KnowledgeBank(...)` configures: the bank, its embedder, its file.
struct bank_config {
  bank_settings bank{};
  hashing_embedder_settings embedder{};
  jsonl_options file{};
};

/// @brief An item limit, the same for the bank's adds and the file's loaded lines.
template <std::size_t item_limits::*M>
setting<bank_config> limit(const char* name) {
  return {name,
          [](bank_config& c, const py::handle& v) {
            const auto x = py::cast<std::size_t>(v);
            c.bank.limits.*M = x;
            c.file.limits.*M = x;
          },
          [](const bank_config& c) { return py::cast(c.bank.limits.*M); }};
}

const std::vector<setting<bank_config>>& bank_table() {
  using C = bank_config;
  static const std::vector<setting<C>> t = {
      choice<C>("embed", [](C& c) -> auto& { return c.bank.embed; },
                std::vector<std::pair<const char*, embed_field>>{{"source_task", embed_field::source_task},
                                                                 {"item_text", embed_field::item_text}}),
      choice<C>("dedup", [](C& c) -> auto& { return c.bank.dedup; },
                std::vector<std::pair<const char*, dedup_rule>>{
                    {"off", dedup_rule::off}, {"skip", dedup_rule::skip}, {"merge", dedup_rule::merge}}),
      field<C>("dedup_threshold", [](C& c) -> auto& { return c.bank.dedup_threshold; }),
      field<C>("dimension", [](C& c) -> auto& { return c.embedder.dimension; }),
      field<C>("unigram_weight", [](C& c) -> auto& { return c.embedder.unigram_weight; }),
      field<C>("bigram_weight", [](C& c) -> auto& { return c.embedder.bigram_weight; }),
      field<C>("char_ngram", [](C& c) -> auto& { return c.embedder.char_ngram; }),
      field<C>("char_weight", [](C& c) -> auto& { return c.embedder.char_weight; }),
      field<C>("seed", [](C& c) -> auto& { return c.embedder.seed; }),
      limit<&item_limits::max_title_bytes>("max_title_bytes"),
      limit<&item_limits::max_description_bytes>("max_description_bytes"),
      limit<&item_limits::max_content_bytes>("max_content_bytes"),
      limit<&item_limits::max_task_bytes>("max_task_bytes"),
      limit<&item_limits::max_tags>("max_tags"),
      limit<&item_limits::max_tag_bytes>("max_tag_bytes"),
      limit<&item_limits::max_id_bytes>("max_id_bytes"),
      choice<C>("sync", [](C& c) -> auto& { return c.file.sync; },
                std::vector<std::pair<const char*, fsync_mode>>{{"each_write", fsync_mode::each_write},
                                                                {"none", fsync_mode::none}}),
      field<C>("store_embeddings", [](C& c) -> auto& { return c.file.store_embeddings; }),
      field<C>("strict", [](C& c) -> auto& { return c.file.strict; }),
      field<C>("max_line_bytes", [](C& c) -> auto& { return c.file.max_line_bytes; }),
      field<C>("max_file_bytes", [](C& c) -> auto& { return c.file.max_file_bytes; }),
      field<C>("max_depth", [](C& c) -> auto& { return c.file.max_depth; }),
  };
  return t;
}

py::dict add_report_out(const add_report& r) {
  py::dict d;
  d["id"] = r.id;
  d["action"] = std::string(to_string(r.action));
  return d;
}

py::list scored_out(const std::vector<scored_item>& hits) {
  py::list out;
  for (const scored_item& h : hits) {
    py::dict d = item_out(h.item);
    d["score"] = static_cast<double>(h.score);
    out.append(d);
  }
  return out;
}

/// @brief `gvla.KnowledgeBank`: the C++ bank behind a pointer that `close()` drops (a call
/// running on another thread keeps its own reference until it returns).
class py_bank {
 public:
  py_bank(std::optional<std::string> path, const py::kwargs& kw) : path_(std::move(path)) {
    apply_kwargs(config_, bank_table(), kw, "KnowledgeBank");
    unwrap(config_.embedder.validate());
    unwrap(config_.bank.validate());
    unwrap(config_.file.validate());
    bank_ = std::make_shared<bank_type>(config_.bank, hashing_embedder(config_.embedder));
    if (path_) {
      result<load_report> r;
      {
        py::gil_scoped_release nogil;
        r = bank_->open_file(*path_, config_.file);
      }
      report_ = unwrap(std::move(r));
      report_.items.clear();  // the bank holds them
    }
  }

  [[nodiscard]] std::shared_ptr<bank_type> get() const {
    if (!bank_) throw py::value_error("the knowledge bank is closed");
    return bank_;
  }

  py::dict add(const py::handle& item) {
    knowledge_item it = item_arg(item);
    const auto b = get();
    result<add_report> r;
    {
      py::gil_scoped_release nogil;
      r = b->add(std::move(it));
    }
    return add_report_out(unwrap(std::move(r)));
  }

  py::list add_batch(const py::handle& items) {
    if (!py::isinstance<py::list>(items) && !py::isinstance<py::tuple>(items))
      throw py::type_error("items must be a list of item dicts, got " + type_name(items));
    std::vector<knowledge_item> v;
    for (const py::handle& h : items) v.push_back(item_arg(h));
    const auto b = get();
    result<std::vector<add_report>> r;
    {
      py::gil_scoped_release nogil;
      r = b->add_batch(std::move(v));
    }
    py::list out;
    for (const add_report& a : unwrap(std::move(r))) out.append(add_report_out(a));
    return out;
  }

  py::list retrieve(const std::string& query, std::size_t k) const {
    const auto b = get();
    result<std::vector<scored_item>> r;
    {
      py::gil_scoped_release nogil;
      r = b->retrieve(query, k);
    }
    return scored_out(unwrap(std::move(r)));
  }

  py::list retrieve_by_vector(const py::handle& q, std::size_t k) const {
    const py::array a = as_array(q, "query");
    const float* p = c_contiguous<float>(a, "query", {-1}, "float32", "(D,)");
    const std::vector<float> v(p, p + a.shape(0));  // a copy: another thread may write the array
    const auto b = get();
    result<std::vector<scored_item>> r;
    {
      py::gil_scoped_release nogil;
      r = b->retrieve_by_vector(v, k);
    }
    return scored_out(unwrap(std::move(r)));
  }

  py::array_t<float> embed(const std::string& text) const {
    const auto b = get();
    result<std::vector<float>> r;
    {
      py::gil_scoped_release nogil;
      r = b->embedder_model().embed(text);
    }
    return vector_out(unwrap(std::move(r)));
  }

  py::object find(const std::string& id) const {
    const auto it = get()->find(id);
    return it ? py::object(item_out(*it)) : py::object(py::none());
  }

  py::list items() const {
    const auto b = get();
    std::vector<knowledge_item> v;
    {
      py::gil_scoped_release nogil;
      v = b->items();
    }
    py::list out;
    for (const knowledge_item& it : v) out.append(item_out(it));
    return out;
  }

  py::dict stats() const {
    const bank_stats s = get()->stats();
    py::dict d;
    d["items"] = s.items;
    d["successes"] = s.successes;
    d["failures"] = s.failures;
    d["dimension"] = s.dimension;
    d["persistent"] = s.persistent;
    return d;
  }

  py::dict load_report_out() const {
    py::dict d;
    py::list issues;
    for (const error& e : report_.issues) issues.append(error_dict(e));
    d["lines"] = report_.lines;
    d["torn_tail"] = report_.torn_tail;
    d["issues"] = issues;
    return d;
  }

  void close() {
    std::shared_ptr<bank_type> b = std::move(bank_);
    py::gil_scoped_release nogil;
    b.reset();  // closes the file unless a call on another thread still holds the bank
  }

  [[nodiscard]] bool closed() const noexcept { return !bank_; }
  [[nodiscard]] std::size_t size() const { return get()->size(); }
  [[nodiscard]] const std::optional<std::string>& path() const noexcept { return path_; }
  [[nodiscard]] const bank_config& config() const noexcept { return config_; }

 private:
  std::optional<std::string> path_;
  bank_config config_{};
  load_report report_{};
  std::shared_ptr<bank_type> bank_;
};

void bind_bank(py::module_& m) {
  py::class_<py_bank>(m, "KnowledgeBank",
                      "gvla's knowledge bank (exact top-k cosine over L2-normalised embeddings of the weight-free "
                      "hashing embedder, consolidation by addition, optional near-duplicate rule, optional crash-safe "
                      "JSONL file). Its retrieve(query, k) and add(item) are the Python retriever protocol, so a bank "
                      "can be a pipeline's retriever. Thread-safe: retrieve and add may run on several threads at once "
                      "(the GIL is released inside).")
      .def(py::init([](std::optional<std::string> path, const py::kwargs& kw) { return new py_bank(std::move(path), kw); }),
           "path"_a = py::none(),
           "KnowledgeBank(path=None, **settings): in memory, or loading `path` (created when missing; a torn last "
           "line left by a crash is repaired, corrupt lines are skipped and listed in load_report unless strict=True) "
           "and appending every add to it. Settings (the C++ defaults; see settings()): embed 'source_task' | "
           "'item_text', dedup 'off' | 'skip' | 'merge', dedup_threshold; the embedder's dimension, unigram_weight, "
           "bigram_weight, char_ngram, char_weight, seed; the item limits max_title_bytes, max_description_bytes, "
           "max_content_bytes, max_task_bytes, max_tags, max_tag_bytes, max_id_bytes; the file's sync 'each_write' | "
           "'none', store_embeddings, strict, max_line_bytes, max_file_bytes, max_depth. Raises KnowledgeError "
           "(invalid_settings naming the field; corrupt_line, unsupported_version, dimension_mismatch, io_error, "
           "too_large from the load), ValueError for an unknown name, TypeError for an unknown keyword.")
      .def("add", &py_bank::add, "item"_a,
           "Adds one item dict (the item_out shape; title and content required, id and embedding computed when "
           "left out; with a file it is on disk before it is visible) -> dict(id, action 'added' | 'skipped' | "
           "'merged'). Raises KnowledgeError (bad_item, bad_embedding, dimension_mismatch, duplicate_id, io_error).")
      .def("add_batch", &py_bank::add_batch, "items"_a,
           "Adds several items with one write, all or nothing (the error's index names the item) -> list of "
           "dict(id, action).")
      .def("retrieve", &py_bank::retrieve, "query"_a, "k"_a,
           "The k items most similar to the query text, best first (equal scores: the older first): item dicts "
           "with 'score' (the cosine; their 'embedding' is empty).")
      .def("retrieve_by_vector", &py_bank::retrieve_by_vector, "query"_a, "k"_a,
           "As retrieve, with a (D,) float32 query embedding (normalised here). Raises KnowledgeError "
           "(dimension_mismatch, bad_embedding).")
      .def("embed", &py_bank::embed, "text"_a, "The bank's embedding of a text: (D,) float32, L2-normalised (0 for no words).")
      .def("find", &py_bank::find, "id"_a, "The item with this id (a dict), or None.")
      .def("__contains__", [](const py_bank& b, const std::string& id) { return b.get()->find(id).has_value(); })
      .def("items", &py_bank::items, "Every item in insertion order (dicts; 'embedding' empty).")
      .def("__len__", &py_bank::size)
      .def("stats", &py_bank::stats, "dict(items, successes, failures, dimension, persistent).")
      .def("settings", [](const py_bank& b) { return settings_dict(b.config(), bank_table()); },
           "The settings the bank was made with (every keyword of the constructor).")
      .def_property_readonly("path", &py_bank::path, "The file, or None (in memory).")
      .def_property_readonly("load_report", &py_bank::load_report_out,
                             "What opening the file found: dict(lines, torn_tail, issues: error dicts of the skipped "
                             "lines, index = the line number).")
      .def_property_readonly("closed", &py_bank::closed)
      .def("close", &py_bank::close,
           "Drops the bank and closes its file (everything added is already on disk); later calls raise ValueError.")
      .def("__enter__", [](py::object self) { return self; })
      .def("__exit__", [](py_bank& b, const py::args&) { b.close(); })
      .def("__repr__", [](const py_bank& b) {
        std::string s = "KnowledgeBank(";
        s += b.path() ? "'" + *b.path() + "'" : std::string("in memory");
        if (b.closed()) return s + ", closed)";
        return s + ", " + std::to_string(b.size()) + " items)";
      });
}

}  // namespace

void bind_services(py::module_& m) {
  bind_bank(m);
}

}  // namespace gvla::python
