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
///    header with another column count, a `.npy` shape with another column count, an
///    `object_id` that is not an integer of magnitude at most 2^31 (-1: unknown), which no
///    label could match;
///  - `core_errc::too_large`: more than `max_grasp_rows` rows.
/// An empty file (no data rows) is not an error: it gives zero rows.
///
/// **Candidates JSON** (`parse_candidates_json`): either an object
/// `{"convention"?: "graspnet" | "contact-graspnet" | "canonical", "frame"?: "camera" | "world",
/// "candidates": [...]}` or a bare array of candidates; a candidate is an object
/// `{"T": 4x4 rows (metres), "width": m, "score"?: number (default 0), "depth"?: m (default 0)}`.
/// A key the format does not name is `bad_format` (the message names it): a misspelt
/// `"frme"` would otherwise read camera poses as world poses, and a misspelt `"depht"`
/// would give every candidate depth 0. The pose is kept exactly as written (no check of its rotation
/// here: the collision filter rejects, or with `fail_on_invalid` refuses, a candidate whose
/// rotation is not orthonormal, after re-orthonormalising one within 1e-3). The text is read
/// by the bounded JSON reader (`candidates_json_limits`): larger than
/// `max_candidates_json_bytes`, nested deeper than 16 levels or more than 4 Mi values is
/// `core_errc::too_large` with the byte offset; not JSON (a number beyond a double such as
/// 1e400, a NaN, trailing text) is `bad_format` with the byte offset; a value of the wrong
/// type, a missing `T` / `width` / `candidates`, an unknown key, convention or frame is
/// `bad_format` (with `index` = the candidate for a candidate's fields).
///
/// Thread-safe: no shared state.

#include "gvla/core/result.hpp"
#include "gvla/grasp/conventions.hpp"
#include "gvla/grasp/grasp.hpp"
#include "gvla/io/depth_file.hpp"
#include "gvla/io/file.hpp"
#include "gvla/text/json_reader.hpp"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <charconv>
#include <cmath>
#include <cstddef>
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <optional>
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

/// @brief Whether an object_id value is an integer of magnitude at most 2^31.
[[nodiscard]] inline bool integral_id(double v) noexcept { return std::abs(v) <= 2147483648.0 && std::floor(v) == v; }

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
      if (k == graspnet_row_size - 1 && !detail::integral_id(v))
        return make_error(grasp_errc::bad_row, "CSV column 16 (object_id) is not an integer in [-2^31, 2^31]", field_offset, row);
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
    if (i % graspnet_row_size == graspnet_row_size - 1 && !detail::integral_id(v))
      return make_error(grasp_errc::bad_row, "column 16 (object_id) is not an integer in [-2^31, 2^31]", h->data_offset + i * item,
                        i / graspnet_row_size);
    out.values[i] = v;
  }
  return out;
}

/// @brief Reads a GraspNet CSV file.
[[nodiscard]] inline result<graspnet_rows> read_graspnet_csv(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(parse_graspnet_csv(std::string_view(reinterpret_cast<const char*>(bytes->data()), bytes->size())), path);
}

/// @brief Reads a GraspNet `.npy` file.
[[nodiscard]] inline result<graspnet_rows> read_graspnet_npy(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(decode_graspnet_npy(*bytes), path);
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

/// @brief Largest candidates JSON text accepted: 64 MiB (`core_errc::too_large` above).
inline constexpr std::uint64_t max_candidates_json_bytes = std::uint64_t{64} << 20;

/// @brief The frame a candidates file gives its poses in.
enum class grasp_pose_frame : std::uint8_t { world, camera };

/// @brief What a candidates JSON holds (see the file doc). `candidates[i].T_world_grasp`
/// is the file's `T` of element `i` as written, in `convention` and `frame`.
struct candidates_file {
  std::vector<grasp_candidate> candidates;
  std::optional<grasp_convention> convention{};  ///< the file's "convention", absent when it has none
  std::optional<grasp_pose_frame> frame{};       ///< the file's "frame", absent when it has none
};

/// @brief The bounds of a candidates read: `max_candidates_json_bytes`, depth 16, 4 Mi values
/// (a candidate is about 25 values, so some 160 000 candidates; peak memory about
/// 100 bytes x values + the text).
[[nodiscard]] inline text::json_limits candidates_json_limits() {
  text::json_limits lim;
  lim.max_bytes = static_cast<std::size_t>(max_candidates_json_bytes);
  lim.max_depth = 16;
  lim.max_values = std::size_t{4} << 20;
  return lim;
}

/// @brief Parses a convention name: graspnet, contact-graspnet (or contact_graspnet), canonical.
[[nodiscard]] inline std::optional<grasp_convention> parse_grasp_convention(std::string_view s) noexcept {
  if (s == "graspnet") return grasp_convention::graspnet;
  if (s == "contact-graspnet" || s == "contact_graspnet") return grasp_convention::contact_graspnet;
  if (s == "canonical") return grasp_convention::canonical;
  return std::nullopt;
}

namespace detail {

[[nodiscard]] inline error candidate_error(std::string message, std::optional<std::size_t> index = std::nullopt) {
  return error{make_error_code(core_errc::bad_format), std::move(message), std::nullopt, index};
}

/// @brief A 4x4 array of numbers (`what` names it in messages), as written.
[[nodiscard]] inline result<Eigen::Matrix4d> json_pose4(const nlohmann::json& j, std::string_view what) {
  const auto bad = [&] { return make_error(core_errc::bad_format, std::string(what) + ": a pose is a 4x4 array of rows of numbers"); };
  if (!j.is_array() || j.size() != 4) return bad();
  Eigen::Matrix4d T;
  for (std::size_t r = 0; r < 4; ++r) {
    const nlohmann::json& row = j[r];
    if (!row.is_array() || row.size() != 4) return bad();
    for (std::size_t c = 0; c < 4; ++c) {
      if (!row[c].is_number()) return bad();
      T(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = row[c].get<double>();
    }
  }
  return T;
}

/// @brief The number at `o[key]`, `def` when absent (an error when absent and no default).
[[nodiscard]] inline result<double> json_field_number(const nlohmann::json& o, const char* key,
                                                      std::optional<double> def = std::nullopt) {
  const auto it = o.find(key);
  if (it == o.end()) {
    if (def) return *def;
    return make_error(core_errc::bad_format, std::string("missing \"") + key + "\"");
  }
  if (!it->is_number()) return make_error(core_errc::bad_format, std::string("\"") + key + "\" must be a number");
  return it->get<double>();
}

}  // namespace detail

/// @brief Reads candidates from a parsed JSON value (see the file doc for the layout and errors).
[[nodiscard]] inline result<candidates_file> candidates_from_json(const nlohmann::json& j) {
  candidates_file out;
  const nlohmann::json* list = &j;
  if (j.is_object()) {
    if (auto k = text::first_unknown_key(j, {"convention", "frame", "candidates"}))
      return forward_error(detail::candidate_error("unknown key \"" + text::detail::printable_key(*k) +
                                                   "\" (the keys are \"convention\", \"frame\" and \"candidates\")"));
    if (const auto it = j.find("convention"); it != j.end()) {
      const auto c = it->is_string() ? parse_grasp_convention(it->get_ref<const std::string&>()) : std::nullopt;
      if (!c) return forward_error(detail::candidate_error("\"convention\" must be graspnet, contact-graspnet or canonical"));
      out.convention = *c;
    }
    if (const auto it = j.find("frame"); it != j.end()) {
      if (!it->is_string() || (*it != "camera" && *it != "world"))
        return forward_error(detail::candidate_error("\"frame\" must be camera or world"));
      out.frame = *it == "camera" ? grasp_pose_frame::camera : grasp_pose_frame::world;
    }
    const auto it = j.find("candidates");
    if (it == j.end()) return forward_error(detail::candidate_error("missing \"candidates\""));
    list = &*it;
  }
  if (!list->is_array()) return forward_error(detail::candidate_error("candidates must be an array"));
  out.candidates.reserve(list->size());
  for (std::size_t i = 0; i < list->size(); ++i) {
    const nlohmann::json& o = (*list)[i];
    const auto fail_at = [i](const error& e) { return forward_error(error{e.code, e.message, std::nullopt, i}); };
    if (!o.is_object()) return fail_at(detail::candidate_error("a candidate is an object"));
    if (auto k = text::first_unknown_key(o, {"T", "width", "score", "depth"}))
      return fail_at(detail::candidate_error("unknown key \"" + text::detail::printable_key(*k) +
                                             "\" (a candidate has \"T\", \"width\", \"score\" and \"depth\")"));
    const auto t = o.find("T");
    if (t == o.end()) return fail_at(detail::candidate_error("missing \"T\""));
    auto T = detail::json_pose4(*t, "T");
    if (!T) return fail_at(T.error());
    auto w = detail::json_field_number(o, "width");
    if (!w) return fail_at(w.error());
    auto s = detail::json_field_number(o, "score", 0.0);
    if (!s) return fail_at(s.error());
    auto d = detail::json_field_number(o, "depth", 0.0);
    if (!d) return fail_at(d.error());
    grasp_candidate c;
    c.T_world_grasp.matrix() = *T;
    c.width_m = *w;
    c.score = *s;
    c.depth_m = *d;
    out.candidates.push_back(c);
  }
  return out;
}

/// @brief Parses candidates JSON text (see the file doc) through the bounded JSON reader.
/// @return the candidates; `too_large` / `bad_format` with the byte offset for a text that is
///         too big, too deep or not JSON, and the errors of `candidates_from_json`.
/// Example: `auto f = gvla::io::parse_candidates_json(R"([{"T": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], "width": 0.04}])");`
[[nodiscard]] inline result<candidates_file> parse_candidates_json(std::string_view text) {
  auto parsed = text::read_json(text, candidates_json_limits(), "candidates JSON");
  if (!parsed) return forward_error(std::move(parsed.error()));
  return candidates_from_json(*parsed);
}

/// @brief `parse_candidates_json` of the file at `path` (`io_error` when it cannot be read,
/// `too_large` above `max_candidates_json_bytes`, checked before reading).
[[nodiscard]] inline result<candidates_file> read_candidates_json(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path, max_candidates_json_bytes);
  if (!bytes) return forward_error(std::move(bytes.error()));
  return in_file(parse_candidates_json(std::string_view(reinterpret_cast<const char*>(bytes->data()), bytes->size())), path);
}

}  // namespace gvla::io
