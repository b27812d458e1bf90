// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief PNG readers and writers: RGB8 colour, 8-bit gray (masks, labels), 16-bit gray
/// (depth in sensor units, uint16 labels). Part of the `gvla::io` target.
///
/// Decoding uses Debian's compiled stb_image (`libstb`); gvla never defines
/// `STB_IMAGE_IMPLEMENTATION`. Before stb sees a byte, gvla walks the PNG chunk list
/// itself: the signature, an `IHDR` first, every chunk's length inside the file and its
/// CRC-32, at least one `IDAT`, and a final `IEND`. So a truncated or corrupted file is
/// `core_errc::bad_format`, never a partially decoded image.
///
/// **No silent conversions.** Each reader accepts exactly the PNG pixel formats it
/// documents. An 8-bit PNG where 16-bit depth is expected (or the reverse), colour where
/// gray is expected, or alpha where RGB is expected, is `core_errc::bad_format` naming what
/// the file holds. RGBA and gray sources are accepted as RGB only when the caller opts in
/// with `png_rgb_options`.
///
/// Errors of every reader: `io_error` (cannot open / read), `bad_format` (not a PNG,
/// truncated, bad CRC, wrong bit depth or colour type, undecodable), `too_large` (a side
/// above `gvla::max_image_side`, or a decoded size above `io::max_decoded_bytes`, or a file
/// above `io::max_file_bytes`).
///
/// Thread-safety: the readers and writers share no state and may run concurrently (stb's
/// failure text is thread-local; gvla never changes stb's global settings).

#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/io/file.hpp"

#include <stb_image.h>
#include <stb_image_write.h>

#include <algorithm>
#include <array>
#include <climits>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

namespace gvla::io {

/// @brief What a PNG's `IHDR` says.
struct png_info {
  int width{0};
  int height{0};
  int bit_depth{0};   ///< 1, 2, 4, 8 or 16 bits per sample
  int color_type{0};  ///< PNG colour type: 0 gray, 2 RGB, 3 palette, 4 gray + alpha, 6 RGBA
  bool interlaced{false};

  /// @brief Samples per pixel of the stored format (palette counts as 1).
  [[nodiscard]] constexpr int channels() const noexcept {
    switch (color_type) {
      case 0: return 1;
      case 2: return 3;
      case 3: return 1;
      case 4: return 2;
      case 6: return 4;
      default: return 0;
    }
  }
  /// @brief "8-bit RGB", "16-bit gray", ... for error messages.
  [[nodiscard]] std::string describe() const {
    const char* kind = color_type == 0   ? "gray"
                       : color_type == 2 ? "RGB"
                       : color_type == 3 ? "palette"
                       : color_type == 4 ? "gray+alpha"
                                         : "RGBA";
    return std::to_string(bit_depth) + "-bit " + kind;
  }
};

/// @brief Opt-in conversions for `read_png_rgb8`. Both are off by default: an RGBA or gray
/// PNG given as colour is then `core_errc::bad_format`.
struct png_rgb_options {
  bool drop_alpha{false};   ///< accept RGBA (and gray + alpha with `expand_gray`): the alpha channel is discarded
  bool expand_gray{false};  ///< accept 8-bit gray: each pixel becomes (g, g, g)

  /// @brief Always nothing: both fields are flags and every combination is valid. It is
  /// here so that every options struct of the library answers `validate()` (core_errc
  /// would be its code).
  [[nodiscard]] result<void> validate() const { return {}; }
};

namespace detail {

inline constexpr std::array<std::uint8_t, 8> png_signature{0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};

/// @brief CRC-32 (ISO-HDLC, as PNG uses), table-driven.
[[nodiscard]] inline std::uint32_t crc32(const std::uint8_t* p, std::size_t n,
                                         std::uint32_t crc = 0xFFFFFFFFu) noexcept {
  static constexpr auto table = [] {
    std::array<std::uint32_t, 256> t{};
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  for (std::size_t i = 0; i < n; ++i) crc = table[(crc ^ p[i]) & 0xFFu] ^ (crc >> 8);
  return crc;
}

/// @brief Walks and checks the chunk list (see the file doc) and returns the IHDR fields.
[[nodiscard]] inline result<png_info> check_png(std::span<const std::uint8_t> bytes) {
  if (bytes.size() < 8 || std::memcmp(bytes.data(), png_signature.data(), 8) != 0)
    return make_error(core_errc::bad_format, "not a PNG file (bad signature)", 0);
  if (bytes.size() > static_cast<std::size_t>(INT_MAX))
    return make_error(core_errc::too_large, "PNG data larger than 2 GiB");
  png_info info;
  std::size_t pos = 8;
  bool seen_ihdr = false, seen_idat = false;
  for (;;) {
    if (bytes.size() - pos < 12)
      return make_error(core_errc::bad_format, "PNG truncated: chunk header or IEND missing", pos);
    const std::uint32_t len = load_be32(bytes.data() + pos);
    if (len > 0x7FFFFFFFu || len > bytes.size() - pos - 12)
      return make_error(core_errc::bad_format, "PNG truncated: a chunk runs past the end of the file", pos);
    const std::uint8_t* type = bytes.data() + pos + 4;
    const std::uint8_t* data = type + 4;
    const std::uint32_t crc_stored = load_be32(data + len);
    const std::uint32_t crc = crc32(type, std::size_t{len} + 4) ^ 0xFFFFFFFFu;
    if (crc != crc_stored) return make_error(core_errc::bad_format, "PNG chunk CRC mismatch (corrupted file)", pos);
    const bool is_ihdr = std::memcmp(type, "IHDR", 4) == 0;
    if (!seen_ihdr) {
      if (!is_ihdr || len != 13) return make_error(core_errc::bad_format, "PNG does not start with a valid IHDR", pos);
      const std::uint32_t w = load_be32(data), h = load_be32(data + 4);
      info.bit_depth = data[8];
      info.color_type = data[9];
      info.interlaced = data[12] != 0;
      if (w == 0 || h == 0 || w > 0x7FFFFFFFu || h > 0x7FFFFFFFu)
        return make_error(core_errc::bad_format, "PNG IHDR has an invalid size", pos + 8);
      if (w > static_cast<std::uint32_t>(max_image_side) || h > static_cast<std::uint32_t>(max_image_side))
        return make_error(core_errc::too_large, "PNG is " + std::to_string(w) + "x" + std::to_string(h) +
                                                    ", above gvla::max_image_side");
      info.width = static_cast<int>(w);
      info.height = static_cast<int>(h);
      const int bd = info.bit_depth, ct = info.color_type;
      const bool ok = (ct == 0 && (bd == 1 || bd == 2 || bd == 4 || bd == 8 || bd == 16)) ||
                      (ct == 3 && (bd == 1 || bd == 2 || bd == 4 || bd == 8)) ||
                      ((ct == 2 || ct == 4 || ct == 6) && (bd == 8 || bd == 16));
      if (!ok || data[10] != 0 || data[11] != 0 || data[12] > 1)
        return make_error(core_errc::bad_format, "PNG IHDR has an invalid bit depth / colour type / method", pos + 8);
      seen_ihdr = true;
    } else if (is_ihdr) {
      return make_error(core_errc::bad_format, "PNG has a second IHDR", pos);
    } else if (std::memcmp(type, "IDAT", 4) == 0) {
      seen_idat = true;
    } else if (std::memcmp(type, "IEND", 4) == 0) {
      if (!seen_idat) return make_error(core_errc::bad_format, "PNG has no image data (IDAT)", pos);
      return info;
    }
    pos += std::size_t{len} + 12;
  }
}

struct stbi_deleter {
  void operator()(void* p) const noexcept { stbi_image_free(p); }
};

/// @brief Decodes with stb into `T` pixels of `channels` samples, after the checks.
template <class Sample>
[[nodiscard]] result<std::vector<Sample>> stb_decode(std::span<const std::uint8_t> bytes, const png_info& info,
                                                     int channels) {
  int w = 0, h = 0, comp = 0;
  void* raw = nullptr;
  if constexpr (sizeof(Sample) == 2)
    raw = stbi_load_16_from_memory(bytes.data(), static_cast<int>(bytes.size()), &w, &h, &comp, channels);
  else
    raw = stbi_load_from_memory(bytes.data(), static_cast<int>(bytes.size()), &w, &h, &comp, channels);
  std::unique_ptr<void, stbi_deleter> guard(raw);
  if (!raw) {
    const char* why = stbi_failure_reason();
    return make_error(core_errc::bad_format, std::string("PNG could not be decoded: ") + (why ? why : "unknown"));
  }
  if (w != info.width || h != info.height)
    return make_error(core_errc::bad_format, "PNG decoder disagrees with IHDR about the size");
  const std::size_t n = static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * static_cast<std::size_t>(channels);
  std::vector<Sample> out(n);
  std::memcpy(out.data(), raw, n * sizeof(Sample));
  return out;
}

[[nodiscard]] inline result<void> check_decoded_size(const png_info& info, std::size_t bytes_per_pixel) {
  const std::uint64_t need = std::uint64_t(info.width) * std::uint64_t(info.height) * bytes_per_pixel;
  if (need > max_decoded_bytes)
    return make_error(core_errc::too_large, "decoded PNG would need " + std::to_string(need) +
                                                " bytes, above io::max_decoded_bytes");
  return {};
}

}  // namespace detail

/// @brief The `IHDR` of PNG data, after checking the whole chunk list (see the file doc).
/// @return `bad_format` / `too_large` as in the file doc.
[[nodiscard]] inline result<png_info> decode_png_info(std::span<const std::uint8_t> bytes) {
  return detail::check_png(bytes);
}

/// @brief Decodes an 8-bit RGB PNG (colour type 2, or a palette image, whose colours are
/// RGB; a palette transparency table is ignored).
/// @param[in] bytes the PNG file's bytes.
/// @param[in] opts explicit conversions: `drop_alpha` also accepts 8-bit RGBA, `expand_gray`
///            8-bit gray (and with both, gray + alpha).
/// @return the image; `bad_format` for 16-bit colour (never rescaled) or an unaccepted
///         colour type; see the file doc for the rest.
/// Example: `auto rgb = gvla::io::read_png_rgb8("color.png");`
[[nodiscard]] inline result<image<rgb8>> decode_png_rgb8(std::span<const std::uint8_t> bytes,
                                                        png_rgb_options opts = {}) {
  if (auto ok = opts.validate(); !ok) return forward_error(ok.error());
  auto info = detail::check_png(bytes);
  if (!info) return forward_error(std::move(info.error()));
  const int ct = info->color_type, bd = info->bit_depth;
  const bool ok = (ct == 2 && bd == 8) || ct == 3 || (ct == 6 && bd == 8 && opts.drop_alpha) ||
                  (ct == 0 && bd == 8 && opts.expand_gray) ||
                  (ct == 4 && bd == 8 && opts.expand_gray && opts.drop_alpha);
  if (!ok) {
    std::string hint;
    if (bd == 16) hint = " (16-bit colour is not rescaled to 8 bits)";
    else if (ct == 6) hint = " (set png_rgb_options::drop_alpha to discard alpha)";
    else if (ct == 0 || ct == 4) hint = " (set png_rgb_options::expand_gray to accept gray)";
    return make_error(core_errc::bad_format, "expected an 8-bit RGB PNG, got " + info->describe() + hint);
  }
  if (auto s = detail::check_decoded_size(*info, 3); !s) return forward_error(std::move(s.error()));
  auto px = detail::stb_decode<std::uint8_t>(bytes, *info, 3);
  if (!px) return forward_error(std::move(px.error()));
  image<rgb8> img(info->width, info->height);
  std::memcpy(static_cast<void*>(img.data()), px->data(), px->size());
  return img;
}

/// @brief Decodes an 8-bit gray PNG (binary masks, uint8 instance labels). A 1-bit gray PNG
/// (a bilevel mask) is accepted and reads as 0 / 255. 2- and 4-bit gray, 16-bit gray,
/// colour, palette and alpha images are `bad_format` (they are not silently converted).
[[nodiscard]] inline result<image<std::uint8_t>> decode_png_gray8(std::span<const std::uint8_t> bytes) {
  auto info = detail::check_png(bytes);
  if (!info) return forward_error(std::move(info.error()));
  if (!(info->color_type == 0 && (info->bit_depth == 8 || info->bit_depth == 1))) {
    std::string hint = info->color_type == 0 && info->bit_depth == 16 ? " (use read_png_gray16 for 16-bit data)" : "";
    return make_error(core_errc::bad_format, "expected an 8-bit gray PNG, got " + info->describe() + hint);
  }
  if (auto s = detail::check_decoded_size(*info, 1); !s) return forward_error(std::move(s.error()));
  auto px = detail::stb_decode<std::uint8_t>(bytes, *info, 1);
  if (!px) return forward_error(std::move(px.error()));
  image<std::uint8_t> img(info->width, info->height);
  img.storage() = std::move(*px);
  return img;
}

/// @brief Decodes a 16-bit gray PNG: depth in sensor units (metres = value / depth_scale,
/// the scale comes from the camera JSON; 0 = invalid) or uint16 instance labels. Values are
/// returned exactly as stored. An 8-bit PNG is `bad_format` (never rescaled to 16 bits).
/// Example: `auto mm = gvla::io::read_png_gray16("depth.png"); gvla::depth_view<std::uint16_t> d(mm->view(), 1000.0f);`
[[nodiscard]] inline result<image<std::uint16_t>> decode_png_gray16(std::span<const std::uint8_t> bytes) {
  auto info = detail::check_png(bytes);
  if (!info) return forward_error(std::move(info.error()));
  if (!(info->color_type == 0 && info->bit_depth == 16))
    return make_error(core_errc::bad_format,
                      "expected a 16-bit gray PNG (depth or labels), got " + info->describe() +
                          (info->bit_depth < 16 ? " (8-bit data is not rescaled to 16 bits)" : ""));
  if (auto s = detail::check_decoded_size(*info, 2); !s) return forward_error(std::move(s.error()));
  auto px = detail::stb_decode<std::uint16_t>(bytes, *info, 1);
  if (!px) return forward_error(std::move(px.error()));
  image<std::uint16_t> img(info->width, info->height);
  img.storage() = std::move(*px);
  return img;
}

/// @brief `decode_png_rgb8` of the file at `path`.
[[nodiscard]] inline result<image<rgb8>> read_png_rgb8(const std::filesystem::path& path, png_rgb_options opts = {}) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(decode_png_rgb8(*bytes, opts), path);
}
/// @brief `decode_png_gray8` of the file at `path`.
[[nodiscard]] inline result<image<std::uint8_t>> read_png_gray8(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(decode_png_gray8(*bytes), path);
}
/// @brief `decode_png_gray16` of the file at `path`.
[[nodiscard]] inline result<image<std::uint16_t>> read_png_gray16(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(decode_png_gray16(*bytes), path);
}
/// @brief `decode_png_info` of the file at `path`.
[[nodiscard]] inline result<png_info> read_png_info(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(decode_png_info(*bytes), path);
}

namespace detail {

inline void append_bytes(void* context, void* data, int size) {
  auto* out = static_cast<std::vector<std::uint8_t>*>(context);
  const auto* p = static_cast<const std::uint8_t*>(data);
  out->insert(out->end(), p, p + size);
}

template <class T>
[[nodiscard]] result<void> check_encodable(const image_view<T>& img) {
  if (img.empty()) return make_error(core_errc::empty_input, "cannot encode an empty image as PNG");
  if (img.width() > max_image_side || img.height() > max_image_side)
    return make_error(core_errc::too_large, "image side above gvla::max_image_side");
  return {};
}

inline void png_chunk(std::vector<std::uint8_t>& out, const char* type, std::span<const std::uint8_t> data) {
  store_be32(out, static_cast<std::uint32_t>(data.size()));
  const std::size_t start = out.size();
  out.insert(out.end(), type, type + 4);
  out.insert(out.end(), data.begin(), data.end());
  store_be32(out, crc32(out.data() + start, data.size() + 4) ^ 0xFFFFFFFFu);
}

/// @brief zlib stream of `raw` with stored (uncompressed) deflate blocks.
[[nodiscard]] inline std::vector<std::uint8_t> zlib_stored(std::span<const std::uint8_t> raw) {
  std::vector<std::uint8_t> z;
  z.reserve(raw.size() + raw.size() / 65535 * 5 + 16);
  z.push_back(0x78);
  z.push_back(0x01);
  std::size_t pos = 0;
  do {
    const std::size_t n = std::min<std::size_t>(65535, raw.size() - pos);
    const bool last = pos + n == raw.size();
    z.push_back(last ? 1 : 0);
    z.push_back(static_cast<std::uint8_t>(n));
    z.push_back(static_cast<std::uint8_t>(n >> 8));
    z.push_back(static_cast<std::uint8_t>(~n));
    z.push_back(static_cast<std::uint8_t>(~n >> 8));
    z.insert(z.end(), raw.begin() + static_cast<std::ptrdiff_t>(pos), raw.begin() + static_cast<std::ptrdiff_t>(pos + n));
    pos += n;
  } while (pos < raw.size());
  std::uint32_t a = 1, b = 0;  // Adler-32
  for (const std::uint8_t c : raw) {
    a = (a + c) % 65521u;
    b = (b + a) % 65521u;
  }
  store_be32(z, (b << 16) | a);
  return z;
}

}  // namespace detail

/// @brief Encodes an RGB8 image as PNG bytes (any row stride).
/// @return the bytes; `empty_input` for an empty image, `too_large` above `max_image_side`,
///         `io_error` when the encoder fails (out of memory).
[[nodiscard]] inline result<std::vector<std::uint8_t>> encode_png(const image_view<rgb8>& img) {
  if (auto ok = detail::check_encodable(img); !ok) return forward_error(std::move(ok.error()));
  std::vector<std::uint8_t> out;
  if (!stbi_write_png_to_func(&detail::append_bytes, &out, img.width(), img.height(), 3, img.data(),
                              static_cast<int>(img.row_stride_bytes())))
    return make_error(core_errc::io_error, "PNG encoder failed");
  return out;
}

/// @brief Encodes an 8-bit gray image (mask, labels, overlay) as PNG bytes.
[[nodiscard]] inline result<std::vector<std::uint8_t>> encode_png(const image_view<std::uint8_t>& img) {
  if (auto ok = detail::check_encodable(img); !ok) return forward_error(std::move(ok.error()));
  std::vector<std::uint8_t> out;
  if (!stbi_write_png_to_func(&detail::append_bytes, &out, img.width(), img.height(), 1, img.data(),
                              static_cast<int>(img.row_stride_bytes())))
    return make_error(core_errc::io_error, "PNG encoder failed");
  return out;
}

/// @brief Encodes a 16-bit gray image (depth in units, uint16 labels) as a 16-bit gray PNG,
/// values stored exactly (big-endian samples, as PNG requires; stored deflate blocks, so
/// the file is about `2 * width * height` bytes).
[[nodiscard]] inline result<std::vector<std::uint8_t>> encode_png(const image_view<std::uint16_t>& img) {
  if (auto ok = detail::check_encodable(img); !ok) return forward_error(std::move(ok.error()));
  const std::size_t row_bytes = 1 + 2 * static_cast<std::size_t>(img.width());
  if (row_bytes * static_cast<std::size_t>(img.height()) > max_decoded_bytes)
    return make_error(core_errc::too_large, "16-bit PNG above io::max_decoded_bytes");
  std::vector<std::uint8_t> raw;
  raw.reserve(row_bytes * static_cast<std::size_t>(img.height()));
  for (int y = 0; y < img.height(); ++y) {
    raw.push_back(0);  // filter: none
    const std::uint16_t* r = img.row(y);
    for (int x = 0; x < img.width(); ++x) {
      raw.push_back(static_cast<std::uint8_t>(r[x] >> 8));
      raw.push_back(static_cast<std::uint8_t>(r[x]));
    }
  }
  std::vector<std::uint8_t> out(detail::png_signature.begin(), detail::png_signature.end());
  std::vector<std::uint8_t> ihdr;
  detail::store_be32(ihdr, static_cast<std::uint32_t>(img.width()));
  detail::store_be32(ihdr, static_cast<std::uint32_t>(img.height()));
  ihdr.insert(ihdr.end(), {16, 0, 0, 0, 0});
  detail::png_chunk(out, "IHDR", ihdr);
  detail::png_chunk(out, "IDAT", detail::zlib_stored(raw));
  detail::png_chunk(out, "IEND", {});
  return out;
}

/// @brief Writes `img` as a PNG file (RGB8, gray8 or gray16 by the pixel type).
/// @return the errors of `encode_png`, or `io_error` when the file cannot be written.
template <class T>
  requires(std::is_same_v<T, rgb8> || std::is_same_v<T, std::uint8_t> || std::is_same_v<T, std::uint16_t>)
[[nodiscard]] result<void> write_png(const std::filesystem::path& path, const image_view<T>& img) {
  auto bytes = encode_png(img);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return write_file_bytes(path, *bytes);
}

}  // namespace gvla::io
