// SPDX-License-Identifier: Apache-2.0
#pragma once
// Shared helpers of the CLI subcommands that read frames from files: load a frame from
// --camera/--depth/--depth-f32/--rgb/--mask/--label, turn points and clouds into JSON, and
// write PLY files.

#include "cli.hpp"

#include "gvla/core/camera.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/io/camera_json.hpp"
#include "gvla/io/depth_file.hpp"
#include "gvla/io/frame.hpp"
#include "gvla/io/png.hpp"
#include "gvla/io/ply.hpp"

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace gvla::cli {

/// The options `load_frame` reads (add them to a command's `options`).
inline const std::set<std::string> frame_options = {"frame", "camera", "depth", "depth-f32", "rgb", "mask", "label"};

/// The --help text of those options.
inline const char* frame_options_help =
    "  --frame FILE      a camera JSON that names its files (depth_png / depth_npy / depth_bin,\n"
    "                    color, seg; see gvla/io/frame.hpp), instead of --camera, --depth and\n"
    "                    --rgb; a colour image at k x the depth's size or with its own\n"
    "                    color_camera is registered onto the depth grid; --label V then picks\n"
    "                    the frame's labels\n"
    "  --camera FILE     camera JSON: width, height, fx, fy, cx, cy (or K), depth_scale,\n"
    "                    optional 4x4 T_world_camera (required)\n"
    "  --depth FILE      depth image: a 16-bit gray PNG in units (metres = value / depth_scale,\n"
    "                    e.g. millimetres with depth_scale 1000), or a .npy array: '<f4' metres\n"
    "                    or '<u2' units, shape (H, W) or (H, W, 1)\n"
    "  --depth-f32 FILE  raw little-endian float32 metres, row-major, width x height of the camera\n"
    "  --rgb FILE        8-bit RGB PNG registered to the depth (optional)\n"
    "  --mask FILE       8-bit gray PNG: a binary mask (non-zero = set), or instance labels with\n"
    "                    --label; a 16-bit gray PNG holds uint16 labels and needs --label\n"
    "  --label V         with --mask: use the pixels whose label equals V\n";

/// A frame read from files (owning).
struct loaded_frame {
  io::camera_file camera;
  std::variant<image<float>, image<std::uint16_t>> depth;
  std::string depth_source;  ///< "png_u16", "npy_f32", "npy_u16" or "raw_f32"
  float depth_scale{1.0f};   ///< units per metre of `depth` (1 for float metres)
  std::optional<image<rgb8>> rgb;
  std::optional<std::variant<image<std::uint8_t>, image<std::uint16_t>>> mask;
  std::optional<std::uint16_t> label;
};

/// What `demo` and `eval` say when they assume the pose (`assume_looking_down`).
inline constexpr const char* looking_down_note =
    "assumed: the camera JSON has no T_world_camera, so the camera is taken to look down on the table "
    "(world = the camera frame turned over: x right, y up the image, z toward the camera)";

/// Without a pose in the camera JSON, "up" is unknown; `demo` and `eval` then take the
/// camera to look down on the scene: `T_world_camera` = the rotation by 180 degrees about the
/// camera's x axis (world z toward the camera), so grasps approach along the view and paths
/// lift toward the camera. Returns true when it set the pose (a file's pose is kept).
inline bool assume_looking_down(io::camera_file& c) {
  if (c.has_T_world_camera) return false;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
  c.cam.T_world_camera = T;
  return true;
}

/// A usage problem found while reading the options (exit code 2), or a data error (exit 1).
struct load_failure {
  bool usage{false};
  gvla::error err;
};

inline int report(std::ostream& err, const load_failure& f) {
  return f.usage ? usage_error(err, f.err.message) : fail(err, f.err);
}

inline bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && std::equal(suffix.rbegin(), suffix.rend(), s.rbegin(), [](char a, char b) {
           return std::tolower(static_cast<unsigned char>(a)) == b;
         });
}

/// Checks a PNG's header against the camera before anything is decoded, so a small file
/// that claims a huge image (a PNG bomb) costs nothing: `shape_mismatch` when its size is
/// not the camera's.
[[nodiscard]] inline result<io::png_info> check_png_header(const std::string& path, int W, int H, const char* what) {
  auto info = io::read_png_info(path);
  if (!info) return forward_error(info.error());
  if (info->width != W || info->height != H)
    return make_error(core_errc::shape_mismatch, std::string(what) + " '" + path + "' is " + std::to_string(info->width) + "x" +
                                                     std::to_string(info->height) + ", the camera is " + std::to_string(W) +
                                                     "x" + std::to_string(H));
  return info;
}

/// Reads the frame named by the options. On failure returns the failure to report.
/// `without_labels` ends the message for --frame FILE --label V on a frame that names no
/// label image: what the command takes instead.
[[nodiscard]] inline tl::expected<loaded_frame, load_failure> load_frame(const args& a, bool need_mask = false,
                                                                         const char* without_labels = "give --mask FILE") {
  auto usage = [](std::string m) { return tl::unexpected<load_failure>(load_failure{true, error{{}, std::move(m)}}); };
  auto data = [](gvla::error e) { return tl::unexpected<load_failure>(load_failure{false, std::move(e)}); };
  const bool whole_frame = a.has("frame");
  if (whole_frame && (a.has("camera") || a.has("depth") || a.has("depth-f32") || a.has("rgb")))
    return usage("--frame FILE replaces --camera, --depth, --depth-f32 and --rgb");
  if (!whole_frame && !a.has("camera")) return usage("--camera FILE (or --frame FILE) is required");
  if (!whole_frame && a.has("depth") == a.has("depth-f32")) return usage("give exactly one of --depth FILE and --depth-f32 FILE");
  if (need_mask && !a.has("mask") && !(whole_frame && a.has("label")))
    return usage("--mask FILE is required (or --frame FILE --label V)");
  if (a.has("label") && !a.has("mask") && !whole_frame) return usage("--label needs --mask (or --frame)");

  loaded_frame f;
  std::optional<image<std::uint8_t>> frame_labels;
  if (whole_frame) {
    // The library's loader: the camera JSON names the files; colour registered onto the depth grid.
    auto lf = io::load_frame(*a.get("frame"));
    if (!lf) return data(lf.error());
    f.camera = lf->camera;
    f.depth = std::move(lf->depth);
    f.depth_source = "frame, colour " + std::string(io::to_string(lf->registration));
    f.rgb = std::move(lf->rgb);
    frame_labels = std::move(lf->labels);
  } else {
  auto cam = io::read_camera_json(*a.get("camera"));
  if (!cam) return data(cam.error());
  f.camera = *cam;
  const int W = f.camera.cam.intrinsics.width, H = f.camera.cam.intrinsics.height;
  auto need_scale = [&]() -> result<float> {
    if (!f.camera.depth_scale)
      return make_error(core_errc::invalid_argument, "integer depth needs 'depth_scale' in the camera JSON");
    return *f.camera.depth_scale;
  };
  if (a.has("depth-f32")) {
    auto d = io::read_depth_f32_raw(*a.get("depth-f32"), W, H);
    if (!d) return data(d.error());
    f.depth = std::move(*d);
    f.depth_source = "raw_f32";
  } else {
    const std::string path = *a.get("depth");
    if (ends_with(path, ".npy")) {
      auto h = io::read_npy_header(path);
      if (!h) return data(h.error());
      if (h->descr == "<u2") {
        auto d = io::read_npy_u16(path);
        if (!d) return data(d.error());
        auto s = need_scale();
        if (!s) return data(s.error());
        f.depth = std::move(*d);
        f.depth_scale = *s;
        f.depth_source = "npy_u16";
      } else {
        auto d = io::read_npy_f32(path);  // reports a clear error for any other dtype
        if (!d) return data(d.error());
        f.depth = std::move(*d);
        f.depth_source = "npy_f32";
      }
    } else {
      if (auto h = check_png_header(path, W, H, "the depth PNG"); !h) return data(h.error());
      auto d = io::read_png_gray16(path);
      if (!d) return data(d.error());
      auto s = need_scale();
      if (!s) return data(s.error());
      f.depth = std::move(*d);
      f.depth_scale = *s;
      f.depth_source = "png_u16";
    }
  }
  // A .npy carries its own shape (a PNG's was checked from its header, a raw file is read
  // at the camera's size): it must be the camera's.
  const auto [dw, dh] = std::visit([](const auto& d) { return std::pair{d.width(), d.height()}; }, f.depth);
  if (dw != W || dh != H)
    return data(make_error(core_errc::shape_mismatch, "the depth '" + *a.get(a.has("depth") ? "depth" : "depth-f32") +
                                                          "' is " + std::to_string(dw) + "x" + std::to_string(dh) +
                                                          " (width x height), the camera is " + std::to_string(W) + "x" +
                                                          std::to_string(H))
                    .value());
  if (a.has("rgb")) {
    if (auto h = check_png_header(*a.get("rgb"), W, H, "the RGB PNG"); !h) return data(h.error());
    auto c = io::read_png_rgb8(*a.get("rgb"));
    if (!c) return data(c.error());
    f.rgb = std::move(*c);
  }
  }  // not --frame
  const int W = f.camera.cam.intrinsics.width, H = f.camera.cam.intrinsics.height;
  if (a.has("label")) {
    bool bad = false;
    auto v = a.number<long>("label", bad);
    if (bad || !v || *v < 0 || *v > 65535) return usage("--label must be an integer in [0, 65535]");
    f.label = static_cast<std::uint16_t>(*v);
  }
  if (a.has("mask")) {
    const std::string path = *a.get("mask");
    auto info = check_png_header(path, W, H, "the mask PNG");
    if (!info) return data(info.error());
    if (info->bit_depth == 16) {
      if (!f.label) return usage("a 16-bit mask holds labels: give --label V");
      auto m = io::read_png_gray16(path);
      if (!m) return data(m.error());
      f.mask = std::move(*m);
    } else {
      auto m = io::read_png_gray8(path);
      if (!m) return data(m.error());
      if (f.label && *f.label > 255) return usage("--label must be in [0, 255] for an 8-bit mask");
      f.mask = std::move(*m);
    }
  } else if (whole_frame && f.label) {
    if (!frame_labels)
      return data(make_error(core_errc::bad_format,
                             std::string("the frame's camera JSON names no label image ('seg' or 'labels'): ") + without_labels)
                      .value());
    if (*f.label > 255) return usage("--label must be in [0, 255] for the frame's 8-bit labels");
    f.mask = std::move(*frame_labels);
  }
  return f;
}

/// Where the frame's mask came from, for the JSON reports: the --mask file, or the frame's
/// own label image (--frame FILE --label V).
inline std::string mask_source(const args& a) { return a.has("mask") ? *a.get("mask") : std::string("the frame's labels"); }

/// Calls `fn(depth_view<T>)` with the frame's depth.
template <class F>
decltype(auto) with_depth(const loaded_frame& f, F&& fn) {
  if (const auto* d = std::get_if<image<float>>(&f.depth)) return fn(depth_view<float>(d->view()));
  const auto& u = std::get<image<std::uint16_t>>(f.depth);
  return fn(depth_view<std::uint16_t>(u.view(), f.depth_scale));
}

/// Calls `fn(mask)` with a `binary_mask`, `label_mask<uint8_t>` or `label_mask<uint16_t>`.
/// @pre `f.mask` is set.
template <class F>
decltype(auto) with_mask(const loaded_frame& f, F&& fn) {
  if (const auto* m = std::get_if<image<std::uint8_t>>(&*f.mask)) {
    if (f.label) return fn(label_mask<std::uint8_t>{m->view(), static_cast<std::uint8_t>(*f.label)});
    return fn(binary_mask{m->view()});
  }
  return fn(label_mask<std::uint16_t>{std::get<image<std::uint16_t>>(*f.mask).view(), *f.label});
}

/// The depth part of a frame summary.
inline nlohmann::json depth_json(const loaded_frame& f) {
  return with_depth(f, [&](const auto& d) {
    std::size_t valid = 0;
    for (int y = 0; y < d.height(); ++y)
      for (int x = 0; x < d.width(); ++x) valid += d.metres(x, y) == d.metres(x, y) ? 1 : 0;  // not NaN
    nlohmann::json j{{"source", f.depth_source}, {"width", d.width()},       {"height", d.height()},
                     {"depth_scale", f.depth_scale}, {"valid_pixels", valid}};
    // `depth_scale` is of the depth as loaded (1: float metres, as a whole frame is read);
    // the camera file's own scale, for its integer depth file, is given beside it.
    if (f.camera.depth_scale) j["camera_depth_scale"] = *f.camera.depth_scale;
    return j;
  });
}

inline nlohmann::json vec_json(const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); }
inline nlohmann::json vec_json(const Eigen::Vector2d& v) { return nlohmann::json::array({v.x(), v.y()}); }

/// count, bounds (min, max) and per-axis median of a cloud.
inline nlohmann::json cloud_json(const point_cloud& c, const char* frame) {
  nlohmann::json j{{"count", c.size()}, {"frame", frame}};
  if (c.empty()) return j;
  Eigen::Vector3f lo = c.xyz.front(), hi = c.xyz.front();
  for (const auto& p : c.xyz) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  Eigen::Vector3d med;
  std::vector<float> v(c.size());
  for (int k = 0; k < 3; ++k) {
    for (std::size_t i = 0; i < c.size(); ++i) v[i] = c.xyz[i][k];
    auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
    std::nth_element(v.begin(), mid, v.end());
    med[k] = *mid;
  }
  j["bounds"] = {{"min", vec_json(Eigen::Vector3d(lo.cast<double>()))}, {"max", vec_json(Eigen::Vector3d(hi.cast<double>()))}};
  j["median"] = vec_json(med);
  return j;
}

/// Parses "u,v" (continuous pixel coordinates).
inline std::optional<Eigen::Vector2d> parse_uv(const std::string& s) {
  const auto comma = s.find(',');
  if (comma == std::string::npos) return std::nullopt;
  double u = 0, v = 0;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  auto r1 = std::from_chars(b, b + comma, u);
  auto r2 = std::from_chars(b + comma + 1, e, v);
  if (r1.ec != std::errc() || r1.ptr != b + comma || r2.ec != std::errc() || r2.ptr != e) return std::nullopt;
  return Eigen::Vector2d(u, v);
}

/// Writes the cloud to `--ply FILE` when given, as `--ply-format binary|ascii` (default binary).
/// Returns the path written, or an error; `std::nullopt` when no --ply was given.
[[nodiscard]] inline result<std::optional<std::string>> maybe_write_ply(const args& a, const point_cloud& c) {
  if (!a.has("ply")) return std::optional<std::string>{};
  const std::string fmt = a.get_or("ply-format", "binary");
  if (fmt != "binary" && fmt != "ascii")
    return make_error(core_errc::invalid_argument, "--ply-format must be binary or ascii");
  auto ok = io::write_ply(*a.get("ply"), c,
                          fmt == "ascii" ? io::ply_format::ascii : io::ply_format::binary_little_endian);
  if (!ok) return forward_error(ok.error());
  return std::optional<std::string>(*a.get("ply"));
}

}  // namespace gvla::cli
