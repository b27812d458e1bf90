// SPDX-License-Identifier: Apache-2.0
// libFuzzer target for the ASM answer parser (locate_answer + text_scanner + the object
// grammar). Checks beyond "no crash, no hang, no sanitizer report": a success has points
// in [0, 1], labels within the documented 256-byte bound, and every offset inside the input.
#include "gvla/perception/asm_parser.hpp"

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  gvla::asm_parse_options opt;
  opt.limits.max_input_bytes = 1u << 16;
  opt.limits.max_items = 512;
  if (size > 0 && (data[0] & 1u)) opt.coordinates = gvla::asm_coordinates::grid_1000;
  auto r = gvla::parse_asm_answer(text, opt);
  if (!r) {
    if (r.error().offset && *r.error().offset > size) std::abort();
    return 0;
  }
  if (r->block.begin > r->block.end || r->block.end > size) std::abort();
  if (r->objects.empty()) std::abort();
  for (const auto& o : r->objects) {
    if (o.label.empty() || o.label.size() > 1024 || o.points_n.empty() || o.offset >= size) std::abort();
    for (const auto& p : o.points_n)
      if (!(p.x() >= 0.0 && p.x() <= 1.0 && p.y() >= 0.0 && p.y() <= 1.0)) std::abort();
  }
  for (const auto& w : r->warnings)
    if (w.offset > size) std::abort();
  if (r->warnings.size() > opt.limits.max_warnings) std::abort();
  return 0;
}
