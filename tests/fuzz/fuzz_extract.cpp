// SPDX-License-Identifier: Apache-2.0
// libFuzzer: parse_extraction on arbitrary bytes never crashes or hangs; a success has
// 1..3 items with every field non-empty and offsets inside the text.
#include "gvla/knowledge/extract.hpp"

#include <cstdint>
#include <cstdlib>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto r = gvla::parse_extraction(text, 3);
  if (r) {
    if (r->items.empty() || r->items.size() > 3) std::abort();
    for (const auto& it : r->items)
      if (it.title.empty() || it.description.empty() || it.content.empty() || it.offset >= size) std::abort();
  } else if (r.error().offset && *r.error().offset > size) {
    std::abort();
  }
  return 0;
}
