// SPDX-License-Identifier: Apache-2.0
// gvla demo (foundation version): the built-in synthetic tabletop through the lift stage:
// render, back-project, sample the target's mask, and compare the samples with the true surface.
#include "cli.hpp"
#include "io_common.hpp"

#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <algorithm>
#include <string>

namespace {

using gvla::cli::args;
using nlohmann::json;

int run_demo(const args& a, std::ostream& out, std::ostream& err) {
  bool bad = false;
  const int width = a.number<int>("width", bad).value_or(640);
  const int height = a.number<int>("height", bad).value_or(480);
  const long seed = a.number<long>("seed", bad).value_or(42);
  const long k = a.number<long>("k", bad).value_or(3);
  if (bad) return gvla::cli::usage_error(err, "--width, --height, --seed and --k take integers");
  if (width < 16 || height < 16 || width > 4096 || height > 4096)
    return gvla::cli::usage_error(err, "--width and --height must be in [16, 4096]");
  if (seed < 0 || seed > 0xFFFFFFFFL) return gvla::cli::usage_error(err, "--seed must be in [0, 2^32)");
  if (k < 1 || k > 1000) return gvla::cli::usage_error(err, "--k must be in [1, 1000]");
  const std::string target = a.get_or("target", "green block");

  const gvla::sim::scene s =
      gvla::sim::render(gvla::sim::scene_config::tabletop(width, height, static_cast<std::uint32_t>(seed)));
  const auto& objs = s.config.objects;
  const auto it = std::find_if(objs.begin(), objs.end(), [&](const auto& o) { return o.label == target; });
  if (it == objs.end()) return gvla::cli::usage_error(err, "--target: no object labelled '" + target + "'");
  const std::size_t ti = static_cast<std::size_t>(it - objs.begin());
  const auto label = static_cast<std::uint8_t>(ti + 1);

  gvla::backproject_options opt;
  opt.frame = gvla::cloud_frame::world;
  auto cloud = gvla::backproject(s.depth_view_mm(), s.rgb.view(), s.cam, opt);
  if (!cloud) return gvla::cli::fail(err, cloud.error());

  const gvla::label_mask<std::uint8_t> mask{s.labels.view(), label};
  std::size_t mask_pixels = 0;
  for (const auto v : s.labels.storage()) mask_pixels += v == label ? 1 : 0;
  gvla::mask_sampling_options mopt;
  mopt.k = static_cast<std::size_t>(k);
  auto px = gvla::sample_mask_points(s.depth_view_mm(), mask, s.cam.intrinsics, mopt);
  if (!px) return gvla::cli::fail(err, px.error());

  const auto& K = s.cam.intrinsics;
  json samples = json::array();
  double max_err = 0.0, sum_err = 0.0;
  for (const gvla::pixel& p : *px) {
    const Eigen::Vector2d uv(p.x, p.y);
    const Eigen::Vector3d p_camera = K.unproject(uv, s.depth_view_mm().metres(p.x, p.y));
    const Eigen::Vector3d p_world = s.cam.T_world_camera * p_camera;
    const double e = s.distance_to_object(ti, p_world);
    max_err = std::max(max_err, e);
    sum_err += e;
    samples.push_back({{"px", {p.x, p.y}},
                       {"normalized", gvla::cli::vec_json(gvla::pixel_to_normalized(uv, K.width, K.height))},
                       {"camera", gvla::cli::vec_json(p_camera)},
                       {"world", gvla::cli::vec_json(p_world)},
                       {"error_m", e}});
  }
  json j;
  j["scene"] = {{"width", width},
                {"height", height},
                {"seed", seed},
                {"objects", objs.size()},
                {"invalid_pixels", s.invalid_count},
                {"fx", K.fx},
                {"cx", K.cx},
                {"cy", K.cy}};
  j["cloud"] = gvla::cli::cloud_json(*cloud, "world");
  j["target"] = {{"label", target},
                 {"label_value", label},
                 {"mask_pixels", mask_pixels},
                 {"centre_world", gvla::cli::vec_json(s.object_centre(ti))}};
  j["samples"] = samples;
  j["sample_error_m"] = {{"max", max_err}, {"mean", sum_err / static_cast<double>(px->size())}};
  auto ply = gvla::cli::maybe_write_ply(a, *cloud);
  if (!ply) return gvla::cli::fail(err, ply.error());
  if (*ply) j["ply"] = **ply;
  out << j.dump(2) << "\n";
  return 0;
}

const gvla::cli::registrar reg_demo{gvla::cli::command{
    "demo", "the built-in synthetic tabletop: back-project, sample the target, check against the truth",
    "usage: gvla demo [--width 640] [--height 480] [--seed 42] [--k 3] [--target \"green block\"] [--ply FILE]\n\n"
    "Renders the built-in tabletop scene (ray-cast depth in millimetres with noise and holes, RGB,\n"
    "instance labels), back-projects it to a coloured world-frame cloud, samples k points of the\n"
    "target's mask, and prints a JSON summary: the cloud (count, bounds, median), the target's mask\n"
    "size, and each sample in pixels, normalised bottom-left coordinates, camera and world frames\n"
    "with its distance to the true surface of the target (metres).\n\noptions:\n"
    "  --width W, --height H   image size in pixels, [16, 4096] (default 640 x 480)\n"
    "  --seed S                noise / hole seed (default 42)\n"
    "  --k N                   points to sample on the target (default 3)\n"
    "  --target NAME           object label (default \"green block\"; also \"blue block\", \"yellow can\", \"red mat\")\n"
    "  --ply FILE              also write the scene cloud\n"
    "  --ply-format F          binary (default) or ascii\n",
    {"width", "height", "seed", "k", "target", "ply", "ply-format"},
    {},
    run_demo}};

}  // namespace
