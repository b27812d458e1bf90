// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Depth files without a PNG container: raw float32 images and NumPy `.npy` arrays.
///
/// **Raw float32**: `height * width` little-endian float32 values, row-major, no header.
/// The size must be given and the file must hold exactly `4 * width * height` bytes.
///
/// **NumPy .npy** (format versions 1.0 and 2.0; 3.0 only differs in the header encoding and
/// is accepted too): the magic `\x93NUMPY`, a version, a header length (uint16 for 1.0,
/// uint32 for 2.0/3.0), and a Python dict literal header
/// `{'descr': '<f4', 'fortran_order': False, 'shape': (H, W), }`, then the data. Accepted:
/// `descr` `'<f4'` (float32, metres for depth) or `'<u2'` (uint16 units or labels),
/// `fortran_order` False, and shape `(H, W)` or `(H, W, 1)`.
///
/// Values are returned exactly as stored; invalid depth (0, NaN, negative) stays in the image
/// and is rejected by `depth_view` later, so nothing is silently changed.
///
/// Errors: `io_error` (cannot read), `bad_format` (bad magic, unsupported version, header
/// not the dict above, a dtype other than the one asked for, Fortran order, a data size that
/// differs from what the header says), `shape_mismatch` (not a single-channel 2-D image; a
/// raw file whose size is not `4 * width * height`), `empty_input` (a zero dimension),
/// `too_large` (a dimension above `gvla::max_image_side`), `invalid_argument` (a raw
/// width / height <= 0).
///
/// Thread-safe: no shared state.

#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/io/file.hpp"

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace gvla::io {

/// @brief A parsed `.npy` header.
struct npy_header {
  int version_major{1};
  int version_minor{0};
  std::string descr;               ///< the dtype string, e.g. "<f4"
  bool fortran_order{false};
  std::vector<std::uint64_t> shape;
  std::size_t data_offset{0};      ///< byte offset of the first element (128 for typical 2-D files)
};

namespace detail {

/// @brief Recursive-descent reader of the small Python literal subset numpy writes.
class npy_dict_reader {
 public:
  npy_dict_reader(std::string_view s, std::size_t base) : s_(s), base_(base) {}

  [[nodiscard]] result<npy_header> read() {
    npy_header h;
    bool has_descr = false, has_fortran = false, has_shape = false;
    skip_ws();
    if (!eat('{')) return fail("header does not start with '{'");
    for (;;) {
      skip_ws();
      if (eat('}')) break;
      std::string key;
      if (auto k = read_string(key); !k) return forward_error(std::move(k.error()));
      skip_ws();
      if (!eat(':')) return fail("expected ':' after a key");
      skip_ws();
      if (key == "descr") {
        if (has_descr) return fail("duplicate 'descr'");
        if (auto r = read_string(h.descr); !r) return forward_error(std::move(r.error()));
        has_descr = true;
      } else if (key == "fortran_order") {
        if (has_fortran) return fail("duplicate 'fortran_order'");
        if (match("True")) h.fortran_order = true;
        else if (match("False")) h.fortran_order = false;
        else return fail("'fortran_order' must be True or False");
        has_fortran = true;
      } else if (key == "shape") {
        if (has_shape) return fail("duplicate 'shape'");
        if (auto r = read_shape(h.shape); !r) return forward_error(std::move(r.error()));
        has_shape = true;
      } else {
        return fail("unknown key '" + key + "' in the .npy header");
      }
      skip_ws();
      if (eat(',')) continue;
      skip_ws();
      if (eat('}')) break;
      return fail("expected ',' or '}'");
    }
    skip_ws();
    if (pos_ != s_.size()) return fail("trailing characters after the header dict");
    if (!(has_descr && has_fortran && has_shape)) return fail("the .npy header lacks descr, fortran_order or shape");
    return h;
  }

 private:
  [[nodiscard]] tl::unexpected<error> fail(std::string msg) const {
    return make_error(core_errc::bad_format, "bad .npy header: " + msg, base_ + pos_);
  }
  void skip_ws() {
    while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r')) ++pos_;
  }
  bool eat(char c) {
    if (pos_ < s_.size() && s_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  bool match(std::string_view word) {
    if (s_.substr(pos_, word.size()) == word) {
      pos_ += word.size();
      return true;
    }
    return false;
  }
  [[nodiscard]] result<void> read_string(std::string& out) {
    if (pos_ >= s_.size() || (s_[pos_] != '\'' && s_[pos_] != '"')) return fail("expected a quoted string");
    const char q = s_[pos_++];
    const std::size_t start = pos_;
    while (pos_ < s_.size() && s_[pos_] != q) {
      if (s_[pos_] == '\\') return fail("escapes are not supported in .npy header strings");
      ++pos_;
    }
    if (pos_ >= s_.size()) return fail("unterminated string");
    out.assign(s_.substr(start, pos_ - start));
    ++pos_;
    return {};
  }
  [[nodiscard]] result<void> read_shape(std::vector<std::uint64_t>& shape) {
    if (!eat('(')) return fail("'shape' must be a tuple");
    for (;;) {
      skip_ws();
      if (eat(')')) return {};
      if (pos_ >= s_.size() || s_[pos_] < '0' || s_[pos_] > '9') return fail("'shape' must hold non-negative integers");
      std::uint64_t v = 0;
      while (pos_ < s_.size() && s_[pos_] >= '0' && s_[pos_] <= '9') {
        if (v > (std::uint64_t{1} << 40))
          return make_error(core_errc::too_large, "a .npy dimension is absurdly large", base_ + pos_);
        v = v * 10 + static_cast<std::uint64_t>(s_[pos_++] - '0');
      }
      if (pos_ < s_.size() && s_[pos_] == 'L') ++pos_;  // Python 2 long suffix
      if (shape.size() >= 32) return fail("too many dimensions");
      shape.push_back(v);
      skip_ws();
      if (eat(',')) continue;
      skip_ws();
      if (eat(')')) return {};
      return fail("expected ',' or ')' in 'shape'");
    }
  }

  std::string_view s_;
  std::size_t base_;
  std::size_t pos_{0};
};

template <class T>
[[nodiscard]] constexpr const char* npy_descr() noexcept {
  if constexpr (std::is_same_v<T, float>) return "<f4";
  else return "<u2";
}

template <class T>
[[nodiscard]] result<image<T>> decode_npy_as(std::span<const std::uint8_t> bytes);

}  // namespace detail

/// @brief Parses and checks the header of `.npy` bytes (magic, version, dict syntax). The
/// dtype, order and shape are returned, not judged (see `decode_npy_f32` for that).
[[nodiscard]] inline result<npy_header> parse_npy_header(std::span<const std::uint8_t> bytes) {
  static constexpr std::uint8_t magic[6] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
  if (bytes.size() < 10 || std::memcmp(bytes.data(), magic, 6) != 0)
    return make_error(core_errc::bad_format, "not a .npy file (bad magic)", 0);
  const int major = bytes[6], minor = bytes[7];
  if (major < 1 || major > 3 || minor != 0)
    return make_error(core_errc::bad_format,
                      "unsupported .npy version " + std::to_string(major) + "." + std::to_string(minor), 6);
  std::size_t header_len = 0, header_start = 0;
  if (major == 1) {
    header_len = detail::load_le16(bytes.data() + 8);
    header_start = 10;
  } else {
    if (bytes.size() < 12) return make_error(core_errc::bad_format, ".npy truncated in the header length", 8);
    header_len = detail::load_le32(bytes.data() + 8);
    header_start = 12;
  }
  if (header_len > 65535)
    return make_error(core_errc::bad_format, ".npy header length " + std::to_string(header_len) + " is implausible", 8);
  if (bytes.size() - header_start < header_len)
    return make_error(core_errc::bad_format, ".npy truncated inside the header", bytes.size());
  const std::string_view text(reinterpret_cast<const char*>(bytes.data() + header_start), header_len);
  auto h = detail::npy_dict_reader(text, header_start).read();
  if (!h) return h;
  h->version_major = major;
  h->version_minor = minor;
  h->data_offset = header_start + header_len;
  return h;
}

namespace detail {

template <class T>
[[nodiscard]] result<image<T>> decode_npy_as(std::span<const std::uint8_t> bytes) {
  auto h = parse_npy_header(bytes);
  if (!h) return forward_error(std::move(h.error()));
  if (h->descr != npy_descr<T>())
    return make_error(core_errc::bad_format,
                      std::string(".npy dtype is '") + h->descr + "', expected '" + npy_descr<T>() + "'" +
                          (h->descr == "<u2" || h->descr == "<f4" ? " (read it with the matching reader)" : ""));
  if (h->fortran_order) return make_error(core_errc::bad_format, "Fortran-order .npy arrays are not supported");
  const auto& s = h->shape;
  if (!(s.size() == 2 || (s.size() == 3 && s[2] == 1))) {
    std::string shape = "(";
    for (std::size_t i = 0; i < s.size(); ++i) shape += (i ? ", " : "") + std::to_string(s[i]);
    shape += ")";
    return make_error(core_errc::shape_mismatch, ".npy shape " + shape + " is not (H, W) or (H, W, 1)");
  }
  if (s[0] == 0 || s[1] == 0) return make_error(core_errc::empty_input, ".npy array has a zero dimension");
  if (s[0] > static_cast<std::uint64_t>(max_image_side) || s[1] > static_cast<std::uint64_t>(max_image_side))
    return make_error(core_errc::too_large, ".npy image side above gvla::max_image_side");
  const std::uint64_t need = s[0] * s[1] * sizeof(T);
  const std::uint64_t have = bytes.size() - h->data_offset;
  if (have != need)
    return make_error(core_errc::bad_format,
                      ".npy header says " + std::to_string(need) + " data bytes but the file holds " +
                          std::to_string(have) + (have < need ? " (truncated)" : " (trailing bytes)"),
                      h->data_offset);
  const int H = static_cast<int>(s[0]), W = static_cast<int>(s[1]);
  image<T> img(W, H);
  const std::uint8_t* p = bytes.data() + h->data_offset;
  T* out = img.data();
  const std::size_t n = static_cast<std::size_t>(W) * static_cast<std::size_t>(H);
  for (std::size_t i = 0; i < n; ++i) {
    if constexpr (std::is_same_v<T, float>) out[i] = load_le_f32(p + 4 * i);
    else out[i] = load_le16(p + 2 * i);
  }
  return img;
}

}  // namespace detail

/// @brief Decodes a float32 (`'<f4'`) `.npy` image, e.g. depth in metres.
/// Example: `auto d = gvla::io::read_npy_f32("depth.npy"); gvla::depth_view<float> dv(d->view());`
[[nodiscard]] inline result<image<float>> decode_npy_f32(std::span<const std::uint8_t> bytes) {
  return detail::decode_npy_as<float>(bytes);
}
/// @brief Decodes a uint16 (`'<u2'`) `.npy` image (depth in units, or labels).
[[nodiscard]] inline result<image<std::uint16_t>> decode_npy_u16(std::span<const std::uint8_t> bytes) {
  return detail::decode_npy_as<std::uint16_t>(bytes);
}

/// @brief `parse_npy_header` of the file at `path` (reads the whole file).
[[nodiscard]] inline result<npy_header> read_npy_header(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(parse_npy_header(*bytes), path);
}
/// @brief `decode_npy_f32` of the file at `path`.
[[nodiscard]] inline result<image<float>> read_npy_f32(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(decode_npy_f32(*bytes), path);
}
/// @brief `decode_npy_u16` of the file at `path`.
[[nodiscard]] inline result<image<std::uint16_t>> read_npy_u16(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(decode_npy_u16(*bytes), path);
}

/// @brief Decodes raw little-endian float32 depth of a known size (see the file doc).
/// @param[in] bytes exactly `4 * width * height` bytes.
/// @param[in] width, height the image size in pixels.
[[nodiscard]] inline result<image<float>> decode_depth_f32_raw(std::span<const std::uint8_t> bytes, int width,
                                                              int height) {
  if (width <= 0 || height <= 0) return make_error(core_errc::invalid_argument, "raw depth width/height must be > 0");
  if (width > max_image_side || height > max_image_side)
    return make_error(core_errc::too_large, "raw depth side above gvla::max_image_side");
  const std::uint64_t need = std::uint64_t(width) * std::uint64_t(height) * 4u;
  if (bytes.size() != need)
    return make_error(core_errc::shape_mismatch, "raw float32 depth of " + std::to_string(width) + "x" +
                                                     std::to_string(height) + " needs " + std::to_string(need) +
                                                     " bytes, the file holds " + std::to_string(bytes.size()));
  image<float> img(width, height);
  for (std::size_t i = 0; i < img.storage().size(); ++i) img.storage()[i] = detail::load_le_f32(bytes.data() + 4 * i);
  return img;
}

/// @brief `decode_depth_f32_raw` of the file at `path`.
[[nodiscard]] inline result<image<float>> read_depth_f32_raw(const std::filesystem::path& path, int width,
                                                            int height) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(decode_depth_f32_raw(*bytes, width, height), path);
}

/// @brief Encodes a float32 or uint16 image as a `.npy` v1.0 file of shape (H, W), C order,
/// the header padded so the data starts at a multiple of 64 bytes (128 for 2-D images).
template <class T>
  requires(std::is_same_v<T, float> || std::is_same_v<T, std::uint16_t>)
[[nodiscard]] std::vector<std::uint8_t> encode_npy(const image_view<T>& img) {
  std::string dict = std::string("{'descr': '") + detail::npy_descr<T>() + "', 'fortran_order': False, 'shape': (" +
                     std::to_string(img.height()) + ", " + std::to_string(img.width()) + "), }";
  const std::size_t total = (10 + dict.size() + 1 + 63) / 64 * 64;
  dict.append(total - 10 - dict.size() - 1, ' ');
  dict.push_back('\n');
  std::vector<std::uint8_t> out = {0x93, 'N', 'U', 'M', 'P', 'Y', 1, 0};
  detail::store_le16(out, static_cast<std::uint16_t>(dict.size()));
  out.insert(out.end(), dict.begin(), dict.end());
  out.reserve(out.size() + img.size() * sizeof(T));
  for (int y = 0; y < img.height(); ++y)
    for (int x = 0; x < img.width(); ++x) {
      if constexpr (std::is_same_v<T, float>) detail::store_le_f32(out, img(x, y));
      else detail::store_le16(out, img(x, y));
    }
  return out;
}

/// @brief Writes `encode_npy(img)` to `path`. @return `io_error` on failure.
template <class T>
  requires(std::is_same_v<T, float> || std::is_same_v<T, std::uint16_t>)
[[nodiscard]] result<void> write_npy(const std::filesystem::path& path, const image_view<T>& img) {
  return write_file_bytes(path, encode_npy(img));
}

/// @brief Writes raw little-endian float32, row-major (the raw format of the file doc).
[[nodiscard]] inline result<void> write_depth_f32_raw(const std::filesystem::path& path, const image_view<float>& img) {
  std::vector<std::uint8_t> out;
  out.reserve(img.size() * 4);
  for (int y = 0; y < img.height(); ++y)
    for (int x = 0; x < img.width(); ++x) detail::store_le_f32(out, img(x, y));
  return write_file_bytes(path, out);
}

/// @brief Depth in units (`depth_scale` units per metre, 0 = invalid) as float metres,
/// `value * (1 / depth_scale)`: the product the uint16 back-projection forms
/// (gvla/geometry/backproject.hpp), so the float image back-projects to the same points,
/// bit for bit, as the units do (a division differs in the last bit for some values).
/// @pre `depth_scale` finite and > 0.
[[nodiscard]] inline image<float> units_to_metres(const image<std::uint16_t>& units, float depth_scale) {
  const float inv_scale = 1.0f / depth_scale;
  image<float> m(units.width(), units.height(), 0.0f);
  for (std::size_t i = 0; i < m.storage().size(); ++i) m.storage()[i] = static_cast<float>(units.storage()[i]) * inv_scale;
  return m;
}

}  // namespace gvla::io
