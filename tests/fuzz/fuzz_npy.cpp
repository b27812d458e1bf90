// SPDX-License-Identifier: Apache-2.0
// libFuzzer target: .npy header parsing and float32 / uint16 decoding.
#include "gvla/io/depth_file.hpp"

#include <cstddef>
#include <cstdint>
#include <span>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  if (auto h = gvla::io::parse_npy_header(bytes)) {
    if (h->data_offset > size) __builtin_trap();
  }
  if (auto f = gvla::io::decode_npy_f32(bytes)) {
    if (f->storage().size() * 4 > size) __builtin_trap();  // never more data than the file holds
  }
  if (auto u = gvla::io::decode_npy_u16(bytes)) {
    if (u->storage().size() * 2 > size) __builtin_trap();
  }
  if (auto r = gvla::io::decode_depth_f32_raw(bytes, 3, 2)) {
    if (r->storage().size() != 6) __builtin_trap();
  }
  return 0;
}
