// SPDX-License-Identifier: Apache-2.0
// libFuzzer: episode documents and dataset indexes of arbitrary bytes: a demonstration or
// a bad_format / too_large error, never an exception; an accepted episode round-trips.
#include "gvla/pipeline/episode.hpp"

#include <cstdint>
#include <cstdlib>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto idx = gvla::detail::index_entries(text, "index");
  if (idx && !idx->is_array()) std::abort();
  auto j = gvla::text::read_json(text, gvla::detail::episode_json_limits(), "episode");
  if (!j) return 0;
  auto d = gvla::demonstration_from_json(*j);
  if (!d) {
    if (d.error().code != gvla::core_errc::bad_format) std::abort();
    return 0;
  }
  auto back = gvla::demonstration_from_json(gvla::to_json(*d));
  if (!back || back->waypoints.size() != d->waypoints.size() || back->objects.size() != d->objects.size() ||
      back->instruction != d->instruction)
    std::abort();
  return 0;
}
