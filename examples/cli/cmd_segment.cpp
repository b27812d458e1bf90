// SPDX-License-Identifier: Apache-2.0
// gvla segment: the embedded mask predictor (region growing from clicks) alone on a frame,
// and its evaluation against a frame's label image (one click per labelled object).
#include "cli.hpp"
#include "io_common.hpp"

#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/region_predictor.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/io/depth_file.hpp"
#include "gvla/io/frame.hpp"
#include "gvla/io/png.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace {
namespace segment_cmd {

using json = nlohmann::json;
using gvla::cli::args;
using gvla::cli::clipped_arg;
using gvla::cli::quoted_arg;

constexpr const char* usage =
    "usage: gvla segment (--frame F | --camera F --depth F [--rgb F]) --points U,V[;U,V...]\n"
    "                    [--negative U,V[;U,V...]] [--normalised] [--box X0,Y0,X1,Y1] [--out MASK.png]\n"
    "                    [--set NAME=VALUE ...]\n"
    "       gvla segment (--frame F | --camera F --depth F [--rgb F] --mask LABELS.png) --eval-labels\n"
    "                    [--components] [--min-pixels N] [--compare-colour] [--overlay DIR] [--set ...]\n"
    "\n"
    "Runs the embedded mask predictor (gvla::region_grow_predictor, gvla/backends/region_predictor.hpp:\n"
    "region growing from the clicks over the frame's points, bounded by depth jumps, concave folds\n"
    "and colour edges, the supporting plane removed, negative clicks growing competing regions).\n"
    "\n"
    "frame:\n"
    "  --frame FILE      a camera JSON that names its files (see gvla/io/frame.hpp); colour is\n"
    "                    registered onto the depth grid\n"
    "  --camera FILE     camera JSON (with --depth; --rgb optional: without it the image is grey\n"
    "                    and the colour cue does nothing)\n"
    "  --depth FILE      16-bit PNG in units of the camera's depth_scale, or a .npy\n"
    "  --depth-f32 FILE  raw float32 metres\n"
    "  --rgb FILE        8-bit RGB PNG of the depth's size\n"
    "\n"
    "prediction:\n"
    "  --points LIST     positive clicks, 'u,v;u,v;...' in pixels (origin top-left, pixel centres\n"
    "                    at integers), or normalised with --normalised; repeatable (all are used)\n"
    "  --negative LIST   negative clicks, same format, repeatable; a negative click on the pixel\n"
    "                    of a positive one is refused (bad_feedback)\n"
    "  --normalised      the clicks are normalised [0, 1] coordinates, origin bottom-left (the\n"
    "                    ASM answer's convention); each maps to the pixel that holds it, 1.0 to\n"
    "                    the last pixel\n"
    "  --box X0,Y0,X1,Y1 pixel box [X0, X1) x [Y0, Y1) that bounds the region\n"
    "  --out FILE        write the mask as an 8-bit PNG (255 = set)\n"
    "  --set NAME=VALUE  override a region_grow_options field (repeatable): connectivity,\n"
    "                    depth_jump_rel, normal_radius_px, fold_deg, convex_deg, colour_radius_px,\n"
    "                    colour_step, colour_from_click, colour_only_from_click, invalid_hops,\n"
    "                    click_search_px, remove_plane, roi_margin_px,\n"
    "                    plane_band_m, plane_normal_deg, plane_min_fraction, plane_iterations,\n"
    "                    plane_sample_stride_px, plane_seed, colour_fallback, surface_patches,\n"
    "                    patch_px, patch_min_points, patch_fold_deg, patch_colour_step, smooth_deg,\n"
    "                    isolated_extent_m, colour_cut_iterations, colour_cut_margin,\n"
    "                    colour_cut_core_px, colour_cut_click_px, colour_cut_context, colour_cut_smoothness\n"
    "\n"
    "evaluation (--eval-labels): every non-zero label of the label image (the frame's 'seg', or\n"
    "--mask) is one object (with --components: every 8-connected component of a label, for a\n"
    "binary mask over several objects); objects of fewer than --min-pixels pixels (default 50) are\n"
    "skipped. One positive click at the object's most interior pixel (largest exact Euclidean\n"
    "distance to the mask's border; ties: the first in row-major order); the IoU of the predicted\n"
    "mask against the label mask, and the time. --compare-colour also runs the colour segmenter\n"
    "(gvla::color_segmenter) once per colour it knows and reports, per object, the best IoU of\n"
    "those masks (an oracle choice of the colour word: its best case). --overlay DIR writes one\n"
    "PNG per object (green = both, red = predicted only, blue = missed, white = the click).\n"
    "\n"
    "output (stdout, JSON): prediction: {\"masks\": [{\"score\", \"pixels\", \"bbox\": [x0, y0, x1, y1]}],\n"
    "  \"clicks\", \"ms\", \"plane\", \"out\"}; evaluation: {\"objects\": [{\"label\", \"pixels\", \"click\",\n"
    "  \"iou\", \"score\", \"predicted_pixels\", \"bbox\", \"extent_m\" (the diagonal of the predicted\n"
    "  points' box), \"cuts\" (refused steps by cause), \"ms\", \"colour\"?}], \"median_iou\", \"min_iou\",\n"
    "  \"median_ms\", ...}\n"
    "errors (stderr, JSON): exit 1 for bad data (clicks off the image: gvla.perception bad_feedback;\n"
    "a box off the image: gvla.core out_of_range; ...), exit 2 for bad usage.\n";

/// "u,v;u,v" -> clicks (pixels; normalised converted).
bool parse_clicks(const std::string& text, bool positive, bool normalised, int W, int H,
                  std::vector<gvla::click>& out, std::string& err) {
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(';', start), text.size());
    const std::string item = text.substr(start, end - start);
    if (!item.empty()) {
      auto uv = gvla::cli::parse_uv(item);
      if (!uv) {
        err = "a click must be 'u,v' (numbers), got " + quoted_arg(item);
        return false;
      }
      gvla::click c;
      c.px = *uv;
      if (normalised) {
        // The library's mapping (`normalized_to_pixel_index`): the closed upper edge, 1.0,
        // is the last pixel; outside [0, 1] is refused by the predictor (bad_feedback).
        const auto px = gvla::normalized_to_pixel_index(*uv, W, H);
        c.px = px ? Eigen::Vector2d(px->x, px->y) : Eigen::Vector2d(std::numeric_limits<double>::quiet_NaN(), 0.0);
      }
      c.positive = positive;
      out.push_back(c);
    }
    if (end == text.size()) break;
    start = end + 1;
  }
  return true;
}

/// Applies "--set name=value" overrides; returns a usage message on failure.
std::optional<std::string> apply_sets(const args& a, gvla::region_grow_options& o) {
  for (const std::string& kv : a.all("set")) {
    const auto eq = kv.find('=');
    if (eq == std::string::npos) return "--set takes NAME=VALUE, got " + quoted_arg(kv);
    const std::string k = kv.substr(0, eq), v = kv.substr(eq + 1);
    const std::string key = clipped_arg(k), val = quoted_arg(v);
    double d = 0;
    const char* b = v.data();
    const char* e = v.data() + v.size();
    auto r = std::from_chars(b, e, d);
    if (r.ec != std::errc() || r.ptr != e) return "--set " + key + ": " + val + " is not a number";
    // Integers and switches take exactly such values: 12.5, 1e10, -1 for the seed or 2 for a
    // switch are refused here, not truncated, clamped or wrapped.
    std::optional<std::string> bad;
    const auto as_int = [&](int& f) {
      if (d == std::floor(d) && d >= -2147483648.0 && d <= 2147483647.0) f = static_cast<int>(d);
      else bad = "--set " + key + ": " + val + " is not an integer in [-2^31, 2^31 - 1]";
    };
    const auto as_bool = [&](bool& f) {
      if (d == 0.0 || d == 1.0) f = d == 1.0;
      else bad = "--set " + key + ": " + val + " is not 0 or 1";
    };
    if (k == "connectivity") as_int(o.connectivity);
    else if (k == "depth_jump_rel") o.depth_jump_rel = d;
    else if (k == "normal_radius_px") as_int(o.normal_radius_px);
    else if (k == "fold_deg") o.fold_deg = d;
    else if (k == "convex_deg") o.convex_deg = d;
    else if (k == "colour_radius_px") as_int(o.colour_radius_px);
    else if (k == "colour_step") o.colour_step = d;
    else if (k == "colour_from_click") o.colour_from_click = d;
    else if (k == "colour_only_from_click") o.colour_only_from_click = d;
    else if (k == "roi_margin_px") as_int(o.roi_margin_px);
    else if (k == "invalid_hops") as_int(o.invalid_hops);
    else if (k == "click_search_px") as_int(o.click_search_px);
    else if (k == "remove_plane") as_bool(o.remove_plane);
    else if (k == "plane_band_m") o.plane_band_m = d;
    else if (k == "plane_normal_deg") o.plane_normal_deg = d;
    else if (k == "plane_min_fraction") o.plane_min_fraction = d;
    else if (k == "plane_iterations") as_int(o.plane_iterations);
    else if (k == "plane_sample_stride_px") as_int(o.plane_sample_stride_px);
    else if (k == "plane_seed") {
      if (d == std::floor(d) && d >= 0.0 && d <= 4294967295.0) o.plane_seed = static_cast<std::uint32_t>(d);
      else bad = "--set plane_seed: " + val + " is not an integer in [0, 2^32 - 1]";
    } else if (k == "colour_fallback") as_bool(o.colour_fallback);
    else if (k == "surface_patches") as_bool(o.surface_patches);
    else if (k == "patch_px") as_int(o.patch_px);
    else if (k == "patch_min_points") as_int(o.patch_min_points);
    else if (k == "patch_fold_deg") o.patch_fold_deg = d;
    else if (k == "isolated_extent_m") o.isolated_extent_m = d;
    else if (k == "patch_colour_step") o.patch_colour_step = d;
    else if (k == "smooth_deg") o.smooth_deg = d;
    else if (k == "colour_cut_iterations") as_int(o.colour_cut_iterations);
    else if (k == "colour_cut_margin") o.colour_cut_margin = d;
    else if (k == "colour_cut_core_px") as_int(o.colour_cut_core_px);
    else if (k == "colour_cut_click_px") as_int(o.colour_cut_click_px);
    else if (k == "colour_cut_smoothness") o.colour_cut_smoothness = d;
    else if (k == "colour_cut_context") o.colour_cut_context = d;
    else return "--set: unknown field " + quoted_arg(k);
    if (bad) return bad;
  }
  return std::nullopt;
}

/// The frame as the predictor takes it (owning).
struct frame_data {
  gvla::camera cam;
  gvla::image<float> depth;
  gvla::image<gvla::rgb8> rgb;
  std::optional<gvla::image<std::uint8_t>> labels;
};

tl::expected<frame_data, gvla::cli::load_failure> load(const args& a, bool want_labels) {
  frame_data fd;
  if (a.has("frame")) {
    if (a.has("camera") || a.has("depth") || a.has("depth-f32") || a.has("rgb"))
      return tl::unexpected<gvla::cli::load_failure>(
          gvla::cli::load_failure{true, gvla::error{{}, "--frame FILE replaces --camera, --depth, --depth-f32 and --rgb"}});
    auto lf = gvla::io::load_frame(*a.get("frame"));
    if (!lf) return tl::unexpected<gvla::cli::load_failure>(gvla::cli::load_failure{false, lf.error()});
    fd.cam = lf->camera.cam;
    fd.depth = std::move(lf->depth);
    fd.rgb = std::move(lf->rgb);
    fd.labels = std::move(lf->labels);
    if (a.has("mask")) {
      auto m = gvla::io::read_png_gray8(*a.get("mask"));
      if (!m) return tl::unexpected<gvla::cli::load_failure>(gvla::cli::load_failure{false, m.error()});
      fd.labels = std::move(*m);
    }
  } else {
    auto f = gvla::cli::load_frame(a, false);
    if (!f) return tl::unexpected<gvla::cli::load_failure>(f.error());
    fd.cam = f->camera.cam;
    const int W = fd.cam.intrinsics.width, H = fd.cam.intrinsics.height;
    if (const auto* u = std::get_if<gvla::image<std::uint16_t>>(&f->depth)) {
      fd.depth = gvla::io::units_to_metres(*u, f->depth_scale);  // as --frame reads it: the same metres
    } else {
      fd.depth = gvla::image<float>(W, H, 0.0f);
      gvla::cli::with_depth(*f, [&](const auto& d) {
        for (int y = 0; y < H; ++y)
          for (int x = 0; x < W; ++x) {
            const float m = d.metres(x, y);
            fd.depth(x, y) = m == m ? m : 0.0f;
          }
        return 0;
      });
    }
    fd.rgb = f->rgb ? std::move(*f->rgb) : gvla::image<gvla::rgb8>(W, H, gvla::rgb8{128, 128, 128});
    if (f->mask) {
      if (const auto* m = std::get_if<gvla::image<std::uint8_t>>(&*f->mask)) fd.labels = *m;
    }
  }
  if (want_labels && !fd.labels)
    return tl::unexpected<gvla::cli::load_failure>(gvla::cli::load_failure{
        false, gvla::error{gvla::make_error_code(gvla::core_errc::bad_format),
                           "--eval-labels needs a label image: the frame's 'seg' / 'labels', or --mask FILE"}});
  if (fd.depth.width() != fd.rgb.width() || fd.depth.height() != fd.rgb.height())
    return tl::unexpected<gvla::cli::load_failure>(gvla::cli::load_failure{
        false, gvla::error{gvla::make_error_code(gvla::core_errc::shape_mismatch), "the colour image is not the depth's size"}});
  if (fd.labels && (fd.labels->width() != fd.rgb.width() || fd.labels->height() != fd.rgb.height()))
    return tl::unexpected<gvla::cli::load_failure>(gvla::cli::load_failure{
        false, gvla::error{gvla::make_error_code(gvla::core_errc::shape_mismatch), "the label image is not the depth's size"}});
  return fd;
}

json bbox_json(const gvla::image<std::uint8_t>& m, std::size_t& count) {
  int x0 = m.width(), y0 = m.height(), x1 = -1, y1 = -1;
  count = 0;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      if (m(x, y)) {
        ++count;
        x0 = std::min(x0, x);
        y0 = std::min(y0, y);
        x1 = std::max(x1, x);
        y1 = std::max(y1, y);
      }
  if (x1 < 0) return nullptr;
  return json::array({x0, y0, x1 + 1, y1 + 1});
}

/// Exact squared Euclidean distance transform (Felzenszwalb & Huttenlocher): for every set
/// pixel of `m`, the squared distance to the nearest unset pixel, the outside of the image
/// counting as unset.
std::vector<double> distance_transform(const gvla::image<std::uint8_t>& m) {
  const int W = m.width() + 2, H = m.height() + 2;  // a one-pixel unset frame
  const double big = 1e20;  // "infinitely far", finite so that the parabolas' intersections stay finite
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> g(static_cast<std::size_t>(W) * H, 0.0);
  for (int y = 1; y < H - 1; ++y)
    for (int x = 1; x < W - 1; ++x) g[static_cast<std::size_t>(y) * W + x] = m(x - 1, y - 1) ? big : 0.0;
  const auto dt1 = [&](std::vector<double>& f, int n, std::size_t off, std::size_t stride) {
    std::vector<double> d(static_cast<std::size_t>(n)), z(static_cast<std::size_t>(n) + 1), fv(static_cast<std::size_t>(n));
    std::vector<int> v(static_cast<std::size_t>(n));
    for (int q = 0; q < n; ++q) fv[static_cast<std::size_t>(q)] = f[off + static_cast<std::size_t>(q) * stride];
    int k = 0;
    v[0] = 0;
    z[0] = -std::numeric_limits<double>::infinity();
    z[1] = inf;
    const auto sect = [&](int q, int r) {
      return ((fv[static_cast<std::size_t>(q)] + double(q) * q) - (fv[static_cast<std::size_t>(r)] + double(r) * r)) /
             (2.0 * q - 2.0 * r);
    };
    for (int q = 1; q < n; ++q) {
      double s = sect(q, v[static_cast<std::size_t>(k)]);
      while (s <= z[static_cast<std::size_t>(k)]) {  // z[0] = -inf ends the loop
        --k;
        s = sect(q, v[static_cast<std::size_t>(k)]);
      }
      ++k;
      v[static_cast<std::size_t>(k)] = q;
      z[static_cast<std::size_t>(k)] = s;
      z[static_cast<std::size_t>(k) + 1] = inf;
    }
    k = 0;
    for (int q = 0; q < n; ++q) {
      while (z[static_cast<std::size_t>(k) + 1] < q) ++k;
      const int r = v[static_cast<std::size_t>(k)];
      d[static_cast<std::size_t>(q)] = double(q - r) * (q - r) + fv[static_cast<std::size_t>(r)];
    }
    for (int q = 0; q < n; ++q) f[off + static_cast<std::size_t>(q) * stride] = d[static_cast<std::size_t>(q)];
  };
  for (int x = 0; x < W; ++x) dt1(g, H, static_cast<std::size_t>(x), static_cast<std::size_t>(W));
  for (int y = 0; y < H; ++y) dt1(g, W, static_cast<std::size_t>(y) * W, 1);
  std::vector<double> out(m.storage().size(), 0.0);
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      out[static_cast<std::size_t>(y) * m.width() + x] = g[static_cast<std::size_t>(y + 1) * W + (x + 1)];
  return out;
}

/// The most interior pixel of a non-empty mask (see the usage text).
gvla::pixel most_interior(const gvla::image<std::uint8_t>& m) {
  const auto d = distance_transform(m);
  gvla::pixel best{0, 0};
  double bd = -1.0;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) {
      const double v = m(x, y) ? d[static_cast<std::size_t>(y) * m.width() + x] : -1.0;
      if (v > bd) {
        bd = v;
        best = {x, y};
      }
    }
  return best;
}

double iou(const gvla::image<std::uint8_t>& a, const gvla::image<std::uint8_t>& b) {
  std::size_t inter = 0, uni = 0;
  for (std::size_t i = 0; i < a.storage().size(); ++i) {
    const bool x = a.storage()[i] != 0, y = b.storage()[i] != 0;
    inter += (x && y) ? 1u : 0u;
    uni += (x || y) ? 1u : 0u;
  }
  return uni == 0 ? 0.0 : static_cast<double>(inter) / static_cast<double>(uni);
}

double median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

json plane_json(const gvla::region_grow_predictor& p, const gvla::mask_frame& mf) {
  auto pl = p.plane_of(mf);
  if (!pl || !*pl) return nullptr;
  const auto& m = **pl;
  return json{{"normal_camera", {m.n.x(), m.n.y(), m.n.z()}}, {"d", m.d}, {"inliers", m.inliers}, {"samples", m.samples}};
}

json cuts_json(const gvla::region_grow_result& r) {
  static constexpr const char* names[gvla::grow_cut_count] = {"none",   "outside", "depth",   "fold",
                                                               "plane",  "colour",  "invalid", "claimed"};
  json j = json::object();
  for (std::size_t k = 1; k < gvla::grow_cut_count; ++k) j[names[k]] = r.cuts[k];
  return j;
}

/// The diagonal of the axis-aligned box of the mask's valid points (camera frame), metres.
double extent_m(const frame_data& fd, const gvla::image<std::uint8_t>& m) {
  const auto& K = fd.cam.intrinsics;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  bool any = false;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) {
      const float z = fd.depth(x, y);
      if (!m(x, y) || !(z > 0.0f)) continue;
      const Eigen::Vector3d p = K.unproject(Eigen::Vector2d(x, y), z);
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
      any = true;
    }
  return any ? (hi - lo).norm() : 0.0;
}

struct object_ref {
  int label{0};
  int component{-1};
  gvla::image<std::uint8_t> mask;
};

/// Objects of the label image: one per label, or one per 8-connected component of a label.
std::vector<object_ref> objects_of(const gvla::image<std::uint8_t>& labels, bool components, std::size_t min_pixels,
                                   std::size_t& skipped) {
  std::vector<object_ref> out;
  skipped = 0;
  const int W = labels.width(), H = labels.height();
  std::map<int, std::size_t> counts;
  for (const std::uint8_t v : labels.storage())
    if (v) ++counts[v];
  for (const auto& [label, count] : counts) {
    if (!components) {
      if (count < min_pixels) {
        ++skipped;
        continue;
      }
      object_ref o;
      o.label = label;
      o.mask = gvla::image<std::uint8_t>(W, H, 0);
      for (std::size_t i = 0; i < labels.storage().size(); ++i) o.mask.storage()[i] = labels.storage()[i] == label ? 1 : 0;
      out.push_back(std::move(o));
      continue;
    }
    std::vector<std::int32_t> comp(labels.storage().size(), -1), stack;
    int next = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const std::size_t i0 = static_cast<std::size_t>(y) * W + x;
        if (labels.storage()[i0] != label || comp[i0] >= 0) continue;
        object_ref o;
        o.label = label;
        o.component = next;
        o.mask = gvla::image<std::uint8_t>(W, H, 0);
        std::size_t n = 0;
        stack.assign(1, static_cast<std::int32_t>(i0));
        comp[i0] = next;
        while (!stack.empty()) {
          const std::int32_t i = stack.back();
          stack.pop_back();
          o.mask.storage()[static_cast<std::size_t>(i)] = 1;
          ++n;
          const int cx = i % W, cy = i / W;
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              const int nx = cx + dx, ny = cy + dy;
              if (nx < 0 || ny < 0 || nx >= W || ny >= H) continue;
              const std::size_t j = static_cast<std::size_t>(ny) * W + nx;
              if (labels.storage()[j] != label || comp[j] >= 0) continue;
              comp[j] = next;
              stack.push_back(static_cast<std::int32_t>(j));
            }
        }
        ++next;
        if (n < min_pixels) {
          ++skipped;
          continue;
        }
        out.push_back(std::move(o));
      }
  }
  return out;
}

gvla::result<void> write_overlay(const std::filesystem::path& path, const gvla::image<gvla::rgb8>& rgb,
                                 const gvla::image<std::uint8_t>& pred, const gvla::image<std::uint8_t>& truth,
                                 gvla::pixel c) {
  gvla::image<gvla::rgb8> img = rgb;
  for (std::size_t i = 0; i < img.storage().size(); ++i) {
    const bool p = pred.storage()[i] != 0, t = truth.storage()[i] != 0;
    if (!p && !t) continue;
    gvla::rgb8& px = img.storage()[i];
    const gvla::rgb8 tint = p && t ? gvla::rgb8{0, 255, 0} : (p ? gvla::rgb8{255, 0, 0} : gvla::rgb8{0, 80, 255});
    px = gvla::rgb8{static_cast<std::uint8_t>((px.r + tint.r) / 2), static_cast<std::uint8_t>((px.g + tint.g) / 2),
                    static_cast<std::uint8_t>((px.b + tint.b) / 2)};
  }
  for (int d = -6; d <= 6; ++d)
    for (int t = -1; t <= 1; ++t) {
      if (img.view().contains(c.x + d, c.y + t)) img(c.x + d, c.y + t) = gvla::rgb8{255, 255, 255};
      if (img.view().contains(c.x + t, c.y + d)) img(c.x + t, c.y + d) = gvla::rgb8{255, 255, 255};
    }
  return gvla::io::write_png(path, img.view());
}

int run_eval(const args& a, const frame_data& fd, const gvla::region_grow_predictor& pred, std::ostream& out,
             std::ostream& err) {
  bool bad = false;
  const long min_pixels = a.number<long>("min-pixels", bad).value_or(50);
  if (bad || min_pixels < 1 || min_pixels > (1L << 30)) return gvla::cli::usage_error(err, "--min-pixels must be in [1, 2^30]" + a.number_problem());
  std::size_t skipped = 0;
  const auto objects = objects_of(*fd.labels, a.has("components"), static_cast<std::size_t>(min_pixels), skipped);
  const gvla::mask_frame mf{fd.rgb.view(), fd.depth.view(), fd.cam};
  const std::string overlay = a.get_or("overlay", "");
  if (!overlay.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(overlay, ec);
    if (ec)
      return gvla::cli::fail(err, gvla::error{gvla::make_error_code(gvla::core_errc::io_error), "cannot create " + overlay});
  }
  // The colour segmenter's masks, once per colour.
  struct colour_mask {
    std::string name;
    std::optional<gvla::image<std::uint8_t>> mask;
    double ms{0};
  };
  std::vector<colour_mask> colour;
  if (a.has("compare-colour")) {
    const gvla::color_segmenter cs;
    for (const auto& c : cs.settings.colors) {
      const auto t0 = std::chrono::steady_clock::now();
      auto r = cs.segment(fd.rgb.view(), "pick up the " + c.name + " object");
      colour_mask cm;
      cm.name = c.name;
      cm.ms = ms_since(t0);
      if (r && !r->empty()) cm.mask = std::move(r->front().mask);
      colour.push_back(std::move(cm));
    }
  }
  json jo = json::array();
  std::vector<double> ious, times, colour_ious;
  for (const auto& o : objects) {
    const gvla::pixel c = most_interior(o.mask);
    const gvla::click ck{Eigen::Vector2d(c.x, c.y), true};
    gvla::mask_prompt q;
    q.clicks = std::span<const gvla::click>(&ck, 1);
    const auto t0 = std::chrono::steady_clock::now();
    auto r = pred.predict_region(mf, q);
    const double ms = ms_since(t0);
    std::size_t pixels = 0;
    for (const std::uint8_t v : o.mask.storage()) pixels += v ? 1u : 0u;
    json j{{"label", o.label}, {"pixels", pixels}, {"click", {c.x, c.y}}, {"ms", ms}};
    if (o.component >= 0) j["component"] = o.component;
    if (!r) {
      j["error"] = gvla::cli::error_json(r.error())["error"];
      j["iou"] = 0.0;
      ious.push_back(0.0);
    } else {
      const auto& m = r->mask;
      const double v = iou(m.mask, o.mask);
      j["cuts"] = cuts_json(*r);
      j["colour_cut"] = std::string(gvla::to_string(r->colour_cut));
      std::size_t np = 0;
      j["bbox"] = bbox_json(m.mask, np);
      j["iou"] = v;
      j["score"] = m.score;
      j["predicted_pixels"] = np;
      j["extent_m"] = extent_m(fd, m.mask);
      ious.push_back(v);
      if (!overlay.empty()) {
        const std::string name = "label" + std::to_string(o.label) +
                                 (o.component >= 0 ? "_c" + std::to_string(o.component) : std::string()) + ".png";
        if (auto ok = write_overlay(std::filesystem::path(overlay) / name, fd.rgb, m.mask, o.mask, c); !ok)
          return gvla::cli::fail(err, ok.error());
      }
    }
    times.push_back(ms);
    if (!colour.empty()) {
      double best = 0.0;
      std::string best_name;
      for (const auto& cm : colour) {
        if (!cm.mask) continue;
        const double v = iou(*cm.mask, o.mask);
        if (v > best) {
          best = v;
          best_name = cm.name;
        }
      }
      j["colour"] = {{"iou", best}, {"colour", best_name}};
      colour_ious.push_back(best);
    }
    jo.push_back(std::move(j));
  }
  json res{{"objects", jo}, {"count", objects.size()}, {"skipped_small", skipped}, {"plane", plane_json(pred, mf)}};
  if (!ious.empty()) {
    res["median_iou"] = median(ious);
    res["min_iou"] = *std::min_element(ious.begin(), ious.end());
    res["median_ms"] = median(times);
    res["max_ms"] = *std::max_element(times.begin(), times.end());
  }
  if (!colour_ious.empty()) {
    double cms = 0;
    for (const auto& cm : colour) cms += cm.ms;
    res["colour"] = {{"median_iou", median(colour_ious)},
                     {"min_iou", *std::min_element(colour_ious.begin(), colour_ious.end())},
                     {"ms_per_colour", cms / static_cast<double>(colour.size())}};
  }
  out << res.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  return 0;
}

int run(const args& a, std::ostream& out, std::ostream& err) {
  if (!a.positional().empty()) return gvla::cli::usage_error(err, "unexpected argument " + gvla::cli::quoted_arg(a.positional()[0]));
  const bool eval = a.has("eval-labels");
  if (!eval && !a.has("points")) return gvla::cli::usage_error(err, "--points U,V[;U,V...] is required (or --eval-labels)");
  if (eval && (a.has("points") || a.has("negative") || a.has("out") || a.has("box")))
    return gvla::cli::usage_error(err, "--eval-labels makes its own clicks: no --points, --negative, --box or --out");
  if (!eval && (a.has("components") || a.has("compare-colour") || a.has("overlay") || a.has("min-pixels")))
    return gvla::cli::usage_error(err, "--components, --compare-colour, --overlay and --min-pixels go with --eval-labels");
  gvla::region_grow_predictor pred;
  if (auto m = apply_sets(a, pred.options)) return gvla::cli::usage_error(err, *m);
  if (auto ok = pred.options.validate(); !ok) return gvla::cli::fail(err, ok.error());
  auto fd = load(a, eval);
  if (!fd) return gvla::cli::report(err, fd.error());
  if (eval) return run_eval(a, *fd, pred, out, err);

  const int W = fd->rgb.width(), H = fd->rgb.height();
  std::vector<gvla::click> clicks;
  std::string perr;
  // Every --points and --negative given, in order (each may hold several clicks).
  for (const std::string& list : a.all("points"))
    if (!parse_clicks(list, true, a.has("normalised"), W, H, clicks, perr)) return gvla::cli::usage_error(err, "--points: " + perr);
  if (clicks.empty()) return gvla::cli::usage_error(err, "--points: no click given");
  for (const std::string& list : a.all("negative"))
    if (!parse_clicks(list, false, a.has("normalised"), W, H, clicks, perr))
      return gvla::cli::usage_error(err, "--negative: " + perr);
  gvla::mask_prompt q;
  q.clicks = clicks;
  if (a.has("box")) {
    const std::string b = *a.get("box");
    int v[4] = {0, 0, 0, 0};
    std::size_t start = 0;
    for (int k = 0; k < 4; ++k) {
      const std::size_t end = k < 3 ? b.find(',', start) : b.size();
      if (end == std::string::npos) return gvla::cli::usage_error(err, "--box takes X0,Y0,X1,Y1 (integers)");
      const char* s = b.data() + start;
      const char* e = b.data() + end;
      auto r = std::from_chars(s, e, v[k]);
      if (r.ec != std::errc() || r.ptr != e) return gvla::cli::usage_error(err, "--box takes X0,Y0,X1,Y1 (integers)");
      start = end + 1;
    }
    q.box = gvla::pixel_box{v[0], v[1], v[2], v[3]};
  }
  const gvla::mask_frame mf{fd->rgb.view(), fd->depth.view(), fd->cam};
  const auto t0 = std::chrono::steady_clock::now();
  auto r = pred.predict_region(mf, q);
  const double ms = ms_since(t0);
  if (!r) return gvla::cli::fail(err, r.error());
  json masks = json::array();
  {
    std::size_t n = 0;
    json bb = bbox_json(r->mask.mask, n);
    masks.push_back({{"score", r->mask.score}, {"pixels", n}, {"bbox", bb}});
  }
  json clicks_json = json::array();
  for (const auto& c : clicks) clicks_json.push_back({{"px", {c.px.x(), c.px.y()}}, {"positive", c.positive}});
  json res{{"masks", masks},  {"clicks", clicks_json}, {"ms", ms}, {"plane", plane_json(pred, mf)},
           {"cuts", cuts_json(*r)}, {"colour_cut", std::string(gvla::to_string(r->colour_cut))},
           {"geometric", r->geometric}, {"width", W}, {"height", H}};
  if (a.has("out")) {
    gvla::image<std::uint8_t> png = r->mask.mask;
    for (auto& v : png.storage()) v = v ? 255 : 0;
    if (auto ok = gvla::io::write_png(*a.get("out"), png.view()); !ok) return gvla::cli::fail(err, ok.error());
    res["out"] = *a.get("out");
  }
  out << res.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  return 0;
}

}  // namespace segment_cmd

const gvla::cli::registrar segment_registrar{gvla::cli::command{
    "segment",
    "mask from clicks with the embedded region-growing predictor; --eval-labels against a label image",
    segment_cmd::usage,
    {"frame", "camera", "depth", "depth-f32", "rgb", "mask", "points", "negative", "box", "out", "set", "min-pixels",
     "overlay"},
    {"normalised", "eval-labels", "components", "compare-colour"},
    segment_cmd::run,
}};

}  // namespace
