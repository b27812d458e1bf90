// SPDX-License-Identifier: Apache-2.0
// libFuzzer: candidates JSON of arbitrary bytes (gvla::io::parse_candidates_json): candidates
// or a too_large / bad_format error, never an exception, a crash or UB; the error of a
// text the bounded reader refuses carries a byte offset inside the text.
#include "gvla/io/grasp_files.hpp"

#include <cstdint>
#include <cstdlib>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto r = gvla::io::parse_candidates_json(text);
  if (!r) {
    const auto& e = r.error();
    if (e.code != gvla::make_error_code(gvla::core_errc::bad_format) &&
        e.code != gvla::make_error_code(gvla::core_errc::too_large))
      std::abort();
    if (e.message.empty()) std::abort();
    if (e.offset && *e.offset > size) std::abort();
    return 0;
  }
  // A candidate is at least {"T":[[0,0,0,0],[0,0,0,0],[0,0,0,0],[0,0,0,0]],"width":0}: 56 bytes.
  if (r->candidates.size() * 56 > size) std::abort();
  return 0;
}
