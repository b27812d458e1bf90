// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Whole-file reading and writing for the io readers, with a size limit.
///
/// Every reader in `gvla/io/` loads its file with `read_file_bytes` and then decodes
/// from memory, so each format has a `decode_*`/`parse_*` entry point over bytes (for
/// tests and fuzzing) and a `read_*` entry point over a path. Errors:
///  - `core_errc::io_error` when the file cannot be opened or read (or written);
///  - `core_errc::too_large` when it is larger than `max_file_bytes`.
///
/// Thread-safe: no shared state.

#include "gvla/core/result.hpp"

#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <sys/stat.h>

namespace gvla::io {

/// @brief Largest file any gvla reader loads: 1 GiB (`core_errc::too_large` above).
inline constexpr std::uint64_t max_file_bytes = std::uint64_t{1} << 30;

/// @brief Largest decoded pixel buffer a reader allocates: 1 GiB (`core_errc::too_large` above).
/// A 32768 x 32768 RGB image would need 3 GiB; such sizes are refused before decoding.
inline constexpr std::uint64_t max_decoded_bytes = std::uint64_t{1} << 30;

/// @brief The whole file as bytes.
/// @param[in] path the file to read.
/// @param[in] limit largest accepted size in bytes (default `max_file_bytes`).
/// @return the bytes; `core_errc::io_error` (cannot open / read) or `too_large`.
[[nodiscard]] inline result<std::vector<std::uint8_t>> read_file_bytes(const std::filesystem::path& path,
                                                                     std::uint64_t limit = max_file_bytes) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return make_error(core_errc::io_error, "cannot open '" + path.string() + "': " + std::strerror(errno));
  struct closer {
    std::FILE* f;
    ~closer() { std::fclose(f); }
  } guard{f};
  // A regular file's size is checked before reading (pipes and devices are read up to the limit).
  struct stat st{};
  if (::fstat(::fileno(f), &st) == 0) {
    if (S_ISDIR(st.st_mode)) return make_error(core_errc::io_error, "'" + path.string() + "' is a directory");
    if (S_ISREG(st.st_mode) && static_cast<std::uint64_t>(st.st_size) > limit)
      return make_error(core_errc::too_large, "'" + path.string() + "' is larger than " + std::to_string(limit) + " bytes");
  }
  std::vector<std::uint8_t> bytes;
  std::uint8_t chunk[1 << 16];
  for (;;) {
    const std::size_t n = std::fread(chunk, 1, sizeof chunk, f);
    if (n > 0) {
      if (bytes.size() + n > limit)
        return make_error(core_errc::too_large,
                          "'" + path.string() + "' is larger than " + std::to_string(limit) + " bytes");
      bytes.insert(bytes.end(), chunk, chunk + n);
    }
    if (n < sizeof chunk) {
      if (std::ferror(f)) return make_error(core_errc::io_error, "cannot read '" + path.string() + "'");
      break;
    }
  }
  return bytes;
}

/// @brief `r`, its error's message led by the file's name (`'path': ...`): the decoders see
/// bytes only, so each `read_*` entry point names the file it read. The code, offset and
/// index are kept.
template <class T>
[[nodiscard]] result<T> in_file(result<T> r, const std::filesystem::path& path) {
  if (!r) r.error().message = "'" + path.string() + "': " + r.error().message;
  return r;
}

/// @brief Writes `bytes` to `path` (replacing it).
/// @return `core_errc::io_error` when the file cannot be created or fully written.
[[nodiscard]] inline result<void> write_file_bytes(const std::filesystem::path& path,
                                                   std::span<const std::uint8_t> bytes) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return make_error(core_errc::io_error, "cannot create '" + path.string() + "': " + std::strerror(errno));
  const std::size_t n = bytes.empty() ? 0 : std::fwrite(bytes.data(), 1, bytes.size(), f);
  const bool close_ok = std::fclose(f) == 0;
  if (n != bytes.size() || !close_ok)
    return make_error(core_errc::io_error, "cannot write '" + path.string() + "'");
  return {};
}

/// @brief Text overload of `write_file_bytes`.
[[nodiscard]] inline result<void> write_file_text(const std::filesystem::path& path, std::string_view text) {
  return write_file_bytes(path, std::span<const std::uint8_t>(reinterpret_cast<const std::uint8_t*>(text.data()),
                                                              text.size()));
}

namespace detail {

/// @brief Little-endian loads and stores (independent of the host byte order).
[[nodiscard]] inline std::uint16_t load_le16(const std::uint8_t* p) noexcept {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
[[nodiscard]] inline std::uint32_t load_le32(const std::uint8_t* p) noexcept {
  return std::uint32_t{p[0]} | (std::uint32_t{p[1]} << 8) | (std::uint32_t{p[2]} << 16) | (std::uint32_t{p[3]} << 24);
}
[[nodiscard]] inline std::uint64_t load_le64(const std::uint8_t* p) noexcept {
  return std::uint64_t{load_le32(p)} | (std::uint64_t{load_le32(p + 4)} << 32);
}
[[nodiscard]] inline std::uint32_t load_be32(const std::uint8_t* p) noexcept {
  return (std::uint32_t{p[0]} << 24) | (std::uint32_t{p[1]} << 16) | (std::uint32_t{p[2]} << 8) | std::uint32_t{p[3]};
}
[[nodiscard]] inline float load_le_f32(const std::uint8_t* p) noexcept {
  const std::uint32_t u = load_le32(p);
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}
[[nodiscard]] inline double load_le_f64(const std::uint8_t* p) noexcept {
  const std::uint64_t u = load_le64(p);
  double d;
  std::memcpy(&d, &u, 8);
  return d;
}
inline void store_le16(std::vector<std::uint8_t>& out, std::uint16_t v) {
  out.push_back(static_cast<std::uint8_t>(v));
  out.push_back(static_cast<std::uint8_t>(v >> 8));
}
inline void store_le32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
inline void store_be32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int i = 3; i >= 0; --i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
inline void store_le_f32(std::vector<std::uint8_t>& out, float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  store_le32(out, u);
}

}  // namespace detail

}  // namespace gvla::io
