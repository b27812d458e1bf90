// SPDX-License-Identifier: Apache-2.0
// libFuzzer: record/replay tapes of arbitrary bytes: a tape or a bad_format error, and every
// record replayed through every decoder (completion, segments, candidates, locator answer,
// scored masks) gives a value or backend_errc::bad_response, never an exception.
#include "gvla/backends/record_replay.hpp"

#include <cstdint>
#include <cstdlib>

namespace {

template <class R>
void check(const R& r) {
  if (!r && (r.error().code != gvla::backend_errc::bad_response || r.error().message.empty())) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto t = gvla::tape::from_text(text);
  if (!t) {
    if (t.error().code != gvla::core_errc::bad_format || !t.error().index) std::abort();
    return 0;
  }
  for (const auto& [k, count] : (*t)->keys())
    for (std::size_t i = 0; i < count; ++i) {
      auto j = (*t)->next(k.first, k.second);
      if (!j) {
        if (j.error().message.empty() && j.error().code != gvla::backend_errc::internal) std::abort();
        continue;
      }
      check(gvla::detail::completion_from_json(*j));
      check(gvla::detail::segments_from_json(*j));
      check(gvla::detail::candidates_from_json(*j));
      check(gvla::detail::location_from_json(*j));
      check(gvla::detail::scored_masks_from_json(*j));
    }
  if ((*t)->next("llm", "never").error().code != gvla::backend_errc::not_recorded) std::abort();
  return 0;
}
