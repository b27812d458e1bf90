// SPDX-License-Identifier: Apache-2.0
// libFuzzer target for the 3DAgent path parser (locate_answer + the canonical fast path +
// the tolerant scanner path) and the JSON path answer parser. Beyond "no crash, no hang,
// no sanitizer report": a success has at least one step, finite coordinates, at most
// max_items steps, offsets inside the input, and at most max_warnings warnings; the
// canonical re-rendering of a parsed path parses to a path of the same shape (strictly
// when it fits the canonical form's bounds); a strict success is a tolerant success of
// the same steps; an error's offset is inside the input.
#include "gvla/planning/grammar.hpp"
#include "gvla/planning/path_parser.hpp"
#include "gvla/planning/validator.hpp"

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  gvla::path_parse_settings st;
  st.limits.max_input_bytes = 1u << 16;
  st.limits.max_items = 256;
  st.limits.max_warnings = 64;
  st.strict = size > 0 && (data[size - 1] & 1u);
  auto check_error = [&](const gvla::error& e) {
    if (e.offset && *e.offset > size) std::abort();
    if (e.message.empty()) std::abort();
  };
  auto r = gvla::parse_path(text, st);
  if (!r) {
    check_error(r.error());
  } else {
    if (r->steps.empty() || r->steps.size() > st.limits.max_items) std::abort();
    if (r->block.begin > r->block.end || r->block.end > size) std::abort();
    if (r->warnings.size() > st.limits.max_warnings) std::abort();
    if (st.strict && !r->warnings.empty()) std::abort();
    for (const auto& w : r->warnings)
      if (w.offset > size) std::abort();
    for (const auto& s : r->steps) {
      if (s.offset >= size) std::abort();
      if (s.is_point() && !s.p_unit.allFinite()) std::abort();
    }
    // The canonical re-rendering is strict when the path fits the canonical form's bounds.
    gvla::path_parse_settings strict;
    strict.strict = gvla::point_count(r->steps) >= 1 && gvla::point_count(r->steps) <= strict.form.max_points;
    std::size_t run = 0;
    for (const auto& s : r->steps) {
      run = s.is_point() ? 0 : run + 1;
      if (run > strict.form.max_action_run) strict.strict = false;
    }
    const std::string canonical = gvla::to_answer_text(r->steps);
    auto again = gvla::parse_path(canonical, strict);
    if (!again || again->steps.size() != r->steps.size()) std::abort();
    for (std::size_t i = 0; i < r->steps.size(); ++i)
      if (again->steps[i].type != r->steps[i].type) std::abort();
    const auto ws = *gvla::workspace::create({0, 0, 0}, {1, 1, 1});
    const auto v = gvla::validate_path(r->steps, ws);
    for (const auto& f : v.findings)
      if (f.step > r->steps.size()) std::abort();
  }
  if (st.strict && r) {
    gvla::path_parse_settings loose = st;
    loose.strict = false;
    auto t = gvla::parse_path(text, loose);
    if (!t || t->steps.size() != r->steps.size()) std::abort();
  }
  auto j = gvla::parse_path_json(text, st);
  if (!j) check_error(j.error());
  else if (j->steps.empty() || j->steps.size() > st.limits.max_items) std::abort();
  return 0;
}
