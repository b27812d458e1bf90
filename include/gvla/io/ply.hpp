// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief PLY point clouds: write xyz (+ rgb) as ASCII or binary little-endian; read both.
///
/// **Writing**: one `vertex` element with `float x, y, z` and, when colours are given,
/// `uchar red, green, blue`. ASCII floats are printed in the shortest form that reads back
/// to the same float, so both formats round-trip exactly.
///
/// **Reading** (`format ascii 1.0` or `format binary_little_endian 1.0`): the `vertex`
/// element's `x, y, z` must be `float`/`float32` or `double`/`float64`; when all of
/// `red, green, blue` are present they must be `uchar`/`uint8` and are read too. Other
/// vertex properties (normals, alpha, lists) are skipped, and so are other elements (faces)
/// before and after the vertices. Comments and `obj_info` lines are ignored.
///
/// Errors: `io_error` (cannot read), `bad_format` (not PLY, big-endian or unknown format,
/// malformed header, a header longer than 64 KiB, no vertex element, x/y/z missing or not
/// float/double, colours not uchar or not all three, truncated data, a vertex count the data
/// cannot hold (a lying header), malformed ASCII numbers or lines, an ASCII vertex line without its final
/// newline, a non-finite coordinate
/// (with the vertex index)), `too_large` (a file above `io::max_file_bytes`).
/// The cloud is fully validated before any large allocation, so a lying header never makes the
/// reader allocate more than the file's size.
///
/// Thread-safe: no shared state.

#include "gvla/core/cloud.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/io/file.hpp"

#include <Eigen/Core>

#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace gvla::io {

/// @brief PLY body encodings gvla writes and reads.
enum class ply_format : unsigned char {
  ascii,                 ///< `format ascii 1.0`
  binary_little_endian,  ///< `format binary_little_endian 1.0` (compact; the default)
};

namespace detail {

enum class ply_type : unsigned char { i8, u8, i16, u16, i32, u32, f32, f64 };

[[nodiscard]] inline std::optional<ply_type> ply_type_from(std::string_view s) noexcept {
  if (s == "char" || s == "int8") return ply_type::i8;
  if (s == "uchar" || s == "uint8") return ply_type::u8;
  if (s == "short" || s == "int16") return ply_type::i16;
  if (s == "ushort" || s == "uint16") return ply_type::u16;
  if (s == "int" || s == "int32") return ply_type::i32;
  if (s == "uint" || s == "uint32") return ply_type::u32;
  if (s == "float" || s == "float32") return ply_type::f32;
  if (s == "double" || s == "float64") return ply_type::f64;
  return std::nullopt;
}

[[nodiscard]] constexpr std::size_t ply_size(ply_type t) noexcept {
  switch (t) {
    case ply_type::i8:
    case ply_type::u8: return 1;
    case ply_type::i16:
    case ply_type::u16: return 2;
    case ply_type::i32:
    case ply_type::u32:
    case ply_type::f32: return 4;
    case ply_type::f64: return 8;
  }
  return 1;
}

/// @brief A binary value of type `t` at `p` as double (little-endian).
[[nodiscard]] inline double ply_load(ply_type t, const std::uint8_t* p) noexcept {
  switch (t) {
    case ply_type::i8: return static_cast<std::int8_t>(p[0]);
    case ply_type::u8: return p[0];
    case ply_type::i16: return static_cast<std::int16_t>(load_le16(p));
    case ply_type::u16: return load_le16(p);
    case ply_type::i32: return static_cast<std::int32_t>(load_le32(p));
    case ply_type::u32: return load_le32(p);
    case ply_type::f32: return load_le_f32(p);
    case ply_type::f64: return load_le_f64(p);
  }
  return 0.0;
}

struct ply_property {
  std::string name;
  ply_type type{ply_type::f32};
  bool is_list{false};
  ply_type count_type{ply_type::u8};
};

struct ply_element {
  std::string name;
  std::uint64_t count{0};
  std::vector<ply_property> props;
};

struct ply_header {
  ply_format format{ply_format::ascii};
  std::vector<ply_element> elements;
  std::size_t body_offset{0};
};

[[nodiscard]] inline std::vector<std::string_view> split_ws(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    const std::size_t s = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') ++i;
    if (i > s) out.push_back(line.substr(s, i - s));
  }
  return out;
}

inline constexpr std::size_t max_ply_header_bytes = 1 << 16;

[[nodiscard]] inline result<ply_header> parse_ply_header(std::span<const std::uint8_t> bytes) {
  const std::string_view all(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  ply_header h;
  std::size_t pos = 0;
  int line_no = 0;
  bool have_format = false;
  for (;;) {
    const std::size_t nl = all.find('\n', pos);
    if (nl == std::string_view::npos) {
      if (all.size() > max_ply_header_bytes)
        return make_error(core_errc::bad_format, "PLY header longer than 64 KiB or without end_header", pos);
      return make_error(core_errc::bad_format, "PLY truncated in the header (no end_header)", pos);
    }
    if (nl > max_ply_header_bytes) return make_error(core_errc::bad_format, "PLY header longer than 64 KiB", pos);
    const std::string_view line = all.substr(pos, nl - pos);
    const std::size_t line_start = pos;
    pos = nl + 1;
    const auto tok = split_ws(line);
    if (line_no++ == 0) {
      if (tok.size() != 1 || tok[0] != "ply") return make_error(core_errc::bad_format, "not a PLY file", 0);
      continue;
    }
    if (tok.empty()) continue;
    auto bad = [&](const std::string& m) { return make_error(core_errc::bad_format, "PLY header: " + m, line_start); };
    if (tok[0] == "comment" || tok[0] == "obj_info") continue;
    if (tok[0] == "format") {
      if (tok.size() != 3 || tok[2] != "1.0") return bad("malformed format line");
      if (tok[1] == "ascii") h.format = ply_format::ascii;
      else if (tok[1] == "binary_little_endian") h.format = ply_format::binary_little_endian;
      else if (tok[1] == "binary_big_endian") return bad("binary_big_endian is not supported");
      else return bad("unknown format '" + std::string(tok[1]) + "'");
      have_format = true;
    } else if (tok[0] == "element") {
      if (tok.size() != 3) return bad("malformed element line");
      ply_element e;
      e.name = std::string(tok[1]);
      const auto [p, ec] = std::from_chars(tok[2].data(), tok[2].data() + tok[2].size(), e.count);
      if (ec != std::errc() || p != tok[2].data() + tok[2].size()) return bad("bad element count");
      h.elements.push_back(std::move(e));
    } else if (tok[0] == "property") {
      if (h.elements.empty()) return bad("property before any element");
      ply_property pr;
      if (tok.size() == 5 && tok[1] == "list") {
        const auto ct = ply_type_from(tok[2]), it = ply_type_from(tok[3]);
        if (!ct || !it || *ct == ply_type::f32 || *ct == ply_type::f64) return bad("bad list property types");
        pr.is_list = true;
        pr.count_type = *ct;
        pr.type = *it;
        pr.name = std::string(tok[4]);
      } else if (tok.size() == 3) {
        const auto t = ply_type_from(tok[1]);
        if (!t) return bad("unknown property type '" + std::string(tok[1]) + "'");
        pr.type = *t;
        pr.name = std::string(tok[2]);
      } else {
        return bad("malformed property line");
      }
      h.elements.back().props.push_back(std::move(pr));
    } else if (tok[0] == "end_header") {
      if (!have_format) return bad("no format line");
      h.body_offset = pos;
      return h;
    } else {
      return bad("unknown keyword '" + std::string(tok[0]) + "'");
    }
  }
}

/// @brief Where x, y, z and the colours sit among the vertex properties.
struct ply_vertex_layout {
  int x{-1}, y{-1}, z{-1}, r{-1}, g{-1}, b{-1};
};

[[nodiscard]] inline result<ply_vertex_layout> vertex_layout(const ply_element& v) {
  ply_vertex_layout L;
  for (std::size_t i = 0; i < v.props.size(); ++i) {
    const auto& p = v.props[i];
    int* slot = p.name == "x"       ? &L.x
                : p.name == "y"     ? &L.y
                : p.name == "z"     ? &L.z
                : p.name == "red"   ? &L.r
                : p.name == "green" ? &L.g
                : p.name == "blue"  ? &L.b
                                    : nullptr;
    if (!slot) continue;
    if (*slot >= 0) return make_error(core_errc::bad_format, "PLY vertex property '" + p.name + "' appears twice");
    if (p.is_list) return make_error(core_errc::bad_format, "PLY vertex property '" + p.name + "' is a list");
    *slot = static_cast<int>(i);
  }
  if (L.x < 0 || L.y < 0 || L.z < 0) return make_error(core_errc::bad_format, "PLY vertex lacks x, y or z");
  for (const int i : {L.x, L.y, L.z}) {
    const ply_type t = v.props[static_cast<std::size_t>(i)].type;
    if (t != ply_type::f32 && t != ply_type::f64)
      return make_error(core_errc::bad_format, "PLY vertex x/y/z must be float or double");
  }
  const int n_rgb = (L.r >= 0) + (L.g >= 0) + (L.b >= 0);
  if (n_rgb != 0 && n_rgb != 3)
    return make_error(core_errc::bad_format, "PLY vertex has some but not all of red/green/blue");
  if (n_rgb == 3)
    for (const int i : {L.r, L.g, L.b})
      if (v.props[static_cast<std::size_t>(i)].type != ply_type::u8)
        return make_error(core_errc::bad_format, "PLY vertex colours must be uchar");
  return L;
}

/// @brief Binary reader over the body, every read bounds-checked.
class ply_binary_cursor {
 public:
  ply_binary_cursor(std::span<const std::uint8_t> b, std::size_t pos) : b_(b), pos_(pos) {}
  [[nodiscard]] std::size_t remaining() const noexcept { return b_.size() - pos_; }
  [[nodiscard]] std::size_t pos() const noexcept { return pos_; }
  /// @brief Reads one property (a scalar, or skips a list). False when the data ends first.
  [[nodiscard]] bool read(const ply_property& p, double& value) {
    if (p.is_list) {
      const std::size_t cs = ply_size(p.count_type);
      if (remaining() < cs) return false;
      const double n = ply_load(p.count_type, b_.data() + pos_);
      pos_ += cs;
      if (!(n >= 0.0)) return false;
      const double need = n * static_cast<double>(ply_size(p.type));
      if (need > static_cast<double>(remaining())) return false;
      pos_ += static_cast<std::size_t>(need);
      value = 0.0;
      return true;
    }
    const std::size_t s = ply_size(p.type);
    if (remaining() < s) return false;
    value = ply_load(p.type, b_.data() + pos_);
    pos_ += s;
    return true;
  }

 private:
  std::span<const std::uint8_t> b_;
  std::size_t pos_;
};

/// @brief ASCII body reader: one element item per line.
class ply_ascii_cursor {
 public:
  ply_ascii_cursor(std::span<const std::uint8_t> b, std::size_t pos)
      : s_(reinterpret_cast<const char*>(b.data()), b.size()), pos_(pos) {}
  [[nodiscard]] std::size_t pos() const noexcept { return pos_; }
  [[nodiscard]] std::size_t remaining() const noexcept { return s_.size() - pos_; }
  /// @brief The next non-empty line's tokens; false at the end of the data.
  [[nodiscard]] bool next_line(std::vector<std::string_view>& tok) {
    while (pos_ < s_.size()) {
      std::size_t nl = s_.find('\n', pos_);
      if (nl == std::string_view::npos) nl = s_.size();
      const std::string_view line = s_.substr(pos_, nl - pos_);
      line_start_ = pos_;
      pos_ = nl < s_.size() ? nl + 1 : nl;
      terminated_ = nl < s_.size();
      tok = split_ws(line);
      if (!tok.empty()) return true;
    }
    return false;
  }
  [[nodiscard]] std::size_t line_start() const noexcept { return line_start_; }
  /// @brief True when the last line returned ended with '\n' (a cut-off line does not).
  [[nodiscard]] bool terminated() const noexcept { return terminated_; }

 private:
  std::string_view s_;
  std::size_t pos_;
  std::size_t line_start_{0};
  bool terminated_{false};
};

[[nodiscard]] inline bool parse_double(std::string_view t, double& v) noexcept {
  const auto [p, ec] = std::from_chars(t.data(), t.data() + t.size(), v);
  return ec == std::errc() && p == t.data() + t.size();
}

}  // namespace detail

/// @brief Parses PLY bytes into a cloud (see the file doc). `pixel_index` stays empty.
/// Example: `auto cloud = gvla::io::read_ply("scene.ply");`
[[nodiscard]] inline result<point_cloud> parse_ply(std::span<const std::uint8_t> bytes) {
  auto h = detail::parse_ply_header(bytes);
  if (!h) return forward_error(std::move(h.error()));
  std::size_t vi = h->elements.size();
  for (std::size_t i = 0; i < h->elements.size(); ++i)
    if (h->elements[i].name == "vertex") {
      vi = i;
      break;
    }
  if (vi == h->elements.size()) return make_error(core_errc::bad_format, "PLY has no vertex element");
  const detail::ply_element& vert = h->elements[vi];
  auto L = detail::vertex_layout(vert);
  if (!L) return forward_error(std::move(L.error()));
  const bool with_rgb = L->r >= 0;
  point_cloud cloud;
  std::vector<double> vals(vert.props.size());

  auto store = [&](std::uint64_t i) -> result<void> {
    const Eigen::Vector3f p(static_cast<float>(vals[static_cast<std::size_t>(L->x)]),
                            static_cast<float>(vals[static_cast<std::size_t>(L->y)]),
                            static_cast<float>(vals[static_cast<std::size_t>(L->z)]));
    if (!p.allFinite())
      return make_error(core_errc::bad_format, "PLY vertex has a non-finite coordinate", std::nullopt,
                        static_cast<std::size_t>(i));
    cloud.xyz.push_back(p);
    if (with_rgb) {
      auto ch = [&](int k) -> std::optional<std::uint8_t> {
        const double c = vals[static_cast<std::size_t>(k)];
        if (!(c >= 0.0 && c <= 255.0) || c != std::floor(c)) return std::nullopt;
        return static_cast<std::uint8_t>(c);
      };
      const auto r = ch(L->r), g = ch(L->g), b = ch(L->b);
      if (!r || !g || !b)
        return make_error(core_errc::bad_format, "PLY colour is not an integer in [0, 255]", std::nullopt,
                          static_cast<std::size_t>(i));
      cloud.rgb.push_back(rgb8{*r, *g, *b});
    }
    return {};
  };

  if (h->format == ply_format::binary_little_endian) {
    detail::ply_binary_cursor cur(bytes, h->body_offset);
    for (std::size_t e = 0; e <= vi; ++e) {
      const auto& el = h->elements[e];
      if (el.props.empty()) continue;  // items of no bytes: nothing to read or skip
      std::size_t min_item = 0;
      for (const auto& p : el.props) min_item += p.is_list ? detail::ply_size(p.count_type) : detail::ply_size(p.type);
      if (el.count > cur.remaining() / min_item)
        return make_error(core_errc::bad_format,
                          "PLY header says " + std::to_string(el.count) + " '" + el.name +
                              "' items but the data cannot hold them (truncated or lying header)",
                          cur.pos());
      if (e == vi) {
        cloud.xyz.reserve(static_cast<std::size_t>(el.count));
        if (with_rgb) cloud.rgb.reserve(static_cast<std::size_t>(el.count));
      }
      for (std::uint64_t i = 0; i < el.count; ++i) {
        for (std::size_t k = 0; k < el.props.size(); ++k) {
          double v = 0.0;
          if (!cur.read(el.props[k], v))
            return make_error(core_errc::bad_format, "PLY data truncated in '" + el.name + "'", cur.pos(),
                              static_cast<std::size_t>(i));
          if (e == vi) vals[k] = v;
        }
        if (e == vi)
          if (auto ok = store(i); !ok) return forward_error(std::move(ok.error()));
      }
    }
    return cloud;
  }

  detail::ply_ascii_cursor cur(bytes, h->body_offset);
  std::vector<std::string_view> tok;
  for (std::size_t e = 0; e <= vi; ++e) {
    const auto& el = h->elements[e];
    // Every item is a non-empty line of at least 2 bytes ("x\n"): a count beyond that is a lie.
    if (el.count > cur.remaining() / 2 + 1)
      return make_error(core_errc::bad_format,
                        "PLY header says " + std::to_string(el.count) + " '" + el.name +
                            "' items but the data cannot hold them (truncated or lying header)",
                        cur.pos());
    if (e == vi) {
      cloud.xyz.reserve(static_cast<std::size_t>(el.count));
      if (with_rgb) cloud.rgb.reserve(static_cast<std::size_t>(el.count));
    }
    for (std::uint64_t i = 0; i < el.count; ++i) {
      if (!cur.next_line(tok))
        return make_error(core_errc::bad_format, "PLY data truncated in '" + el.name + "'", cur.pos(),
                          static_cast<std::size_t>(i));
      if (e != vi) continue;
      if (!cur.terminated())  // a vertex line cut off by truncation could still parse, wrongly
        return make_error(core_errc::bad_format, "PLY data truncated in the last vertex line", cur.line_start(),
                          static_cast<std::size_t>(i));
      std::size_t t = 0;
      for (std::size_t k = 0; k < el.props.size(); ++k) {
        const auto& p = el.props[k];
        double v = 0.0;
        if (t >= tok.size() || !detail::parse_double(tok[t], v))
          return make_error(core_errc::bad_format, "PLY vertex line is short or holds a non-number",
                            cur.line_start(), static_cast<std::size_t>(i));
        ++t;
        if (p.is_list) {
          if (!(v >= 0.0) || v != std::floor(v) || v > static_cast<double>(tok.size() - t))
            return make_error(core_errc::bad_format, "PLY list count is bad", cur.line_start(),
                              static_cast<std::size_t>(i));
          t += static_cast<std::size_t>(v);
          v = 0.0;
        }
        vals[k] = v;
      }
      if (t != tok.size())
        return make_error(core_errc::bad_format, "PLY vertex line has extra values", cur.line_start(),
                          static_cast<std::size_t>(i));
      if (auto ok = store(i); !ok) return forward_error(std::move(ok.error()));
    }
  }
  return cloud;
}

/// @brief `parse_ply` of the file at `path`.
[[nodiscard]] inline result<point_cloud> read_ply(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(parse_ply(*bytes), path);
}

/// @brief Encodes any cloud (see `point_cloud_like`) as PLY, with optional per-point colours.
/// @param[in] cloud the points (metres, in whatever frame the caller documents).
/// @param[in] format ASCII or binary little-endian.
/// @param[in] rgb empty, or one colour per point.
/// @throw std::invalid_argument when `rgb` is neither empty nor the cloud's size (a contract violation).
template <point_cloud_like C>
[[nodiscard]] std::vector<std::uint8_t> encode_ply(const C& cloud, ply_format format,
                                                   std::span<const rgb8> rgb = {}) {
  const std::size_t n = traits::size(cloud);
  if (!rgb.empty() && rgb.size() != n)
    throw std::invalid_argument("encode_ply: rgb must be empty or one colour per point");
  std::string head = "ply\nformat ";
  head += format == ply_format::ascii ? "ascii" : "binary_little_endian";
  head += " 1.0\ncomment written by gvla\nelement vertex " + std::to_string(n) +
          "\nproperty float x\nproperty float y\nproperty float z\n";
  if (!rgb.empty()) head += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  head += "end_header\n";
  std::vector<std::uint8_t> out(head.begin(), head.end());
  out.reserve(out.size() + n * (format == ply_format::ascii ? 40 : 15));
  char buf[64];
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f p = traits::point(cloud, i);
    if (format == ply_format::binary_little_endian) {
      for (int k = 0; k < 3; ++k) detail::store_le_f32(out, p[k]);
      if (!rgb.empty()) out.insert(out.end(), {rgb[i].r, rgb[i].g, rgb[i].b});
    } else {
      for (int k = 0; k < 3; ++k) {
        const auto r = std::to_chars(buf, buf + sizeof buf, p[k]);  // shortest float: at most 15 chars
        if (r.ec == std::errc{}) out.insert(out.end(), buf, r.ptr);
        else out.push_back('0');
        out.push_back(k < 2 ? ' ' : '\n');
      }
      if (!rgb.empty()) {
        out.pop_back();
        for (const std::uint8_t c : {rgb[i].r, rgb[i].g, rgb[i].b}) {
          out.push_back(' ');
          const auto r = std::to_chars(buf, buf + sizeof buf, static_cast<int>(c));
          if (r.ec == std::errc{}) out.insert(out.end(), buf, r.ptr);
        }
        out.push_back('\n');
      }
    }
  }
  return out;
}

/// @brief Encodes a `point_cloud`, with its colours when it has them.
/// @throw std::invalid_argument when the cloud is not `consistent()`.
[[nodiscard]] inline std::vector<std::uint8_t> encode_ply(const point_cloud& cloud, ply_format format) {
  if (!cloud.consistent()) throw std::invalid_argument("encode_ply: point_cloud channels differ in size");
  return encode_ply(cloud.xyz, format, std::span<const rgb8>(cloud.rgb));
}

namespace detail {
/// @brief `invalid_argument` with the index of the first point with a non-finite coordinate:
/// `read_ply` refuses such a file, so `write_ply` does not write one.
template <point_cloud_like C>
[[nodiscard]] result<void> check_finite_for_ply(const C& cloud) {
  const std::size_t n = traits::size(cloud);
  for (std::size_t i = 0; i < n; ++i)
    if (!traits::point(cloud, i).allFinite())
      return make_error(core_errc::invalid_argument,
                        "point " + std::to_string(i) + " has a non-finite coordinate (PLY readers, gvla's too, refuse it)",
                        std::nullopt, i);
  return {};
}
}  // namespace detail

/// @brief Writes `encode_ply(cloud, format)` to `path`.
/// @return `io_error` on failure; `invalid_argument` (with the point's index, nothing
///         written) for a point with a NaN or infinite coordinate, which `read_ply` would
///         refuse (drop such points first, e.g. with `point_cloud::select`).
[[nodiscard]] inline result<void> write_ply(const std::filesystem::path& path, const point_cloud& cloud,
                                            ply_format format = ply_format::binary_little_endian) {
  if (auto ok = detail::check_finite_for_ply(cloud.xyz); !ok) return ok;
  return write_file_bytes(path, encode_ply(cloud, format));
}

/// @brief Writes any cloud (with optional colours) to `path`. @return as above.
template <point_cloud_like C>
[[nodiscard]] result<void> write_ply(const std::filesystem::path& path, const C& cloud, ply_format format,
                                     std::span<const rgb8> rgb = {}) {
  if (auto ok = detail::check_finite_for_ply(cloud); !ok) return ok;
  return write_file_bytes(path, encode_ply(cloud, format, rgb));
}

}  // namespace gvla::io
