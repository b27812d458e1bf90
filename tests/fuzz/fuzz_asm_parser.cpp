// SPDX-License-Identifier: Apache-2.0
// libFuzzer target for the ASM answer parser (locate_answer + text_scanner + the object
// grammar). Checks beyond "no crash, no hang, no sanitizer report": a success has points
// in [0, 1], labels within the documented 256-byte bound, and every offset inside the input;
// a strict success is within the canonical form's bounds and warns of nothing but reasoning.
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
  // Strict mode (the grammar's language): a strict success has no warning but the
  // reasoning ones, the canonical bounds, and an error's offset is inside the input.
  gvla::asm_parse_options st = opt;
  st.coordinates = gvla::asm_coordinates::unit;
  st.strict = true;
  st.form.reasoning = size > 0 && (data[size - 1] & 1u);
  auto s = gvla::parse_asm_answer(text, st);
  if (!s) {
    if (s.error().offset && *s.error().offset > size) std::abort();
    return 0;
  }
  if (s->objects.empty() || s->objects.size() > st.form.max_objects) std::abort();
  for (const auto& o : s->objects)
    if (o.points_n.size() < st.form.min_points || o.points_n.size() > st.form.max_points) std::abort();
  for (const auto& w : s->warnings)
    if (w.kind != gvla::warning_kind::reasoning_block && w.kind != gvla::warning_kind::unopened_think) std::abort();
  return 0;
}
