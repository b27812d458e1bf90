// SPDX-License-Identifier: Apache-2.0
// libFuzzer: the bounded JSON reader on arbitrary bytes never crashes, hangs or recurses;
// what it accepts is what nlohmann accepts (within the limits), has no member name twice in
// one object, and dumps back to the same document; what it refuses as bad_format nlohmann
// refuses too, or holds a repeated name (checked independently, through nlohmann's parse
// callback); every error has a code and an offset inside the text.
#include "gvla/text/json_reader.hpp"

#include <cstdint>
#include <cstdlib>
#include <set>
#include <string>
#include <vector>

namespace {

// Whether some object of a valid document names a member twice, from nlohmann's own parse.
bool repeats_a_name(std::string_view text) {
  using json = nlohmann::json;
  std::vector<std::set<std::string>> open;
  bool repeated = false;
  const json::parser_callback_t cb = [&](int, json::parse_event_t ev, json& parsed) {
    if (ev == json::parse_event_t::object_start) open.emplace_back();
    else if (ev == json::parse_event_t::object_end && !open.empty()) open.pop_back();
    else if (ev == json::parse_event_t::key && !open.empty() && !open.back().insert(parsed.get<std::string>()).second)
      repeated = true;
    return true;
  };
  static_cast<void>(json::parse(text, cb, /*allow_exceptions=*/false));
  return repeated;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  gvla::text::json_limits lim;
  lim.max_depth = 32;
  lim.max_values = 4096;
  auto j = gvla::text::read_json(text, lim);
  if (!j) {
    if (!j.error().offset || *j.error().offset > size) std::abort();
    if (j.error().code != gvla::core_errc::bad_format && j.error().code != gvla::core_errc::too_large) std::abort();
    // A bad_format within the limits is a syntax error for nlohmann too, or a repeated name
    // (and then the offset is at a quote).
    if (j.error().code == gvla::core_errc::bad_format && nlohmann::json::accept(text)) {
      if (!repeats_a_name(text)) std::abort();
      if (*j.error().offset >= size || text[*j.error().offset] != '"') std::abort();
    }
    return 0;
  }
  if (!nlohmann::json::accept(text) || repeats_a_name(text)) std::abort();
  const auto again = gvla::text::read_json(j->dump(), lim);
  if (!again || *again != *j) std::abort();
  return 0;
}
