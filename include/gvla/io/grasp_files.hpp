// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Readers of grasp candidate files in the GraspNet 17-column layout (graspnetAPI's
/// `GraspGroup.grasp_group_array`): CSV text and NumPy `.npy` arrays.
///
/// Row layout (see `gvla/grasp/conventions.hpp`):
/// `score, width, height, depth, r00 r01 r02 r10 r11 r12 r20 r21 r22, tx ty tz, object_id`
/// (rotation row-major, metres, in the frame the producer used, usually the camera frame).
///
/// **CSV**: one row per line, 17 comma-separated numbers (spaces / tabs around a field are
/// ignored; `\n` or `\r\n` line ends; empty lines are skipped). The first non-empty line may
/// be a header: when its first field is not a number and no field starts like one (a digit,
/// sign or point) it must have 17 fields and is kept as the column names. Numbers are parsed with `std::from_chars` (locale-independent).
///
/// **NPY**: format 1.0 / 2.0 / 3.0 (header parsed by `io::parse_npy_header`), dtype `'<f8'`
/// or `'<f4'`, C order, shape `(N, 17)` or `(17,)` (one row).
///
/// **Errors** (nothing is silently skipped or repaired):
///  - `core_errc::io_error` / `too_large`: the file cannot be read / is above the size limit;
///  - `core_errc::bad_format`: not a `.npy` (magic, version, header dict, implausible header
///    length), an unsupported dtype or Fortran order, a data size that differs from the shape
///    (truncated or trailing bytes), a CSV line longer than `max_csv_line_bytes`;
///  - `grasp_errc::bad_row`: a row without 17 values (`index` = the data row, `offset` = the
///    byte offset of its line for CSV), a field that is not a number, a non-finite value, a
///    header with another column count, a `.npy` shape with another column count;
///  - `core_errc::too_large`: more than `max_grasp_rows` rows.
/// An empty file (no data rows) is not an error: it gives zero rows.
///
/// Thread-safe: no shared state.

#include "gvla/core/result.hpp"
#include "gvla/grasp/conventions.hpp"
#include "gvla/grasp/grasp.hpp"
#include "gvla/io/depth_file.hpp"
#include "gvla/io/file.hpp"

#include <Eigen/Geometry>

#include <charconv>
#include <cmath>
#include <cstddef>
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace gvla::io {

/// @brief Most rows a grasp file may hold (`core_errc::too_large` above).
inline constexpr std::size_t max_grasp_rows = std::size_t{1} << 22;

/// @brief Longest accepted CSV line, bytes (`core_errc::bad_format` above).
inline constexpr std::size_t max_csv_line_bytes = std::size_t{1} << 16;

/// @brief GraspNet rows: `values` holds `rows() * 17` finite doubles, row-major.
struct graspnet_rows {
  std::vector<double> values;
  std::vector<std::string> header;  ///< CSV column names when the file had a header line, else empty

  [[nodiscard]] std::size_t rows() const noexcept { return values.size() / graspnet_row_size; }
  /// @brief Row `i` (17 values). @pre `i < rows()`.
  [[nodiscard]] std::span<const double> row(std::size_t i) const noexcept {
    return std::span<const double>(values).subspan(i * graspnet_row_size, graspnet_row_size);
  }
  /// @brief The object id column of row `i` (GraspNet: -1 when unknown). @pre `i < rows()`.
  [[nodiscard]] double object_id(std::size_t i) const noexcept { return values[i * graspnet_row_size + 16]; }
};

namespace detail {

[[nodiscard]] inline std::string_view trim_field(std::string_view s) noexcept {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

/// @brief Parses a whole field as a double; false unless every byte is consumed.
[[nodiscard]] inline bool parse_field(std::string_view f, double& v) noexcept {
  if (f.empty()) return false;
  if (f.front() == '+') f.remove_prefix(1);  // from_chars does not accept a leading '+'
  const auto [p, ec] = std::from_chars(f.data(), f.data() + f.size(), v);
  return ec == std::errc() && p == f.data() + f.size();
}

}  // namespace detail

/// @brief Parses GraspNet rows from CSV text (see the file doc).
/// Example: `auto rows = gvla::io::parse_graspnet_csv(text); auto c = gvla::from_graspnet_array(...)`
[[nodiscard]] inline result<graspnet_rows> parse_graspnet_csv(std::string_view text) {
  graspnet_rows out;
  std::size_t pos = 0;
  bool first = true;
  std::vector<std::string_view> fields;
  fields.reserve(graspnet_row_size + 1);
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::size_t line_offset = pos;
    const std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    if (line.size() > max_csv_line_bytes)
      return make_error(core_errc::bad_format, "CSV line longer than " + std::to_string(max_csv_line_bytes) + " bytes",
                        line_offset);
    if (detail::trim_field(line).empty()) continue;
    fields.clear();
    std::size_t b = 0;
    for (;;) {
      const std::size_t c = line.find(',', b);
      fields.push_back(detail::trim_field(line.substr(b, c == std::string_view::npos ? line.size() - b : c - b)));
      if (c == std::string_view::npos || fields.size() > graspnet_row_size) break;
      b = c + 1;
    }
    double v = 0.0;
    // A header names its columns: no field starts like a number (so "1e400" or "0x10" in
    // the first row is a bad row, not a header that silently drops the row).
    const auto numeric_start = [](std::string_view f) {
      return !f.empty() && ((f[0] >= '0' && f[0] <= '9') || f[0] == '+' || f[0] == '-' || f[0] == '.');
    };
    if (first && !detail::parse_field(fields.front(), v) && std::none_of(fields.begin(), fields.end(), numeric_start)) {
      first = false;
      if (fields.size() != graspnet_row_size)
        return make_error(grasp_errc::bad_row,
                          "the CSV header has " + std::string(fields.size() > graspnet_row_size ? "more than 17" :
                                                              std::to_string(fields.size())) + " columns, expected 17",
                          line_offset);
      for (const auto f : fields) out.header.emplace_back(f);
      continue;
    }
    first = false;
    const std::size_t row = out.rows();
    if (fields.size() != graspnet_row_size)
      return make_error(grasp_errc::bad_row,
                        "CSV row has " + std::string(fields.size() > graspnet_row_size ? "more than 17" :
                                                     std::to_string(fields.size())) + " values, expected 17",
                        line_offset, row);
    if (row >= max_grasp_rows)
      return make_error(core_errc::too_large, "more than " + std::to_string(max_grasp_rows) + " grasp rows",
                        line_offset, row);
    for (std::size_t k = 0; k < graspnet_row_size; ++k) {
      const std::size_t field_offset = line_offset + static_cast<std::size_t>(fields[k].data() - line.data());
      if (!detail::parse_field(fields[k], v))
        return make_error(grasp_errc::bad_row, "CSV column " + std::to_string(k) + " is not a number: '" +
                                                   std::string(fields[k].substr(0, 32)) + "'",
                          field_offset, row);
      if (!std::isfinite(v))
        return make_error(grasp_errc::bad_row, "CSV column " + std::to_string(k) + " is not finite", field_offset, row);
      out.values.push_back(v);
    }
  }
  return out;
}

/// @brief Decodes GraspNet rows from `.npy` bytes (see the file doc).
[[nodiscard]] inline result<graspnet_rows> decode_graspnet_npy(std::span<const std::uint8_t> bytes) {
  auto h = parse_npy_header(bytes);
  if (!h) return forward_error(std::move(h.error()));
  std::size_t item = 0;
  if (h->descr == "<f8")
    item = 8;
  else if (h->descr == "<f4")
    item = 4;
  else
    return make_error(core_errc::bad_format, "grasp .npy dtype is '" + h->descr + "', expected '<f8' or '<f4'");
  if (h->fortran_order) return make_error(core_errc::bad_format, "Fortran-order .npy arrays are not supported");
  std::uint64_t rows = 0;
  if (h->shape.size() == 2 && h->shape[1] == graspnet_row_size)
    rows = h->shape[0];
  else if (h->shape.size() == 1 && h->shape[0] == graspnet_row_size)
    rows = 1;
  else {
    std::string shape = "(";
    for (std::size_t i = 0; i < h->shape.size(); ++i) shape += (i ? ", " : "") + std::to_string(h->shape[i]);
    shape += h->shape.size() == 1 ? ",)" : ")";
    return make_error(grasp_errc::bad_row, "grasp .npy shape " + shape + " is not (N, 17)");
  }
  if (rows > max_grasp_rows)
    return make_error(core_errc::too_large, "more than " + std::to_string(max_grasp_rows) + " grasp rows");
  const std::uint64_t need = rows * graspnet_row_size * item;
  const std::uint64_t have = bytes.size() - h->data_offset;
  if (have != need)
    return make_error(core_errc::bad_format,
                      ".npy header says " + std::to_string(need) + " data bytes but the file holds " +
                          std::to_string(have) + (have < need ? " (truncated)" : " (trailing bytes)"),
                      h->data_offset);
  graspnet_rows out;
  out.values.resize(static_cast<std::size_t>(rows) * graspnet_row_size);
  const std::uint8_t* p = bytes.data() + h->data_offset;
  for (std::size_t i = 0; i < out.values.size(); ++i) {
    const double v = item == 8 ? detail::load_le_f64(p + 8 * i) : static_cast<double>(detail::load_le_f32(p + 4 * i));
    if (!std::isfinite(v))
      return make_error(grasp_errc::bad_row, "column " + std::to_string(i % graspnet_row_size) + " is not finite",
                        h->data_offset + i * item, i / graspnet_row_size);
    out.values[i] = v;
  }
  return out;
}

/// @brief Reads a GraspNet CSV file.
[[nodiscard]] inline result<graspnet_rows> read_graspnet_csv(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return parse_graspnet_csv(std::string_view(reinterpret_cast<const char*>(bytes->data()), bytes->size()));
}

/// @brief Reads a GraspNet `.npy` file.
[[nodiscard]] inline result<graspnet_rows> read_graspnet_npy(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return decode_graspnet_npy(*bytes);
}

/// @brief Reads a GraspNet grasp file by its extension: `.npy` as NumPy, anything else as CSV.
[[nodiscard]] inline result<graspnet_rows> read_graspnet_file(const std::filesystem::path& path) {
  return path.extension() == ".npy" ? read_graspnet_npy(path) : read_graspnet_csv(path);
}

/// @brief The rows as canonical candidates in the world frame.
/// @param rows GraspNet rows expressed in some frame F (usually the camera)
/// @param T_world_frame maps F to the world (`T_world_camera` for camera-frame rows)
/// @return the candidates, or the conversion's `grasp_errc` with `index` = the row.
[[nodiscard]] inline result<std::vector<grasp_candidate>> graspnet_rows_to_candidates(
    const graspnet_rows& rows, const Eigen::Isometry3d& T_world_frame) {
  auto c = from_graspnet_array(std::span<const double>(rows.values));
  if (!c) return c;
  for (grasp_candidate& g : *c) g.T_world_grasp = T_world_frame * g.T_world_grasp;
  return c;
}

}  // namespace gvla::io
