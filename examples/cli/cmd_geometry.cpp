// SPDX-License-Identifier: Apache-2.0
// gvla backproject | lookup | sample: the geometry kernels on a frame read from files.
#include "cli.hpp"
#include "io_common.hpp"

#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/geometry/pixel_lookup.hpp"

#include <string>

namespace {

using gvla::cli::args;
using nlohmann::json;

std::set<std::string> with_frame(std::set<std::string> extra) {
  extra.insert(gvla::cli::frame_options.begin(), gvla::cli::frame_options.end());
  return extra;
}

/// The frame points are reported in: --cloud-frame camera|world; default world when the
/// camera JSON has T_world_camera, else camera. (--frame names a frame's camera JSON.)
std::optional<gvla::cloud_frame> pick_frame(const args& a, const gvla::cli::loaded_frame& f, std::string& err) {
  const std::string def = f.camera.has_T_world_camera ? "world" : "camera";
  const std::string s = a.get_or("cloud-frame", def);
  if (s == "camera") return gvla::cloud_frame::camera;
  if (s == "world") return gvla::cloud_frame::world;
  err = "--cloud-frame must be camera or world";
  return std::nullopt;
}

int run_backproject(const args& a, std::ostream& out, std::ostream& err) {
  auto f = gvla::cli::load_frame(a);
  if (!f) return gvla::cli::report(err, f.error());
  std::string why;
  auto frame = pick_frame(a, *f, why);
  if (!frame) return gvla::cli::usage_error(err, why);
  bool bad = false;
  gvla::backproject_options opt;
  opt.frame = *frame;
  opt.min_depth = a.number<float>("min-depth", bad).value_or(0.0f);
  opt.max_depth = a.number<float>("max-depth", bad).value_or(std::numeric_limits<float>::infinity());
  opt.stride = a.number<int>("stride", bad).value_or(1);
  if (bad) return gvla::cli::usage_error(err, "--min-depth, --max-depth and --stride take numbers" + a.number_problem());

  auto cloud = gvla::cli::with_depth(*f, [&](const auto& depth) -> gvla::result<gvla::point_cloud> {
    if (f->mask)
      return gvla::cli::with_mask(*f, [&](const auto& m) { return gvla::backproject(depth, m, f->camera.cam, opt); });
    if (f->rgb) return gvla::backproject(depth, f->rgb->view(), f->camera.cam, opt);
    return gvla::backproject(depth, f->camera.cam, opt);
  });
  if (!cloud) return gvla::cli::fail(err, cloud.error());
  if (f->rgb && f->mask) {  // colour the masked cloud from its pixel indices
    if (auto ok = gvla::check_same_shape(f->rgb->view(), gvla::cli::with_depth(*f, [](const auto& d) {
                                           return gvla::image_view<std::uint8_t>(nullptr, d.width(), d.height(),
                                                                                 d.width());
                                         }),
                                         "rgb and depth");
        !ok)
      return gvla::cli::fail(err, ok.error());
    cloud->rgb.resize(cloud->size());
    const auto W = static_cast<std::uint32_t>(f->rgb->width());
    for (std::size_t i = 0; i < cloud->size(); ++i)
      cloud->rgb[i] = (*f->rgb)(static_cast<int>(cloud->pixel_index[i] % W), static_cast<int>(cloud->pixel_index[i] / W));
  }
  json j;
  j["depth"] = gvla::cli::depth_json(*f);
  j["cloud"] = gvla::cli::cloud_json(*cloud, *frame == gvla::cloud_frame::world ? "world" : "camera");
  if (f->mask) {
    j["mask"] = {{"file", gvla::cli::mask_source(a)}};
    if (f->label) j["mask"]["label"] = *f->label;
  }
  auto ply = gvla::cli::maybe_write_ply(a, *cloud);
  if (!ply) return gvla::cli::fail(err, ply.error());
  if (*ply) j["ply"] = **ply;
  out << j.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  return 0;
}

int run_lookup(const args& a, std::ostream& out, std::ostream& err) {
  std::vector<Eigen::Vector2d> queries;
  for (const std::string& s : a.all("px")) {
    std::size_t start = 0;
    while (start <= s.size()) {  // also accepts "u,v;u,v"
      const std::size_t semi = std::min(s.find(';', start), s.size());
      auto uv = gvla::cli::parse_uv(s.substr(start, semi - start));
      if (!uv) return gvla::cli::usage_error(err, "--px takes u,v (continuous pixel coordinates), got " + gvla::cli::quoted_arg(s));
      queries.push_back(*uv);
      start = semi + 1;
    }
  }
  if (queries.empty()) return gvla::cli::usage_error(err, "give at least one --px u,v");
  auto f = gvla::cli::load_frame(a);
  if (!f) return gvla::cli::report(err, f.error());
  bool bad = false;
  gvla::lookup_options opt;
  opt.radius = a.number<int>("radius", bad).value_or(opt.radius);
  opt.min_valid = a.number<int>("min-valid", bad).value_or(opt.min_valid);
  if (bad) return gvla::cli::usage_error(err, "--radius and --min-valid take integers" + a.number_problem());
  const auto& K = f->camera.cam.intrinsics;
  json points = json::array();
  std::size_t ok = 0;
  for (const auto& uv : queries) {
    auto p = gvla::cli::with_depth(*f, [&](const auto& d) { return gvla::lookup_point(d, K, uv, opt); });
    json q{{"px", gvla::cli::vec_json(uv)}};
    if (p) {
      q["camera"] = gvla::cli::vec_json(*p);
      if (f->camera.has_T_world_camera) q["world"] = gvla::cli::vec_json(f->camera.cam.T_world_camera * *p);
      ++ok;
    } else {
      if (p.error().code == gvla::core_errc::invalid_argument || p.error().code == gvla::core_errc::invalid_settings ||
          p.error().code == gvla::core_errc::shape_mismatch)
        return gvla::cli::fail(err, p.error());  // the inputs, not this query, are wrong
      q["error"] = gvla::cli::error_json(p.error())["error"];
    }
    points.push_back(q);
  }
  json j{{"points", points}, {"ok", ok}, {"failed", queries.size() - ok}, {"radius", opt.radius},
         {"min_valid", opt.min_valid}};
  out << j.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  return 0;
}

int run_sample(const args& a, std::ostream& out, std::ostream& err) {
  auto f = gvla::cli::load_frame(a, /*need_mask=*/true);
  if (!f) return gvla::cli::report(err, f.error());
  bool bad = false;
  gvla::mask_sampling_options opt;
  const auto k = a.number<long>("k", bad).value_or(3);
  opt.interior_margin = a.number<int>("margin", bad).value_or(opt.interior_margin);
  if (bad || k < 0) return gvla::cli::usage_error(err, "--k and --margin take non-negative integers" + a.number_problem());
  opt.k = static_cast<std::size_t>(k);
  const std::string spread = a.get_or("spread", "camera");
  if (spread == "pixel") opt.spread = gvla::mask_sampling_options::space::pixel;
  else if (spread != "camera") return gvla::cli::usage_error(err, "--spread must be pixel or camera");
  const auto& cam = f->camera.cam;
  json pts = json::array();
  auto r = gvla::cli::with_depth(*f, [&](const auto& d) -> gvla::result<void> {
    auto px = gvla::cli::with_mask(*f, [&](const auto& m) { return gvla::sample_mask_points(d, m, cam.intrinsics, opt); });
    if (!px) return gvla::forward_error(px.error());
    for (const gvla::pixel& p : *px) {
      const Eigen::Vector2d uv(p.x, p.y);
      const Eigen::Vector3d pc = cam.intrinsics.unproject(uv, d.metres(p.x, p.y));
      json q{{"px", {p.x, p.y}},
             {"normalized", gvla::cli::vec_json(gvla::pixel_to_normalized(uv, cam.intrinsics.width,
                                                                          cam.intrinsics.height))},
             {"camera", gvla::cli::vec_json(pc)}};
      if (f->camera.has_T_world_camera) q["world"] = gvla::cli::vec_json(cam.T_world_camera * pc);
      pts.push_back(q);
    }
    return {};
  });
  if (!r) return gvla::cli::fail(err, r.error());
  json j{{"k", opt.k}, {"points", pts}, {"mask", {{"file", gvla::cli::mask_source(a)}}}};
  if (f->label) j["mask"]["label"] = *f->label;
  out << j.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  return 0;
}

const gvla::cli::registrar reg_backproject{gvla::cli::command{
    "backproject", "depth (+ mask, rgb) to a point cloud: summary JSON, optional PLY",
    std::string("usage: gvla backproject --camera FILE (--depth FILE | --depth-f32 FILE) [options]\n\n"
                "Back-projects every valid depth pixel (or the mask's pixels) and prints a JSON summary:\n"
                "the depth source and its valid pixel count, and the cloud's point count, frame, bounds\n"
                "and per-axis median (metres).\n\noptions:\n") +
        gvla::cli::frame_options_help +
        "  --cloud-frame F   camera or world (default: world when the camera JSON has T_world_camera)\n"
        "  --min-depth M     metres (default 0)\n"
        "  --max-depth M     metres (default: no limit)\n"
        "  --stride N        every N-th pixel in x and y (default 1)\n"
        "  --ply FILE        also write the cloud (with colour when --rgb is given)\n"
        "  --ply-format F    binary (default) or ascii\n",
    with_frame({"cloud-frame", "min-depth", "max-depth", "stride", "ply", "ply-format"}),
    {},
    run_backproject}};

const gvla::cli::registrar reg_lookup{gvla::cli::command{
    "lookup", "pixels to 3D points with a robust (median) depth",
    std::string("usage: gvla lookup --camera FILE (--depth FILE | --depth-f32 FILE) --px u,v [--px u,v ...]\n\n"
                "Lifts each pixel position (continuous coordinates, pixel centres at integers) with the\n"
                "median of the valid depths in a (2r+1)^2 window. Prints the camera-frame point and, when\n"
                "the camera JSON has T_world_camera, the world point; a query that fails (off the image,\n"
                "no valid depth) gets its own error object instead.\n\noptions:\n") +
        gvla::cli::frame_options_help +
        "  --px u,v          a query; repeat it, or separate queries with ';'\n"
        "  --radius R        window half size in pixels (default 2)\n"
        "  --min-valid N     fewest valid depths in the window (default 3)\n",
    with_frame({"px", "radius", "min-valid"}),
    {},
    run_lookup}};

const gvla::cli::registrar reg_sample{gvla::cli::command{
    "sample", "k well-spread mask pixels with valid depth, and their 3D points",
    std::string("usage: gvla sample --camera FILE (--depth FILE | --depth-f32 FILE) --mask FILE [--label V] "
                "[--k 3]\n\n"
                "Picks k mask pixels with valid depth by farthest point sampling (interior pixels first)\n"
                "and prints each pixel, its normalised bottom-left coordinates, and its camera (and world)\n"
                "point from the pixel's own depth.\n\noptions:\n") +
        gvla::cli::frame_options_help +
        "  --k N             how many points (default 3)\n"
        "  --margin M        interior margin in pixels (default 2)\n"
        "  --spread S        camera (3D distances, default) or pixel\n",
    with_frame({"k", "margin", "spread"}),
    {},
    run_sample}};

}  // namespace
