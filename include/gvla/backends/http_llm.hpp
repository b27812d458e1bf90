// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief An OpenAI-compatible chat client (llama.cpp server, vLLM, Ollama, DeepSeek, ...)
/// that models `gvla::llm_backend`, and an `/v1/embeddings` client.
///
/// Target `gvla::http` (links OpenSSL for `https://`; the transport is the bounded client
/// of `backends/http_wire.hpp`).
///
/// Behaviour:
///  - POST `{base_url}{chat_path}` with `model`, `messages`, and the options that are set
///    (`temperature`, `max_tokens`, `stop`, `seed`). The API key is read from the
///    environment variable named by `api_key_env` at each call (never stored), and sent
///    as `Authorization: Bearer ...` when non-empty.
///  - An output constraint goes into the server's own field (`constraint_dialect`):
///    llama.cpp takes `grammar` (GBNF) and `json_schema`; vLLM takes `guided_grammar` and
///    `guided_json`; OpenAI-style servers take `response_format: {type: json_schema}`.
///    A JSON-schema constraint with a GBNF twin (`output_constraint::gbnf`, e.g. from
///    `path_constraint`) goes to llama.cpp as that `grammar`, not as `json_schema`: its
///    schema conversion drops `minimum`/`maximum`. Reasoning models: llama.cpp applies a
///    grammar from the first token, so use a grammar's reasoning variant and start the
///    server with `--reasoning-format deepseek` (the thought then comes back in
///    `reasoning_content`); vLLM with `--reasoning-parser` constrains only the answer. A
///    llama.cpp server that cannot parse a grammar logs it and answers unconstrained
///    (HTTP 200): the planner notes an answer that is not in the grammar's language.
///  - Retries, bounded by `max_attempts`, with exponential backoff (`backoff_initial_s`,
///    doubling, capped at `backoff_max_s`) on connection errors, time-outs, 429 and 5xx;
///    a `Retry-After` header (seconds) replaces the backoff, capped at `retry_after_max_s`.
///    Never retried: 400, 401, 403, 404, 422 and other 4xx, and malformed answers.
///  - Bounds (`http_client_settings`): the whole call, retries and waits included, ends
///    within `call_timeout_s` (600 s); each wait for progress within `read_timeout_s`;
///    response headers at most `max_response_header_bytes` (100 KiB), bodies at most
///    `max_response_body_bytes` (16 MiB), checked while reading, over `http://` and
///    `https://` alike (http_wire.hpp); the body JSON through the bounded reader (depth
///    64). A reset or closed connection is `unavailable` (retried), not `timeout`.
///  - `https://`: TLS 1.2+, the server's certificate verified against the system's trust
///    store (OpenSSL's default paths; Debian: the `ca-certificates` package), or the PEM file `tls_ca_file` (a private CA, a self-signed local server), and
///    matched to the host; `tls_verify_peer = false` encrypts without verifying (a test
///    server). A failed handshake or verification is `unavailable` and not retried.
///  - The answer: `choices[0].message.content`; the reasoning from `reasoning_content` or
///    `reasoning`, else from an inline `<think>...</think>` at the start of the content
///    (also an unopened one: everything before a lone `</think>`), which is then removed
///    from the text. `finish_reason` "length" is `finish_reason::length` (truncated),
///    "content_filter" is `finish_reason::filter`. Token usage when the server reports it.
///
/// Errors (`gvla::backend_errc`): `unavailable` (connection failed after the retries),
/// `timeout`, `rate_limited` (429 after the retries), `server_error` (5xx after the
/// retries), `bad_request` (4xx), `unauthorized` (401/403), `bad_response` (not JSON, or
/// no `choices[0].message`). The message carries the status and the start of the body.
///
/// Thread-safety: `complete` is const and thread-safe (each call uses its own connection).

#include "gvla/backends/http_wire.hpp"
#include "gvla/knowledge/concepts.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/text/json_reader.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Where an output constraint goes in the request body.
enum class constraint_dialect : unsigned char {
  llama_cpp,  ///< `grammar` (GBNF) / `json_schema`
  vllm,       ///< `guided_grammar` / `guided_json`
  openai,     ///< `response_format: {type: "json_schema", json_schema: {name, schema, strict}}` (no GBNF)
};

/// @brief Settings of the HTTP clients. Plain data; copy and change freely.
struct http_client_settings {
  std::string base_url{"http://127.0.0.1:8080"};  ///< http:// or https:// + host[:port], no trailing slash
  std::string chat_path{"/v1/chat/completions"};  ///< starts with '/'
  std::string embeddings_path{"/v1/embeddings"};  ///< starts with '/'
  std::string model{};                            ///< sent as "model" (may be empty for llama.cpp)
  std::string api_key_env{"OPENAI_API_KEY"};      ///< environment variable holding the key; empty = none
  constraint_dialect dialect{constraint_dialect::llama_cpp};  ///< `llama_cpp`, `vllm` or `openai`
  double connect_timeout_s{5.0};                  ///< seconds, finite and > 0
  double read_timeout_s{300.0};                   ///< seconds, finite and > 0 (reasoning models think for minutes)
  double write_timeout_s{30.0};                   ///< each wait while sending the request, seconds, finite and > 0
  int max_attempts{4};                            ///< total tries, >= 1
  double backoff_initial_s{0.5};                  ///< seconds before the 2nd try, finite and >= 0
  double backoff_max_s{8.0};                      ///< cap of the doubling backoff, seconds, finite and >= backoff_initial_s
  double retry_after_max_s{30.0};                 ///< cap on an honoured Retry-After, seconds, finite and >= 0
  /// The whole call, seconds: every attempt, every backoff and Retry-After wait. A wait
  /// that would end past it is not started (the last error is returned, `timeout` when
  /// the deadline itself cut an attempt short). `read_timeout_s` bounds each single wait.
  double call_timeout_s{600.0};
  std::size_t max_response_header_bytes{100u << 10};  ///< status line + headers, bytes (as curl)
  std::size_t max_response_body_bytes{16u << 20};     ///< a larger answer is `bad_response`, not retried
  /// `https://`: verify the server's certificate and host name (false: encrypt only, for a
  /// test server; never across a network you do not control).
  bool tls_verify_peer{true};
  /// `https://`: PEM file of the trusted certificates; empty = the system's trust store.
  /// Must be a readable file when set (checked by `validate()`).
  std::string tls_ca_file{};
  /// Sent with every request: names non-empty, names and values without CR, LF or NUL.
  std::map<std::string, std::string> extra_headers{};
  /// How to wait between tries (tests replace it). Default: `std::this_thread::sleep_for`.
  std::function<void(double seconds)> sleep{};

  /// @brief Nothing, or `backend_errc::invalid_settings` naming the first field outside its
  /// domain (checked before any request; `model`, `api_key_env` and `sleep` take any value).
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = backend_errc::invalid_settings;
    const std::string_view url(base_url);
    if (!(url.starts_with("http://") || url.starts_with("https://")) || url.ends_with('/') ||
        url.find_first_of(" \r\n\t") != std::string_view::npos || !detail::wire::parse_http_url(url))
      return setting_error(code, "http_client_settings::base_url",
                           "must be http:// or https:// + host[:port] with no trailing slash", base_url);
    if (!chat_path.starts_with('/'))
      return setting_error(code, "http_client_settings::chat_path", "must start with '/'", chat_path);
    if (!embeddings_path.starts_with('/'))
      return setting_error(code, "http_client_settings::embeddings_path", "must start with '/'", embeddings_path);
    if (dialect != constraint_dialect::llama_cpp && dialect != constraint_dialect::vllm &&
        dialect != constraint_dialect::openai)
      return setting_error(code, "http_client_settings::dialect", "must be llama_cpp, vllm or openai", dialect);
    const std::pair<const char*, double> timeouts[] = {{"http_client_settings::connect_timeout_s", connect_timeout_s},
                                                       {"http_client_settings::read_timeout_s", read_timeout_s},
                                                       {"http_client_settings::write_timeout_s", write_timeout_s}};
    for (const auto& [name, v] : timeouts)
      if (!(std::isfinite(v) && v > 0.0)) return setting_error(code, name, "must be finite and > 0", v);
    if (max_attempts < 1) return setting_error(code, "http_client_settings::max_attempts", "must be >= 1", max_attempts);
    if (!(std::isfinite(backoff_initial_s) && backoff_initial_s >= 0.0))
      return setting_error(code, "http_client_settings::backoff_initial_s", "must be finite and >= 0", backoff_initial_s);
    if (!(std::isfinite(backoff_max_s) && backoff_max_s >= backoff_initial_s))
      return setting_error(code, "http_client_settings::backoff_max_s", "must be finite and >= backoff_initial_s",
                           backoff_max_s);
    if (!(std::isfinite(retry_after_max_s) && retry_after_max_s >= 0.0))
      return setting_error(code, "http_client_settings::retry_after_max_s", "must be finite and >= 0", retry_after_max_s);
    if (!tls_ca_file.empty()) {
      std::FILE* f = tls_ca_file.find('\0') == std::string::npos ? std::fopen(tls_ca_file.c_str(), "rb") : nullptr;
      if (f == nullptr)
        return setting_error(code, "http_client_settings::tls_ca_file", "must be a readable PEM file", tls_ca_file);
      std::fclose(f);
    }
    for (const auto& [name, value] : extra_headers) {
      const auto bad = [](std::string_view t) { return t.find_first_of(std::string_view("\r\n\0", 3)) != std::string_view::npos; };
      if (name.empty() || bad(name))
        return setting_error(code, "http_client_settings::extra_headers", "names must be non-empty without CR, LF or NUL",
                             name);
      if (bad(value))
        return setting_error(code, "http_client_settings::extra_headers[" + name + "]",
                             "must not hold CR, LF or NUL", value);
    }
    return {};
  }
};

namespace detail {

/// @brief Splits an inline reasoning block off `content`: `<think>R</think>A` or `R</think>A`.
inline void split_inline_reasoning(std::string& content, std::string& reasoning) {
  const std::string_view close = "</think>";
  const auto pos = content.rfind(close);
  if (pos == std::string::npos) return;
  std::string r = content.substr(0, pos);
  if (const auto open = r.find("<think>"); open != std::string::npos) r.erase(0, open + 7);
  std::string a = content.substr(pos + close.size());
  const auto first = a.find_first_not_of(" \t\r\n");
  a.erase(0, first == std::string::npos ? a.size() : first);
  if (reasoning.empty()) reasoning = std::move(r);
  content = std::move(a);
}

inline std::string body_excerpt(const std::string& body) {
  return body.size() <= 200 ? body : body.substr(0, 200) + "...";
}

/// @brief Limits of a response body's JSON: the body cap, depth 64, 1 Mi values.
inline text::json_limits response_json_limits() {
  text::json_limits lim;
  lim.max_depth = 64;
  lim.max_values = std::size_t{1} << 20;
  return lim;
}

/// @brief A short text for a server's "error" value: its message when it has one, else a
/// dump cut to 200 bytes (the value's depth is bounded by the reader, so the dump is too).
inline std::string error_excerpt(const nlohmann::json& e) {
  if (e.is_string()) return body_excerpt(e.get<std::string>());
  if (e.is_object())
    if (const auto m = e.find("message"); m != e.end() && m->is_string()) return body_excerpt(m->get<std::string>());
  return body_excerpt(e.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

inline finish_reason parse_finish(const nlohmann::json& j) {
  if (!j.is_string()) return finish_reason::stop;
  const auto s = j.get<std::string>();
  if (s == "stop" || s == "eos" || s == "stop_sequence") return finish_reason::stop;
  if (s == "length" || s == "max_tokens") return finish_reason::length;
  if (s == "content_filter") return finish_reason::filter;
  return finish_reason::other;
}

/// @brief One POST with bounded retries within `call_timeout_s`; returns the 2xx body or an
/// error. Every attempt goes through the bounded wire client (http_wire.hpp), TLS included.
inline result<std::string> post_with_retries(const http_client_settings& s, const std::string& path,
                                             const std::string& body) {
  if (auto ok = s.validate(); !ok) return forward_error(ok.error());
  if (!(s.call_timeout_s > 0)) return make_error(backend_errc::invalid_settings, "http_client_settings::call_timeout_s must be > 0");
  std::vector<std::pair<std::string, std::string>> header_list;
  for (const auto& [k, v] : s.extra_headers) header_list.emplace_back(k, v);
  if (!s.api_key_env.empty()) {
    if (const char* key = std::getenv(s.api_key_env.c_str()); key != nullptr && *key != '\0')
      header_list.emplace_back("Authorization", std::string("Bearer ") + key);
  }
  // Time of the call: the clock plus the waits a test's `sleep` only pretended to take.
  using clock = std::chrono::steady_clock;
  const auto start = clock::now();
  double simulated_s = 0;
  const auto elapsed_s = [&] { return std::chrono::duration<double>(clock::now() - start).count() + simulated_s; };
  const auto left_s = [&] { return s.call_timeout_s - elapsed_s(); };
  auto wait = [&](double seconds) {
    if (seconds <= 0) return;
    if (s.sleep) {
      s.sleep(seconds);
      simulated_s += seconds;
    } else {
      std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
    }
  };
  const auto url = wire::parse_http_url(s.base_url);
  if (!url) return make_error(backend_errc::invalid_settings, "http_client_settings::base_url '" + s.base_url + "' is not a URL");
  double backoff = s.backoff_initial_s;
  error last{make_error_code(backend_errc::unavailable), "no attempt made"};
  for (int attempt = 1; attempt <= s.max_attempts; ++attempt) {
    const std::string tries = " (attempt " + std::to_string(attempt) + " of " + std::to_string(s.max_attempts) + ")";
    const std::string where = s.base_url + path;
    const double left = left_s();
    if (left <= 0)
      return make_error(backend_errc::timeout, "the call deadline of " + std::to_string(s.call_timeout_s) +
                                                   " s passed; last: " + last.message);
    int status = 0;
    std::string res_body;
    std::optional<std::string> retry_after;
    {
      const auto deadline = clock::now() + std::chrono::microseconds(static_cast<long long>(std::min(left, 1e9) * 1e6));
      const wire::wire_limits lim{s.max_response_header_bytes, s.max_response_body_bytes};
      const wire::tls_options tls{s.tls_verify_peer, s.tls_ca_file};
      auto r = wire::post(*url, path, header_list, body, "application/json", deadline, s.connect_timeout_s,
                          s.read_timeout_s, lim, tls, s.write_timeout_s);
      if (!r) {
        const auto k = r.error().kind;
        const std::string what = "HTTP request to " + where + " failed: " + r.error().message + tries;
        if (k == wire::wire_failure::too_large || k == wire::wire_failure::bad_response)
          return make_error(backend_errc::bad_response, what);  // the server's answer is wrong: not retried
        if (k == wire::wire_failure::bad_request) return make_error(backend_errc::bad_request, what);
        if (k == wire::wire_failure::tls) return make_error(backend_errc::unavailable, what);  // the same certificate next time
        last = error{make_error_code(k == wire::wire_failure::timeout ? backend_errc::timeout : backend_errc::unavailable), what};
      } else {
        status = r->status;
        res_body = std::move(r->body);
        retry_after = r->header("retry-after");
      }
    }
    double delay = backoff;
    if (status != 0) {
      if (status >= 200 && status < 300) return res_body;
      const std::string what = "HTTP " + std::to_string(status) + " from " + where + ": " + body_excerpt(res_body) + tries;
      if (status == 429 || status >= 500) {
        last = error{make_error_code(status == 429 ? backend_errc::rate_limited : backend_errc::server_error), what};
        if (retry_after) {
          char* end = nullptr;
          const double v = std::strtod(retry_after->c_str(), &end);
          if (end != retry_after->c_str() && std::isfinite(v) && v >= 0) delay = std::min(v, s.retry_after_max_s);
        }
      } else if (status == 401 || status == 403) {
        return make_error(backend_errc::unauthorized, what);
      } else {
        return make_error(backend_errc::bad_request, what);
      }
    }
    if (attempt < s.max_attempts) {
      if (delay >= left_s()) {  // the wait alone would pass the deadline: stop now
        last.message += "; no retry: waiting " + std::to_string(delay) + " s would pass the call deadline";
        return forward_error(std::move(last));
      }
      wait(delay);
      backoff = std::min(backoff * 2.0, s.backoff_max_s);
    }
  }
  return forward_error(std::move(last));
}

}  // namespace detail

/// @brief The request body `openai_chat_client` sends (exposed for tests and logging).
[[nodiscard]] inline nlohmann::json make_chat_request(const http_client_settings& s,
                                                      std::span<const chat_message> messages,
                                                      const completion_options& opt) {
  nlohmann::json body;
  if (!s.model.empty()) body["model"] = s.model;
  nlohmann::json msgs = nlohmann::json::array();
  for (const auto& m : messages) msgs.push_back({{"role", std::string(to_string(m.role))}, {"content", m.content}});
  body["messages"] = std::move(msgs);
  if (opt.temperature) body["temperature"] = *opt.temperature;
  if (opt.max_tokens) body["max_tokens"] = *opt.max_tokens;
  if (!opt.stop.empty()) body["stop"] = opt.stop;
  if (opt.seed) body["seed"] = *opt.seed;
  body["stream"] = false;
  const auto& c = opt.constraint;
  if (c.type != output_constraint::kind::none) {
    const bool gbnf = c.type == output_constraint::kind::gbnf;
    nlohmann::json schema;
    if (!gbnf) {
      schema = nlohmann::json::parse(c.text, nullptr, false);
      if (schema.is_discarded()) schema = c.text;  // pass through as a string; the server decides
    }
    switch (s.dialect) {
      case constraint_dialect::llama_cpp:
        if (gbnf)
          body["grammar"] = c.text;
        else if (!c.gbnf.empty())
          body["grammar"] = c.gbnf;  // the schema's GBNF twin: llama.cpp drops minimum/maximum of a schema
        else
          body["json_schema"] = schema;
        break;
      case constraint_dialect::vllm:
        if (gbnf)
          body["guided_grammar"] = c.text;
        else
          body["guided_json"] = schema;
        break;
      case constraint_dialect::openai:
        if (!gbnf)
          body["response_format"] = {{"type", "json_schema"},
                                     {"json_schema", {{"name", "answer"}, {"schema", schema}, {"strict", true}}}};
        break;  // OpenAI-style servers take no grammar: the planner still parses and validates
    }
  }
  return body;
}

/// @brief Parses an OpenAI-style chat completion body.
[[nodiscard]] inline result<completion> parse_chat_response(std::string_view body) {
  auto parsed = text::read_json(body, detail::response_json_limits(), "answer");
  if (!parsed)
    return make_error(backend_errc::bad_response, parsed.error().message + ": " + detail::body_excerpt(std::string(body.substr(0, 4096))),
                      parsed.error().offset);
  const nlohmann::json& j = *parsed;
  if (!j.is_object())
    return make_error(backend_errc::bad_response, "answer is not a JSON object: " + detail::body_excerpt(std::string(body.substr(0, 4096))));
  if (const auto e = j.find("error"); e != j.end())
    return make_error(backend_errc::bad_response, "server reported an error: " + detail::error_excerpt(*e));
  const auto choices = j.find("choices");
  if (choices == j.end() || !choices->is_array() || choices->empty() || !(*choices)[0].is_object())
    return make_error(backend_errc::bad_response, "answer has no choices[0]");
  const auto& choice = (*choices)[0];
  const auto msg = choice.find("message");
  if (msg == choice.end() || !msg->is_object())
    return make_error(backend_errc::bad_response, "answer has no choices[0].message");
  completion c;
  if (auto it = msg->find("content"); it != msg->end() && it->is_string()) c.text = it->get<std::string>();
  for (const char* key : {"reasoning_content", "reasoning"}) {
    if (auto it = msg->find(key); it != msg->end() && it->is_string() && c.reasoning.empty())
      c.reasoning = it->get<std::string>();
  }
  detail::split_inline_reasoning(c.text, c.reasoning);
  if (auto it = choice.find("finish_reason"); it != choice.end()) c.finish = detail::parse_finish(*it);
  if (auto u = j.find("usage"); u != j.end() && u->is_object()) {
    if (auto p = u->find("prompt_tokens"); p != u->end() && p->is_number_integer()) c.usage.prompt_tokens = p->get<std::int64_t>();
    if (auto p = u->find("completion_tokens"); p != u->end() && p->is_number_integer())
      c.usage.completion_tokens = p->get<std::int64_t>();
  }
  if (c.finish == finish_reason::filter && c.text.empty())
    return make_error(backend_errc::refused, "the server's content filter stopped the answer");
  return c;
}

/// @brief OpenAI-compatible chat client. Models `llm_backend`.
///
/// Example:
/// @code
///   gvla::openai_chat_client llm({.base_url = "http://127.0.0.1:8080", .model = "deepseek-r1"});
///   auto answer = llm.complete(messages, {.temperature = 0.0, .max_tokens = 4096});
/// @endcode
class openai_chat_client {
 public:
  openai_chat_client() = default;
  explicit openai_chat_client(http_client_settings settings) : settings(std::move(settings)) {}

  /// @brief One chat completion (with the documented retries).
  [[nodiscard]] result<completion> complete(std::span<const chat_message> messages,
                                            const completion_options& opt) const {
    if (auto ok = settings.validate(); !ok) return forward_error(ok.error());
    if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
    const std::string body = make_chat_request(settings, messages, opt).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    auto raw = detail::post_with_retries(settings, settings.chat_path, body);
    if (!raw) return forward_error(std::move(raw).error());
    return parse_chat_response(*raw);
  }

  http_client_settings settings{};
};
static_assert(llm_backend<openai_chat_client>, "openai_chat_client must model gvla::llm_backend");

/// @brief `/v1/embeddings` client: text -> L2-normalised float vector of `dimension()`.
/// Models `gvla::embedder`, so it can back a `knowledge_bank`.
///
/// The dimension is preset with `expected_dimension` (required by `knowledge_bank`, which
/// asks for it before any call) or fixed by the first successful answer; an answer of
/// another length is `backend_errc::bad_response`. `embed` is const and thread-safe.
class openai_embedder {
 public:
  openai_embedder() = default;
  explicit openai_embedder(http_client_settings settings, std::size_t expected_dimension = 0)
      : settings(std::move(settings)), dimension_(expected_dimension) {}
  openai_embedder(const openai_embedder& o) : settings(o.settings), dimension_(o.dimension_.load()) {}
  openai_embedder& operator=(const openai_embedder& o) {
    settings = o.settings;
    dimension_.store(o.dimension_.load());
    return *this;
  }

  [[nodiscard]] std::size_t dimension() const noexcept { return dimension_.load(); }

  [[nodiscard]] result<std::vector<float>> embed(std::string_view text) const {
    nlohmann::json body{{"input", std::string(text)}};
    if (!settings.model.empty()) body["model"] = settings.model;
    auto raw = detail::post_with_retries(settings, settings.embeddings_path, body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    if (!raw) return forward_error(std::move(raw).error());
    auto parsed = text::read_json(*raw, detail::response_json_limits(), "answer");
    if (!parsed) return make_error(backend_errc::bad_response, parsed.error().message, parsed.error().offset);
    const nlohmann::json& j = *parsed;
    if (!j.is_object() || !j.contains("data") || !j["data"].is_array() || j["data"].empty() ||
        !j["data"][0].is_object() || !j["data"][0].contains("embedding") || !j["data"][0]["embedding"].is_array())
      return make_error(backend_errc::bad_response, "answer has no data[0].embedding array");
    std::vector<float> v;
    double norm2 = 0;
    for (const auto& x : j["data"][0]["embedding"]) {
      if (!x.is_number()) return make_error(backend_errc::bad_response, "embedding has a non-number");
      const double d = x.get<double>();
      if (!std::isfinite(d)) return make_error(backend_errc::bad_response, "embedding has a non-finite value");
      v.push_back(static_cast<float>(d));
      norm2 += d * d;
    }
    if (v.empty() || norm2 <= 0) return make_error(backend_errc::bad_response, "embedding is empty or zero");
    std::size_t expected = 0;
    dimension_.compare_exchange_strong(expected, v.size());
    const std::size_t dim = dimension_.load();
    if (v.size() != dim)
      return make_error(backend_errc::bad_response,
                        "embedding has " + std::to_string(v.size()) + " values, expected " + std::to_string(dim));
    const float inv = static_cast<float>(1.0 / std::sqrt(norm2));
    for (float& x : v) x *= inv;
    return v;
  }

  http_client_settings settings{};

 private:
  mutable std::atomic<std::size_t> dimension_{0};
};
static_assert(embedder<openai_embedder>, "openai_embedder must model gvla::embedder");

}  // namespace gvla
