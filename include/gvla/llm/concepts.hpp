// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief The `llm_backend` concept and the chat types: the chat model behind the planner (3DAgent), the
/// judge and the knowledge extractor.

#include "gvla/core/config.hpp"
#include "gvla/core/result.hpp"

#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace gvla {

/// @brief Who speaks a chat message.
enum class chat_role : unsigned char { system, user, assistant };

[[nodiscard]] constexpr std::string_view to_string(chat_role r) noexcept {
  switch (r) {
    case chat_role::system: return "system";
    case chat_role::user: return "user";
    case chat_role::assistant: return "assistant";
  }
  return "user";
}

struct chat_message {
  chat_role role{chat_role::user};
  std::string content;
  friend bool operator==(const chat_message&, const chat_message&) = default;
};

/// @brief An optional constraint on the output that a backend may honour
/// (llama.cpp takes GBNF grammars, vLLM / OpenAI-style servers take JSON schemas).
struct output_constraint {
  enum class kind : unsigned char { none, gbnf, json_schema };
  kind type{kind::none};
  std::string text;  ///< the grammar or the schema document
  /// For `json_schema`: an equivalent GBNF (admitting only schema-valid documents) that a
  /// llama.cpp backend sends instead of the schema, whose conversion there drops
  /// `minimum`/`maximum`; empty = send the schema.
  std::string gbnf{};
  friend bool operator==(const output_constraint&, const output_constraint&) = default;
};

/// @brief Sampling options. Unset optionals mean "the backend's default".
struct completion_options {
  std::optional<double> temperature{};  ///< when set: finite and >= 0
  std::optional<int> max_tokens{};      ///< when set: >= 1
  std::vector<std::string> stop{};      ///< stop sequences, each non-empty
  std::optional<std::uint64_t> seed{};  ///< any value
  output_constraint constraint{};       ///< a known kind; its text non-empty unless the kind is `none`

  /// @brief Nothing, or `backend_errc::invalid_settings` naming the first bad field
  /// (defined below, after `backend_errc`).
  [[nodiscard]] result<void> validate() const;
  friend bool operator==(const completion_options&, const completion_options&) = default;
};

/// @brief Why the model stopped.
enum class finish_reason : unsigned char {
  stop,     ///< natural end or a stop sequence
  length,   ///< hit max_tokens: the text is truncated
  filter,   ///< content filter / refusal by the server
  other,    ///< anything else the server reports
};

[[nodiscard]] constexpr std::string_view to_string(finish_reason r) noexcept {
  switch (r) {
    case finish_reason::stop: return "stop";
    case finish_reason::length: return "length";
    case finish_reason::filter: return "filter";
    case finish_reason::other: return "other";
  }
  return "other";
}

struct token_usage {
  std::int64_t prompt_tokens{0};
  std::int64_t completion_tokens{0};
  friend bool operator==(const token_usage&, const token_usage&) = default;
};

/// @brief One completion. `reasoning` is the separate reasoning text when the server
/// returns it apart from the answer (DeepSeek R1's `reasoning_content`), else empty.
struct completion {
  std::string text;
  std::string reasoning;
  finish_reason finish{finish_reason::stop};
  token_usage usage{};
  friend bool operator==(const completion&, const completion&) = default;
};

/// @brief Codes for backend failures (network, refusal, server errors).
enum class backend_errc : std::uint8_t {
  unavailable = 1,   ///< cannot reach the model (connection refused, DNS, ...)
  timeout,           ///< no answer within the configured time
  rate_limited,      ///< 429 after the retries
  server_error,      ///< 5xx after the retries
  bad_request,       ///< 4xx other than 429: the request is wrong; not retried
  unauthorized,      ///< 401/403
  bad_response,      ///< the server answered something that is not a completion
  refused,           ///< the model refused / the content filter stopped it
  not_recorded,      ///< a replaying backend has no recorded answer for this request
  internal,          ///< the backend's own failure (a scripted fake ran out of answers, ...)
  invalid_settings,  ///< a backend setting or a completion option outside its domain (`validate()`)
};

[[nodiscard]] constexpr const char* category_name(backend_errc) noexcept { return "gvla.backend"; }
[[nodiscard]] constexpr std::string_view describe(backend_errc e) noexcept {
  switch (e) {
    case backend_errc::unavailable: return "backend unavailable";
    case backend_errc::timeout: return "backend timed out";
    case backend_errc::rate_limited: return "rate limited";
    case backend_errc::server_error: return "server error";
    case backend_errc::bad_request: return "bad request";
    case backend_errc::unauthorized: return "unauthorized";
    case backend_errc::bad_response: return "bad response";
    case backend_errc::refused: return "refused";
    case backend_errc::not_recorded: return "no recorded answer";
    case backend_errc::internal: return "backend internal error";
    case backend_errc::invalid_settings: return "invalid settings";
  }
  return "unknown backend error";
}
[[nodiscard]] inline std::error_code make_error_code(backend_errc e) noexcept {
  return {static_cast<int>(e), detail::enum_category<backend_errc>::instance()};
}

}  // namespace gvla

template <>
struct std::is_error_code_enum<gvla::backend_errc> : std::true_type {};

namespace gvla {

#if GVLA_HEADER_BODIES
GVLA_INLINE result<void> completion_options::validate() const
{
  if (temperature && !(std::isfinite(*temperature) && *temperature >= 0.0))
    return setting_error(backend_errc::invalid_settings, "completion_options::temperature", "must be finite and >= 0",
                         *temperature);
  if (max_tokens && *max_tokens < 1)
    return setting_error(backend_errc::invalid_settings, "completion_options::max_tokens", "must be >= 1", *max_tokens);
  for (std::size_t i = 0; i < stop.size(); ++i)
    if (stop[i].empty())
      return setting_error(backend_errc::invalid_settings, "completion_options::stop[" + std::to_string(i) + "]",
                           "must not be empty", stop[i]);
  switch (constraint.type) {
    case output_constraint::kind::none: break;
    case output_constraint::kind::gbnf:
    case output_constraint::kind::json_schema:
      if (constraint.text.empty())
        return setting_error(backend_errc::invalid_settings, "completion_options::constraint.text",
                             "must not be empty for a grammar or schema constraint", constraint.text);
      break;
    default:
      return setting_error(backend_errc::invalid_settings, "completion_options::constraint.type",
                           "must be none, gbnf or json_schema", constraint.type);
  }
  return {};
}
#endif

/// @brief A chat model.
///
/// Requirements, for `const L& llm`, `std::span<const chat_message> msgs`,
/// `const completion_options& opt`:
///  1. `llm.complete(msgs, opt)` returns `result<completion>` (convertible).
///  2. A transport or server failure is an error (a `backend_errc` code), never an
///     exception and never an empty completion with `finish_reason::stop`.
///  3. A completion cut by the token limit has `finish == finish_reason::length`.
///  4. `opt.constraint` may be ignored by backends that cannot honour it; the
///     planner always parses and validates the answer anyway.
///
/// Semantics the syntax cannot state: `complete` is const, and callable
/// concurrently from several threads unless the backend documents otherwise
/// (the pipeline runs its plan branch concurrently with the grasp branch only, so a
/// single-threaded backend is fine for one pipeline). The backend does not keep
/// references to `msgs` after returning.
template <class L>
concept llm_backend = requires(const L& llm, std::span<const chat_message> msgs, const completion_options& opt) {
  { llm.complete(msgs, opt) } -> std::convertible_to<result<completion>>;
};

}  // namespace gvla
