// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `scripted_llm`: a deterministic fake `llm_backend` for tests and examples.
///
/// It answers with the completions (or errors) it was given, in order, and records
/// every request it got (messages and options). When the script runs out it answers
/// `backend_errc::internal` ("script exhausted"), never an empty completion.
///
/// Example:
/// @code
///   gvla::scripted_llm llm;
///   llm.then_text("<ans>[(0.1, 0.2, 0.3)]</ans>")
///      .then_error(gvla::backend_errc::timeout, "no answer in 30 s");
///   auto c = llm.complete(messages, {});          // the first answer
///   assert(llm.requests().size() == 1);
/// @endcode
///
/// Thread-safety: `complete` is const and may be called from several threads; the
/// script position and the request log are guarded by a mutex (answers are handed
/// out in call order). The configuration calls (`then*`, `clear`) are not to be used
/// concurrently with `complete`.

#include "gvla/core/result.hpp"
#include "gvla/llm/concepts.hpp"

#include <cstddef>
#include <cstdint>
#include <mutex>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace gvla {

/// @brief One request a `scripted_llm` received (copied; the backend keeps no references).
struct scripted_request {
  std::vector<chat_message> messages;
  completion_options options;
};

class scripted_llm {
 public:
  scripted_llm() = default;
  /// @brief A backend that answers `script[0]`, `script[1]`, ... in order.
  explicit scripted_llm(std::vector<result<completion>> script) : script_(std::move(script)) {}

  scripted_llm(const scripted_llm& o) {
    std::scoped_lock lock(o.mutex_);
    script_ = o.script_;
    next_ = o.next_;
    requests_ = o.requests_;
  }
  scripted_llm& operator=(const scripted_llm& o) {
    if (this != &o) {
      std::scoped_lock lock(mutex_, o.mutex_);
      script_ = o.script_;
      next_ = o.next_;
      requests_ = o.requests_;
    }
    return *this;
  }

  /// @brief Appends a completion to the script.
  scripted_llm& then(completion c) {
    script_.emplace_back(std::move(c));
    return *this;
  }
  /// @brief Appends a completion with `text`, optional separate `reasoning`, and `finish`.
  scripted_llm& then_text(std::string text, finish_reason finish = finish_reason::stop, std::string reasoning = {}) {
    completion c;
    c.text = std::move(text);
    c.reasoning = std::move(reasoning);
    c.finish = finish;
    c.usage.completion_tokens = static_cast<std::int64_t>((c.text.size() + c.reasoning.size()) / 4);
    return then(std::move(c));
  }
  /// @brief Appends a backend failure (network, refusal, ...).
  scripted_llm& then_error(backend_errc code, std::string message = {}) {
    script_.emplace_back(make_error(code, std::move(message)));
    return *this;
  }

  /// @brief The next scripted answer; records the request.
  /// @return the scripted completion or error; `backend_errc::internal` when the script is exhausted.
  [[nodiscard]] result<completion> complete(std::span<const chat_message> messages,
                                            const completion_options& options) const {
    std::scoped_lock lock(mutex_);
    requests_.push_back(scripted_request{std::vector<chat_message>(messages.begin(), messages.end()), options});
    if (next_ >= script_.size())
      return make_error(backend_errc::internal,
                        "scripted backend exhausted after " + std::to_string(script_.size()) + " answers");
    return script_[next_++];
  }

  /// @brief The requests received so far, in order (a copy, safe to keep).
  [[nodiscard]] std::vector<scripted_request> requests() const {
    std::scoped_lock lock(mutex_);
    return requests_;
  }
  /// @brief Number of `complete` calls so far.
  [[nodiscard]] std::size_t calls() const {
    std::scoped_lock lock(mutex_);
    return requests_.size();
  }
  /// @brief Scripted answers not yet handed out.
  [[nodiscard]] std::size_t remaining() const {
    std::scoped_lock lock(mutex_);
    return script_.size() - next_;
  }
  /// @brief Rewinds to the first answer and forgets the recorded requests (the script is kept).
  void rewind() {
    std::scoped_lock lock(mutex_);
    next_ = 0;
    requests_.clear();
  }
  /// @brief Drops the script and the recorded requests.
  void clear() {
    std::scoped_lock lock(mutex_);
    script_.clear();
    next_ = 0;
    requests_.clear();
  }

 private:
  std::vector<result<completion>> script_;
  mutable std::size_t next_{0};
  mutable std::vector<scripted_request> requests_;
  mutable std::mutex mutex_;
};

static_assert(llm_backend<scripted_llm>, "scripted_llm must model llm_backend");

}  // namespace gvla
