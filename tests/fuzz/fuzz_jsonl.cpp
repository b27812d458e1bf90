// SPDX-License-Identifier: Apache-2.0
// libFuzzer: the JSONL loader on arbitrary bytes never crashes or hangs; every loaded
// item is valid, ids are unique, issue line numbers are in range, and a loaded item
// round-trips through its serialised line.
#include "gvla/knowledge/jsonl.hpp"

#include <cstdint>
#include <cstdlib>
#include <set>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto r = gvla::parse_jsonl(text);
  if (!r) return 0;
  std::set<std::string> ids;
  for (const auto& it : r->items) {
    if (!gvla::validate_item(it)) std::abort();
    if (!ids.insert(it.id).second) std::abort();
    const auto line = gvla::item_to_json_line(it);
    auto back = gvla::item_from_json_line(std::string_view(line).substr(0, line.size() - 1));
    if (!back || !(*back == it)) std::abort();
  }
  for (const auto& e : r->issues)
    if (!e.index || *e.index > r->lines || !e.offset || *e.offset > size) std::abort();
  if (r->valid_bytes > size) std::abort();
  return 0;
}
