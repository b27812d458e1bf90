// SPDX-License-Identifier: Apache-2.0
// Compile-only tests of the llm_backend concept: positive models and near misses.
#include "gvla/backends/scripted_llm.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/planning/planner.hpp"

#include <span>
#include <vector>

namespace {

using gvla::chat_message;
using gvla::completion;
using gvla::completion_options;
using gvla::result;

struct minimal_llm {
  [[nodiscard]] result<completion> complete(std::span<const chat_message>, const completion_options&) const {
    return completion{};
  }
};

// Generic over the message range: still a model.
struct template_llm {
  template <class Msgs>
  result<completion> complete(const Msgs&, const completion_options&) const {
    return completion{};
  }
};

// Returns a type convertible to the result: still a model.
struct convertible_completion {
  operator result<completion>() const { return completion{}; }
};
struct converting_llm {
  convertible_completion complete(std::span<const chat_message>, const completion_options&) const { return {}; }
};
// Returns a bare completion (it converts to the result): a model, though one that can
// never report a failure.
struct bare_completion_llm {
  completion complete(std::span<const chat_message>, const completion_options&) const { return {}; }
};

// Near misses.
struct non_const_llm {  // complete is not const
  result<completion> complete(std::span<const chat_message>, const completion_options&) { return completion{}; }
};
struct text_llm {  // returns a bare string
  std::string complete(std::span<const chat_message>, const completion_options&) const { return {}; }
};
struct no_options_llm {  // does not take the options
  result<completion> complete(std::span<const chat_message>) const { return completion{}; }
};
struct mutable_span_llm {  // wants mutable messages
  result<completion> complete(std::span<chat_message>, const completion_options&) const { return completion{}; }
};
struct string_prompt_llm {  // a plain prompt string instead of chat messages
  result<completion> complete(const std::string&, const completion_options&) const { return completion{}; }
};
struct named_wrong {  // the right signature under another name
  result<completion> generate(std::span<const chat_message>, const completion_options&) const { return completion{}; }
};

static_assert(gvla::llm_backend<minimal_llm>);
static_assert(gvla::llm_backend<template_llm>);
static_assert(gvla::llm_backend<converting_llm>);
static_assert(gvla::llm_backend<bare_completion_llm>);
static_assert(gvla::llm_backend<gvla::scripted_llm>);
static_assert(!gvla::llm_backend<non_const_llm>);
static_assert(!gvla::llm_backend<text_llm>);
static_assert(!gvla::llm_backend<no_options_llm>);
static_assert(!gvla::llm_backend<mutable_span_llm>);
static_assert(!gvla::llm_backend<string_prompt_llm>);
static_assert(!gvla::llm_backend<named_wrong>);
static_assert(!gvla::llm_backend<int>);

// The planner accepts every model.
[[maybe_unused]] gvla::planner<minimal_llm> p1;
[[maybe_unused]] gvla::planner<gvla::scripted_llm> p2;

// The path and error types are what the documentation says.
static_assert(std::is_error_code_enum_v<gvla::planning_errc>);
static_assert(gvla::vocabulary::action_names.size() == 3);
static_assert(gvla::to_string(gvla::gripper_action::close_gripper) == "Close Gripper");

}  // namespace
