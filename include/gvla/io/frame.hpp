// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Loading an RGB-D frame from disk: the camera JSON and the files it names (or
/// paths given), with the colour image registered onto the depth grid.
///
/// The camera JSON is the one of `camera_json.hpp` (the depth camera's intrinsics, depth
/// scale, `T_world_camera`); these optional keys name the files, relative to the JSON's folder:
/// ```
/// "depth_npy": "depth.npy",     // float32 metres or uint16 units ('<f4' / '<u2')
/// "depth_bin": "depth.bin",     // raw float32 little-endian metres, height x width
/// "depth_png": "depth.png",     // 16-bit PNG in units: metres = value * (1 / depth_scale) (required then)
/// "depth": "file",              // any of the three, by its extension (.npy, .bin, .png)
/// "color": "rgb.png",           // also "colour" or "rgb": 8-bit RGB (RGBA: alpha dropped, gray: expanded)
/// "seg": "labels.png",          // also "labels", "label", "mask": 8-bit instance labels
/// "color_camera": { "width": .., "height": .., "fx": .., "fy": .., "cx": .., "cy": ..,   // also "colour_camera"
///                   "T_depth_colour": [[..4x4 rows..]] }   // the colour camera's pose in the depth camera's frame
/// ```
/// When several depth keys are present the first of `depth_npy`, `depth_bin`, `depth_png`,
/// `depth` is read (exact metres before rounded units). Paths in `frame_load_options::paths`
/// replace the JSON's.
///
/// **Colour registration.** The stages take colour on the depth grid. With a
/// `color_camera`, the colour image is registered with `align_to_depth` (depth pixels the
/// colour camera does not see are black and 0 in `rgb_valid`). Without one: a colour image of
/// the depth's size is taken as is; one of exactly k times the depth's size (k = 2..8, both
/// sides) is taken as the depth camera at k times the resolution (`scaled_intrinsics`, as
/// the PhoXi's colour image), with a note in `loaded_frame::notes`; any other size is
/// `core_errc::shape_mismatch` asking for a `color_camera`. A label image of the depth's size
/// is taken as is; one of the colour image's size is registered like the colour.
///
/// Errors: those of the readers (`io_error` naming the file, `bad_format`, `too_large`),
/// `bad_format` when no depth file is named or a file key is not a string (null and "" are
/// absent), `shape_mismatch` when the depth's size is not
/// the camera's or the colour/label sizes fit no rule above, `invalid_argument` for a
/// 16-bit depth PNG without a `depth_scale`.
///
/// Every PNG's size is read from its header and checked against these rules before it is
/// decoded, so a small file that claims a huge image costs nothing.
///
/// Thread-safety: no shared state. Memory: the images, plus one float per colour pixel
/// while registering.

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/rgbd_view.hpp"
#include "gvla/geometry/align_to_depth.hpp"
#include "gvla/io/camera_json.hpp"
#include "gvla/io/depth_file.hpp"
#include "gvla/io/file.hpp"
#include "gvla/io/png.hpp"
#include "gvla/text/json_reader.hpp"

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla::io {

/// @brief Paths that replace the camera JSON's (empty: use the JSON's key).
struct frame_paths {
  std::filesystem::path depth{};   ///< .npy, .bin (raw float32) or .png (16-bit units)
  std::filesystem::path colour{};  ///< 8-bit RGB PNG
  std::filesystem::path labels{};  ///< 8-bit label PNG
};

/// @brief Settings of `load_frame`.
struct frame_load_options {
  frame_paths paths{};
  align_options align{};  ///< for registering the colour (and labels) onto the depth grid

  /// @brief Nothing, or `core_errc::invalid_settings` naming the field.
  [[nodiscard]] result<void> validate() const {
    return nested_settings(core_errc::invalid_settings, "frame_load_options::align", align.validate());
  }
};

/// @brief How the colour image reached the depth grid.
enum class colour_registration {
  none,      ///< no colour image: `rgb` is black, `rgb_valid` all 0
  same_grid, ///< the colour image has the depth's size and is taken as is
  scaled,    ///< the depth camera at k times the resolution (`scaled_intrinsics`)
  registered ///< a colour camera of its own (`color_camera`), registered with `align_to_depth`
};

[[nodiscard]] constexpr std::string_view to_string(colour_registration r) noexcept {
  switch (r) {
    case colour_registration::none: return "none";
    case colour_registration::same_grid: return "same_grid";
    case colour_registration::scaled: return "scaled";
    case colour_registration::registered: return "registered";
  }
  return "unknown";
}

/// @brief A frame on the depth grid, owning its images.
struct loaded_frame {
  camera_file camera;                         ///< the depth camera (intrinsics, depth scale, pose)
  image<float> depth;                         ///< metres, 0 where invalid
  image<rgb8> rgb;                            ///< colour on the depth grid (black where unseen)
  image<std::uint8_t> rgb_valid;              ///< 1 where the colour camera saw the depth pixel
  std::optional<image<std::uint8_t>> labels;  ///< instance labels on the depth grid, when named
  colour_registration registration{colour_registration::none};
  std::optional<pinhole> colour_intrinsics;   ///< the colour camera's (scaled or given)
  Eigen::Isometry3d T_colour_depth{Eigen::Isometry3d::Identity()};
  std::size_t colour_unseen{0};               ///< valid depth pixels the colour camera did not see
  std::vector<std::string> notes;             ///< what was assumed (a scaled colour camera, no colour, ...)
  std::vector<std::filesystem::path> files;   ///< the files read, in order

  /// @brief The frame as the stages take it (views into this object).
  [[nodiscard]] rgbd_view<float> view() const {
    return rgbd_view<float>{rgb.view(), depth_view<float>(depth.view()), camera.cam};
  }
};

namespace detail {

/// @brief Every key of `root` that names a file: each must be a string (null or "" is
/// taken as absent); another type is `bad_format` naming the key, not a key skipped.
[[nodiscard]] inline result<void> check_file_keys(const nlohmann::json& root) {
  for (const char* k : {"depth_npy", "depth_bin", "depth_png", "depth", "color", "colour", "rgb", "seg", "labels", "label",
                        "mask"}) {
    const auto it = root.find(k);
    if (it != root.end() && !it->is_string() && !it->is_null())
      return make_error(core_errc::bad_format,
                        std::string("camera JSON key '") + k + "' must name a file (a string), not a " + it->type_name());
  }
  return {};
}

[[nodiscard]] inline std::optional<std::string> json_file_key(const nlohmann::json& root,
                                                              std::initializer_list<const char*> keys) {
  for (const char* k : keys) {
    const auto it = root.find(k);
    if (it != root.end() && it->is_string() && !it->get_ref<const std::string&>().empty()) return it->get<std::string>();
  }
  return std::nullopt;
}

[[nodiscard]] inline result<image<float>> read_depth_any(const std::filesystem::path& p, const camera_file& cam,
                                                         std::string_view kind) {
  const int W = cam.cam.intrinsics.width, H = cam.cam.intrinsics.height;
  // Units to metres as the uint16 back-projection converts them (`units_to_metres`), so this
  // float frame and the same uint16 depth read on its own give the same points, bit for bit.
  const auto to_metres = [&](const image<std::uint16_t>& u) { return units_to_metres(u, *cam.depth_scale); };
  auto npy_to_metres = [&](const std::filesystem::path& f) -> result<image<float>> {
    auto h = read_npy_header(f);
    if (!h) return forward_error(std::move(h.error()));
    if (h->descr == "<u2") {
      if (!cam.depth_scale)
        return make_error(core_errc::invalid_argument, "a uint16 depth .npy needs the camera JSON's 'depth_scale'");
      auto u = read_npy_u16(f);
      if (!u) return forward_error(std::move(u.error()));
      return to_metres(*u);
    }
    return read_npy_f32(f);
  };
  std::string ext = p.extension().string();
  for (auto& c : ext) c = static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c);
  if (kind == "depth_npy" || (kind == "depth" && ext == ".npy")) return npy_to_metres(p);
  if (kind == "depth_bin" || (kind == "depth" && (ext == ".bin" || ext == ".raw"))) return read_depth_f32_raw(p, W, H);
  if (kind == "depth_png" || (kind == "depth" && ext == ".png")) {
    if (!cam.depth_scale)
      return make_error(core_errc::invalid_argument, "a 16-bit depth PNG needs the camera JSON's 'depth_scale'");
    // The size from the header, before anything is decoded (a small file may claim a huge image).
    auto info = read_png_info(p);
    if (!info) return forward_error(std::move(info.error()));
    if (info->width != W || info->height != H)
      return make_error(core_errc::shape_mismatch, "depth '" + p.string() + "' is " + std::to_string(info->width) + "x" +
                                                       std::to_string(info->height) + ", the camera " +
                                                       std::to_string(W) + "x" + std::to_string(H));
    auto u = read_png_gray16(p);
    if (!u) return forward_error(std::move(u.error()));
    return to_metres(*u);
  }
  return make_error(core_errc::bad_format, "depth file '" + p.string() + "': the extension must be .npy, .bin or .png");
}

[[nodiscard]] inline std::string size_text(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

}  // namespace detail

/// @brief Loads the frame described by the camera JSON at `camera_json` (see the file doc).
/// Example: `auto f = gvla::io::load_frame("scene/camera.json"); if (f) pipeline.run(f->view(), task);`
[[nodiscard]] inline result<loaded_frame> load_frame(const std::filesystem::path& camera_json,
                                                     const frame_load_options& options = {}) {
  if (auto ok = options.validate(); !ok) return forward_error(std::move(ok.error()));
  auto bytes = read_file_bytes(camera_json, max_camera_json_bytes);
  if (!bytes) return forward_error(std::move(bytes.error()));
  text::json_limits lim;
  lim.max_bytes = static_cast<std::size_t>(max_camera_json_bytes);
  lim.max_depth = 16;
  lim.max_values = 1u << 16;
  auto root = in_file(text::read_json(*bytes, lim, "camera JSON"), camera_json);
  if (!root) return forward_error(std::move(root.error()));
  auto cam = in_file(camera_from_json(*root), camera_json);
  if (!cam) return forward_error(std::move(cam.error()));

  loaded_frame out;
  out.camera = std::move(*cam);
  if (auto ok = in_file(detail::check_file_keys(*root), camera_json); !ok) return forward_error(std::move(ok.error()));
  const pinhole& K = out.camera.cam.intrinsics;
  const std::filesystem::path dir = camera_json.parent_path();
  const auto resolve = [&](const std::string& name) { return dir / std::filesystem::path(name); };

  // Depth.
  std::filesystem::path depth_path;
  std::string depth_kind = "depth";
  if (!options.paths.depth.empty()) {
    depth_path = options.paths.depth;
  } else {
    for (const char* k : {"depth_npy", "depth_bin", "depth_png", "depth"})
      if (auto n = detail::json_file_key(*root, {k})) {
        depth_path = resolve(*n);
        depth_kind = k;
        break;
      }
  }
  if (depth_path.empty())
    return make_error(core_errc::bad_format,
                      "camera JSON names no depth file ('depth_npy', 'depth_bin', 'depth_png' or 'depth') and none was given");
  auto depth = detail::read_depth_any(depth_path, out.camera, depth_kind);
  if (!depth) return forward_error(std::move(depth.error()));
  if (depth->width() != K.width || depth->height() != K.height)
    return make_error(core_errc::shape_mismatch, "depth '" + depth_path.string() + "' is " +
                                                     detail::size_text(depth->width(), depth->height()) +
                                                     ", the camera " + detail::size_text(K.width, K.height));
  out.depth = std::move(*depth);
  out.files.push_back(depth_path);
  const depth_view<float> dv(out.depth.view());

  // Colour.
  std::filesystem::path colour_path = options.paths.colour;
  if (colour_path.empty())
    if (auto n = detail::json_file_key(*root, {"color", "colour", "rgb"})) colour_path = resolve(*n);
  std::optional<png_info> colour_info;
  if (!colour_path.empty()) {
    auto info = read_png_info(colour_path);
    if (!info) return forward_error(std::move(info.error()));
    colour_info = *info;
  }
  const nlohmann::json* colour_cam_json = nullptr;
  for (const char* k : {"color_camera", "colour_camera"})
    if (auto it = root->find(k); it != root->end() && !it->is_null()) colour_cam_json = &*it;
  if (colour_cam_json) {
    auto cc = camera_from_json(*colour_cam_json);
    if (!cc) {
      cc.error().message = "'color_camera': " + cc.error().message;
      return forward_error(std::move(cc.error()));
    }
    out.colour_intrinsics = cc->cam.intrinsics;
    if (auto it = colour_cam_json->find("T_depth_colour"); it != colour_cam_json->end() && !it->is_null()) {
      auto iso = isometry_from_json(*it, "T_depth_colour");
      if (!iso) return forward_error(std::move(iso.error()));
      out.T_colour_depth = iso->inverse();
    }
  }

  // How an image of size (w, h) from the colour side reaches the depth grid.
  // An image of the colour camera's size (checked by the caller) onto the depth grid.
  auto register_image = [&](auto view, auto fill) {
    return align_to_depth(dv, K, view, *out.colour_intrinsics, out.T_colour_depth, fill, options.align);
  };

  // The colour image's size decides its rule before it is decoded.
  const auto read_colour = [&]() -> result<image<rgb8>> {
    auto c = read_png_rgb8(colour_path, png_rgb_options{.drop_alpha = true, .expand_gray = true});
    if (c) out.files.push_back(colour_path);
    return c;
  };
  if (colour_info) {
    const int cw = colour_info->width, ch = colour_info->height;
    if (!out.colour_intrinsics && cw == K.width && ch == K.height) {
      auto colour = read_colour();
      if (!colour) return forward_error(std::move(colour.error()));
      out.registration = colour_registration::same_grid;
      out.rgb = std::move(*colour);
      out.rgb_valid = image<std::uint8_t>(K.width, K.height, 1);
    } else {
      if (!out.colour_intrinsics) {
        const int k = cw / K.width;
        if (k < 2 || k > 8 || cw != k * K.width || ch != k * K.height)
          return make_error(core_errc::shape_mismatch,
                            "colour '" + colour_path.string() + "' is " + detail::size_text(cw, ch) + ", the depth " +
                                detail::size_text(K.width, K.height) +
                                ": give the colour camera ('color_camera' with its intrinsics and T_depth_colour)");
        auto Kc = scaled_intrinsics(K, k);
        if (!Kc) return forward_error(std::move(Kc.error()));
        out.colour_intrinsics = *Kc;
        out.registration = colour_registration::scaled;
        out.notes.push_back("colour image " + detail::size_text(cw, ch) + " taken as the depth camera at " +
                            std::to_string(k) + "x the resolution (no 'color_camera' given)");
      } else {
        out.registration = colour_registration::registered;
      }
      if (cw != out.colour_intrinsics->width || ch != out.colour_intrinsics->height)
        return make_error(core_errc::shape_mismatch, "colour '" + colour_path.string() + "' is " +
                                                         detail::size_text(cw, ch) + ", 'color_camera' says " +
                                                         detail::size_text(out.colour_intrinsics->width,
                                                                           out.colour_intrinsics->height));
      auto colour = read_colour();
      if (!colour) return forward_error(std::move(colour.error()));
      auto a = register_image(colour->view(), rgb8{});
      if (!a) return forward_error(std::move(a.error()));
      out.rgb = std::move(a->pixels);
      out.rgb_valid = std::move(a->valid);
      out.colour_unseen = a->occluded + a->outside;
      if (out.colour_unseen > 0)
        out.notes.push_back(std::to_string(out.colour_unseen) +
                            " depth pixels are not seen by the colour camera (black in rgb, 0 in rgb_valid)");
    }
  } else {
    out.rgb = image<rgb8>(K.width, K.height, rgb8{});
    out.rgb_valid = image<std::uint8_t>(K.width, K.height, 0);
    out.notes.push_back("no colour image: rgb is black");
  }

  // Labels.
  std::filesystem::path label_path = options.paths.labels;
  if (label_path.empty())
    if (auto n = detail::json_file_key(*root, {"seg", "labels", "label", "mask"})) label_path = resolve(*n);
  if (!label_path.empty()) {
    auto info = read_png_info(label_path);
    if (!info) return forward_error(std::move(info.error()));
    const bool depth_size = info->width == K.width && info->height == K.height;
    const bool colour_size = out.colour_intrinsics && info->width == out.colour_intrinsics->width &&
                             info->height == out.colour_intrinsics->height;
    if (!depth_size && !colour_size)
      return make_error(core_errc::shape_mismatch, "labels '" + label_path.string() + "' are " +
                                                       detail::size_text(info->width, info->height) +
                                                       ", neither the depth's nor the colour's size");
    auto l = read_png_gray8(label_path);
    if (!l) return forward_error(std::move(l.error()));
    out.files.push_back(label_path);
    if (depth_size) {
      out.labels = std::move(*l);
    } else {
      auto a = register_image(l->view(), std::uint8_t{0});
      if (!a) return forward_error(std::move(a.error()));
      out.labels = std::move(a->pixels);
      out.notes.push_back("labels registered from the colour camera onto the depth grid (unseen pixels: label 0)");
    }
  }
  return out;
}

}  // namespace gvla::io
