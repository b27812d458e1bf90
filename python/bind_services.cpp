// SPDX-License-Identifier: Apache-2.0
/// @file
/// @brief The `gvla` module's knowledge bank (`gvla.KnowledgeBank`) and HTTP clients
/// (`gvla.OpenAIChat`, `gvla.OpenAIEmbedder`, `gvla.OpenAIVisionLocator`). Every C++ call
/// that embeds, searches, touches the file or the network runs with the GIL released.

#include "module_util.hpp"

#include "gvla/knowledge/bank.hpp"
#include "gvla/knowledge/embedder.hpp"
#include "gvla/knowledge/jsonl.hpp"

#if defined(GVLA_PYTHON_WITH_HTTP)
#include "gvla/backends/http_llm.hpp"
#endif
#if defined(GVLA_PYTHON_WITH_VISION)
#include "gvla/backends/http_vision.hpp"
#endif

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

/// @brief A plain field (number, bool, string, optional, map): read by `value_as`, written by `py::cast`.
template <class S, class F>
setting<S> field(const char* name, F member) {
  return {name, [name, member](S& s, const py::handle& v) { member(s) = value_as<std::decay_t<decltype(member(s))>>(v, name); },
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
          [name](bank_config& c, const py::handle& v) {
            const auto x = int_value<std::size_t>(v, name);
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

  py::list retrieve(const text_param<"query">& query, size_param<"k"> k) const {
    const auto b = get();
    result<std::vector<scored_item>> r;
    {
      py::gil_scoped_release nogil;
      r = b->retrieve(query.value, k);
    }
    return scored_out(unwrap(std::move(r)));
  }

  py::list retrieve_by_vector(const py::handle& q, size_param<"k"> k) const {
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
      .def(py::init([](const py::object& path, const py::kwargs& kw) {
             // A str or an os.PathLike (pathlib.Path); os.fspath raises TypeError for anything else.
             std::optional<std::string> p;
             if (!path.is_none()) p = py::cast<std::string>(py::module_::import("os").attr("fspath")(path));
             return new py_bank(std::move(p), kw);
           }),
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

// ---------------------------------------------------------------------------------------
// The HTTP clients
// ---------------------------------------------------------------------------------------

#if defined(GVLA_PYTHON_WITH_HTTP)

/// @brief The settings of the HTTP transport, for any struct that holds them (`at`).
template <class S, class At>
std::vector<setting<S>> http_table(At at) {
  const auto f = [at](auto member) { return [at, member](S& s) -> auto& { return member(at(s)); }; };
  using H = http_client_settings;
  return {
      field<S>("chat_path", f([](H& h) -> auto& { return h.chat_path; })),
      field<S>("embeddings_path", f([](H& h) -> auto& { return h.embeddings_path; })),
      field<S>("model", f([](H& h) -> auto& { return h.model; })),
      field<S>("api_key_env", f([](H& h) -> auto& { return h.api_key_env; })),
      choice<S>("dialect", f([](H& h) -> auto& { return h.dialect; }),
                std::vector<std::pair<const char*, constraint_dialect>>{{"llama_cpp", constraint_dialect::llama_cpp},
                                                                        {"vllm", constraint_dialect::vllm},
                                                                        {"openai", constraint_dialect::openai}}),
      field<S>("connect_timeout_s", f([](H& h) -> auto& { return h.connect_timeout_s; })),
      field<S>("read_timeout_s", f([](H& h) -> auto& { return h.read_timeout_s; })),
      field<S>("write_timeout_s", f([](H& h) -> auto& { return h.write_timeout_s; })),
      field<S>("max_attempts", f([](H& h) -> auto& { return h.max_attempts; })),
      field<S>("backoff_initial_s", f([](H& h) -> auto& { return h.backoff_initial_s; })),
      field<S>("backoff_max_s", f([](H& h) -> auto& { return h.backoff_max_s; })),
      field<S>("retry_after_max_s", f([](H& h) -> auto& { return h.retry_after_max_s; })),
      field<S>("call_timeout_s", f([](H& h) -> auto& { return h.call_timeout_s; })),
      field<S>("max_response_header_bytes", f([](H& h) -> auto& { return h.max_response_header_bytes; })),
      field<S>("max_response_body_bytes", f([](H& h) -> auto& { return h.max_response_body_bytes; })),
      field<S>("extra_headers", f([](H& h) -> auto& { return h.extra_headers; })),
      field<S>("tls_verify_peer", f([](H& h) -> auto& { return h.tls_verify_peer; })),
      field<S>("tls_ca_file", f([](H& h) -> auto& { return h.tls_ca_file; })),
  };
}

/// @brief The transport settings inside a client's settings.
inline http_client_settings& http_of(http_client_settings& h) noexcept { return h; }
#if defined(GVLA_PYTHON_WITH_VISION)
inline http_client_settings& http_of(vision_locator_settings& v) noexcept { return v.http; }
#endif

/// @brief A C++ HTTP client (its settings in a member `settings`) made from `base_url`, the
/// keyword settings (`table`) and an explicit `api_key`, which is sent as `Authorization:
/// Bearer` and never shown by `settings()`.
template <class C>
struct py_client {
  using settings_type = decltype(C::settings);

  py_client(const std::string& base_url, const std::optional<std::string>& api_key, const py::kwargs& kw,
            const std::vector<setting<settings_type>>& table, const char* owner)
      : has_key(api_key.has_value()) {
    http_client_settings& h = http_of(client.settings);
    h.base_url = base_url;
    apply_kwargs(client.settings, table, kw, owner);
    if (api_key) {
      if (api_key->empty() || api_key->find_first_of(std::string_view("\r\n\0", 3)) != std::string::npos)
        throw py::value_error("api_key must be non-empty, without CR, LF or NUL");
      h.extra_headers["Authorization"] = "Bearer " + *api_key;
      h.api_key_env.clear();
    }
    unwrap(client.settings.validate());
  }

  [[nodiscard]] py::dict settings_out(const std::vector<setting<settings_type>>& table) const {
    py::dict d = settings_dict(client.settings, table);
    const http_client_settings& h = http_of(const_cast<settings_type&>(client.settings));
    d["base_url"] = h.base_url;
    if (has_key) {
      auto headers = h.extra_headers;
      headers.erase("Authorization");
      d["extra_headers"] = headers;
    }
    d["api_key"] = has_key ? py::object(py::str("<set>")) : py::object(py::none());
    return d;
  }

  [[nodiscard]] std::string repr(const char* owner) const {
    const http_client_settings& h = http_of(const_cast<settings_type&>(client.settings));
    return std::string(owner) + "('" + h.base_url + "', model='" + h.model + "')";
  }

  C client{};
  bool has_key{false};
};

const std::vector<setting<http_client_settings>>& chat_table() {
  static const auto t = http_table<http_client_settings>([](http_client_settings& h) -> auto& { return h; });
  return t;
}

using py_chat = py_client<openai_chat_client>;
using py_embedder = py_client<openai_embedder>;

void bind_chat(py::module_& m) {
  py::class_<py_chat>(m, "OpenAIChat",
                      "An OpenAI-compatible chat client (llama.cpp server, vLLM, Ollama, OpenAI, ...): POST "
                      "{base_url}{chat_path} with bounded retries (connection errors, time-outs, 429 with Retry-After, "
                      "5xx), time-outs and size caps. complete(messages, options) is the Python LLM protocol, so an "
                      "instance can be run_pipeline's llm. Thread-safe; the GIL is released during the request.")
      .def(py::init([](const std::string& base_url, const std::optional<std::string>& api_key, const py::kwargs& kw) {
             return std::make_unique<py_chat>(base_url, api_key, kw, chat_table(), "OpenAIChat");
           }),
           "base_url"_a, py::kw_only(), "api_key"_a = py::none(),
           "OpenAIChat(base_url, *, api_key=None, **settings): settings are http_client_settings' fields with its "
           "defaults (model, chat_path, embeddings_path, api_key_env, dialect 'llama_cpp' | 'vllm' | 'openai', "
           "connect_timeout_s, read_timeout_s, write_timeout_s, max_attempts, backoff_initial_s, backoff_max_s, "
           "retry_after_max_s, call_timeout_s, max_response_header_bytes, max_response_body_bytes, extra_headers, "
           "tls_verify_peer, tls_ca_file). "
           "api_key is sent as 'Authorization: Bearer' (else the key is read from the environment variable "
           "api_key_env at each call). Raises BackendError invalid_settings naming the field.")
      .def(
          "complete",
          [](const py_chat& c, const py::handle& messages, const py::handle& options) {
            const std::vector<chat_message> msgs = messages_arg(messages);
            const completion_options opt = options_arg(options);
            result<completion> r;
            {
              py::gil_scoped_release nogil;
              r = c.client.complete(msgs, opt);
            }
            return completion_out(unwrap(std::move(r)));
          },
          "messages"_a, "options"_a = py::none(),
          "One chat completion: messages [{'role', 'content'}], options dict(temperature, max_tokens, stop, seed, "
          "constraint 'none' | 'gbnf' | 'json_schema', constraint_text, constraint_gbnf; None = unset) -> "
          "dict(text, reasoning, finish 'stop' | 'length' | 'filter' | 'other', usage dict(prompt_tokens, "
          "completion_tokens)). Raises BackendError (unavailable, timeout, rate_limited, server_error, bad_request, "
          "unauthorized, bad_response, refused, invalid_settings).")
      .def("settings", [](const py_chat& c) { return c.settings_out(chat_table()); })
      .def_property_readonly("base_url", [](const py_chat& c) { return c.client.settings.base_url; })
      .def_property_readonly("model", [](const py_chat& c) { return c.client.settings.model; })
      .def("__repr__", [](const py_chat& c) { return c.repr("OpenAIChat"); });

  py::class_<py_embedder>(m, "OpenAIEmbedder",
                          "An OpenAI-compatible /v1/embeddings client: text -> L2-normalised float32 vector. "
                          "Thread-safe; the GIL is released during the request.")
      .def(py::init([](const std::string& base_url, size_param<"dimension"> dimension, const std::optional<std::string>& api_key,
                       const py::kwargs& kw) {
             auto e = std::make_unique<py_embedder>(base_url, api_key, kw, chat_table(), "OpenAIEmbedder");
             e->client = openai_embedder(e->client.settings, dimension);
             return e;
           }),
           "base_url"_a, py::kw_only(), "dimension"_a = 0, "api_key"_a = py::none(),
           "OpenAIEmbedder(base_url, *, dimension=0, api_key=None, **settings): the settings as OpenAIChat's; "
           "dimension 0 = fixed by the first answer.")
      .def(
          "embed",
          [](const py_embedder& e, const std::string& text) {
            result<std::vector<float>> r;
            {
              py::gil_scoped_release nogil;
              r = e.client.embed(text);
            }
            return vector_out(unwrap(std::move(r)));
          },
          "text"_a,
          "The text's embedding, (D,) float32 L2-normalised. Raises BackendError (the transport's codes; "
          "bad_response for an answer without data[0].embedding or of another dimension).")
      .def_property_readonly("dimension", [](const py_embedder& e) { return e.client.dimension(); })
      .def("settings", [](const py_embedder& e) { return e.settings_out(chat_table()); })
      .def("__repr__", [](const py_embedder& e) { return e.repr("OpenAIEmbedder"); });
}

#endif  // GVLA_PYTHON_WITH_HTTP

#if defined(GVLA_PYTHON_WITH_VISION)

const std::vector<setting<vision_locator_settings>>& vision_table() {
  using V = vision_locator_settings;
  static const auto t = [] {
    auto t = http_table<V>([](V& v) -> auto& { return v.http; });
    const std::vector<setting<V>> own = {
        field<V>("system_prompt", [](V& v) -> auto& { return v.system_prompt; }),
        field<V>("objects_template", [](V& v) -> auto& { return v.objects_template; }),
        field<V>("point_template", [](V& v) -> auto& { return v.point_template; }),
        choice<V>("coordinates", [](V& v) -> auto& { return v.parse.coordinates; },
                  std::vector<std::pair<const char*, asm_coordinates>>{{"unit", asm_coordinates::unit},
                                                                       {"grid_1000", asm_coordinates::grid_1000}}),
        field<V>("min_points", [](V& v) -> auto& { return v.parse.min_points; }),
        field<V>("strict", [](V& v) -> auto& { return v.parse.strict; }),
        field<V>("reasoning", [](V& v) -> auto& { return v.parse.form.reasoning; }),
        choice<V>("constraint", [](V& v) -> auto& { return v.constraint; },
                  std::vector<std::pair<const char*, output_constraint::kind>>{
                      {"none", output_constraint::kind::none},
                      {"gbnf", output_constraint::kind::gbnf},
                      {"json_schema", output_constraint::kind::json_schema}}),
        field<V>("temperature", [](V& v) -> auto& { return v.temperature; }),
        field<V>("max_tokens", [](V& v) -> auto& { return v.max_tokens; }),
        field<V>("seed", [](V& v) -> auto& { return v.seed; }),
        field<V>("max_answer_attempts", [](V& v) -> auto& { return v.max_answer_attempts; }),
        field<V>("feedback_retry", [](V& v) -> auto& { return v.feedback_retry; }),
        field<V>("max_image_side", [](V& v) -> auto& { return v.max_image_side; }),
        field<V>("image_detail", [](V& v) -> auto& { return v.image_detail; }),
    };
    t.insert(t.end(), own.begin(), own.end());
    return t;
  }();
  return t;
}

using py_vision = py_client<openai_vision_locator>;

void bind_vision(py::module_& m) {
  py::class_<py_vision>(m, "OpenAIVisionLocator",
                        "A VLM behind an OpenAI-compatible chat server that answers the ASM points: the prompt and the "
                        "frame as a base64 PNG data URL, with the chat client's retries, and re-asks (with the parse "
                        "error as feedback) while the answer does not parse. Thread-safe; the GIL is released during "
                        "the requests.")
      .def(py::init([](const std::string& base_url, const std::optional<std::string>& api_key, const py::kwargs& kw) {
             return std::make_unique<py_vision>(base_url, api_key, kw, vision_table(), "OpenAIVisionLocator");
           }),
           "base_url"_a, py::kw_only(), "api_key"_a = py::none(),
           "OpenAIVisionLocator(base_url, *, api_key=None, **settings): OpenAIChat's settings, and "
           "vision_locator_settings' system_prompt, objects_template, point_template, coordinates 'unit' | "
           "'grid_1000', min_points, strict, reasoning, constraint 'none' | 'gbnf' | 'json_schema', temperature, "
           "max_tokens, seed, max_answer_attempts, feedback_retry, max_image_side, image_detail (their C++ defaults). "
           "Raises BackendError invalid_settings naming the field.")
      .def(
          "locate_objects",
          [](const py_vision& v, const py::handle& rgb, const std::string& instruction) {
            const image_view<rgb8> img = rgb_arg(rgb, "rgb");
            result<location_answer> r;
            {
              py::gil_scoped_release nogil;
              r = v.client.locate_objects(img, instruction);
            }
            return location_out(unwrap(std::move(r)));
          },
          "rgb"_a, "instruction"_a,
          "The instruction's objects: rgb (H, W, 3) uint8 -> dict(objects: [dict(label, role 'target' (the first) | "
          "'other', points_n (K, 2) float64 normalised, origin bottom-left, negatives_n (M, 2))], warnings "
          "[ParseWarning], texts [every answer's text]). Raises BackendError (the transport's codes), ParseError (the "
          "last unreadable answer's code), PerceptionError (no_points, empty_query), CoreError (empty_input).")
      .def(
          "locate",
          [](const py_vision& v, const py::handle& rgb, const std::string& query) {
            const image_view<rgb8> img = rgb_arg(rgb, "rgb");
            result<std::vector<Eigen::Vector2d>> r;
            {
              py::gil_scoped_release nogil;
              r = v.client.locate(img, query);
            }
            return rows_out(unwrap(std::move(r)));
          },
          "rgb"_a, "query"_a,
          "Points on the one object `query` names (the zoom-in prompt): (K, 2) float64 normalised, origin "
          "bottom-left. Raises as locate_objects; PerceptionError no_points when the answer has none.")
      .def(
          "ask",
          [](const py_vision& v, const py::handle& rgb, const std::string& quest, const std::optional<std::string>& tmpl) {
            const image_view<rgb8> img = rgb_arg(rgb, "rgb");
            std::optional<vision_exchange> ex;
            {
              py::gil_scoped_release nogil;
              ex = v.client.ask(img, quest, tmpl ? std::string_view(*tmpl) : std::string_view(v.client.settings.objects_template));
            }
            py::dict d;
            d["ok"] = ex->answer.has_value();
            d["answer"] = ex->answer ? py::object(location_out(*ex->answer)) : py::object(py::none());
            d["error"] = ex->answer ? py::object(py::none()) : py::object(error_dict(ex->answer.error()));
            d["texts"] = ex->texts;
            py::list errs;
            for (const error& e : ex->attempt_errors) errs.append(error_dict(e));
            d["attempt_errors"] = errs;
            return d;
          },
          "rgb"_a, "quest"_a, "template"_a = py::none(),
          "One ask with a template ({quest} = quest; None = objects_template), never raising for the model's "
          "answers: dict(ok, answer (the locate_objects dict) or None, error (an error dict) or None, texts, "
          "attempt_errors).")
      .def("settings", [](const py_vision& v) { return v.settings_out(vision_table()); })
      .def("__repr__", [](const py_vision& v) { return v.repr("OpenAIVisionLocator"); });
}

#endif  // GVLA_PYTHON_WITH_VISION

}  // namespace

void bind_services(py::module_& m) {
  bind_bank(m);
#if defined(GVLA_PYTHON_WITH_HTTP)
  bind_chat(m);
#endif
#if defined(GVLA_PYTHON_WITH_VISION)
  bind_vision(m);
#endif
}

}  // namespace gvla::python
