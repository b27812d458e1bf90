// SPDX-License-Identifier: Apache-2.0
// libFuzzer: parse_judge on arbitrary bytes never crashes, hangs or reads out of bounds,
// and a success always carries a non-empty reason and in-range warning offsets.
#include "gvla/knowledge/judge.hpp"

#include <cstdint>
#include <cstdlib>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto r = gvla::parse_judge(text);
  if (r) {
    if (r->verdict.thoughts.empty()) std::abort();
    for (const auto& w : r->warnings)
      if (w.offset > size) std::abort();
  } else if (r.error().offset && *r.error().offset > size) {
    std::abort();
  }
  return 0;
}
