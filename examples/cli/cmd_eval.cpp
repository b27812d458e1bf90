// SPDX-License-Identifier: Apache-2.0
// gvla eval: the library's lift and grasp stages with the default settings on frames with
// label masks, per labelled object: the lifted centre against the mask's valid points, the
// chosen grasp (antipodal proposer, or the ground-truth rows as the proposer), its hidden
// fraction, the visible points inside the gripper and its distance to the nearest
// ground-truth grasp. With --write-synthetic DIR: writes the built-in scene's files first.
#include "cli.hpp"
#include "io_common.hpp"

#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/scene_cloud.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/grasp/conventions.hpp"
#include "gvla/grasp/grasp_metrics.hpp"
#include "gvla/grasp/grasp_stage.hpp"
#include "gvla/grasp/occlusion.hpp"
#include "gvla/io/camera_json.hpp"
#include "gvla/io/file.hpp"
#include "gvla/io/grasp_files.hpp"
#include "gvla/io/png.hpp"
#include "gvla/perception/lift_stage.hpp"
#include "gvla/pipeline/settings.hpp"
#include "gvla/pipeline/visualize.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace {
namespace eval_cmd {  // named: the CLI is built in unity batches with the other commands

using gvla::cli::args;
using nlohmann::json;
namespace fs = std::filesystem;

const char* kUsage =
    "usage: gvla eval --camera FILE (--depth FILE | --depth-f32 FILE) --mask FILE [--grasps FILE|-]\n"
    "                 [--camera ... --depth ... --mask ... [--grasps ...]] [options]\n"
    "       gvla eval --frame FILE [--grasps FILE|-] [--frame ... [--grasps ...]] [options]\n"
    "       gvla eval --write-synthetic DIR [--width W] [--height H] [--seed S]\n"
    "\n"
    "Runs the library's lift and grasp stages with the default pipeline settings (robust\n"
    "depth band, safe grasp defaults: invalid candidates rejected, occluded-space test on)\n"
    "on each frame, one labelled object at a time as the target, and prints per object:\n"
    "  centre_err_mm  the lifted centre (the centroid of the object's mask points inside its\n"
    "                 robust depth band, the centre the pipeline uses) against the centroid of\n"
    "                 the mask's valid points (every mask pixel with depth > 0, back-projected)\n"
    "  pts_err_mm     the centroid of the few lifted points the planner gets, against the same\n"
    "  grasp_mm       the chosen grasp's TCP against that centroid\n"
    "  hidden         the chosen grasp's fraction of gripper volume behind the observed surface\n"
    "  inside         visible scene points inside the chosen gripper's fingers, palm, corridor\n"
    "  gt_mm, gt_deg  with ground-truth rows: translation and rotation (parallel-jaw symmetric)\n"
    "                 from the chosen grasp to the nearest ground-truth grasp of the object\n"
    "\n"
    "Frames: --camera, --depth (or --depth-f32) and --mask are repeated once per frame, in order;\n"
    "--grasps and --rgb, when given, once per frame too (\"-\" for none). Or --frame FILE once per\n"
    "frame: a camera JSON that names its depth, colour and label files (as for demo --frame);\n"
    "the labels are the mask, the colour (registered onto the depth) draws the overlay.\n"
    "  --camera FILE     camera JSON (as for filter-grasps)\n"
    "  --depth FILE      16-bit PNG in depth_scale units or .npy; --depth-f32 FILE raw float32 metres\n"
    "  --mask FILE       8-bit or 16-bit label PNG of the depth's size (0 = background)\n"
    "  --grasps FILE     GraspNet 17-column rows (.csv / .npy, camera frame) with an object_id\n"
    "                    column: the ground truth; the rows of label L have object_id = L - offset\n"
    "  --rgb FILE        colour PNG for --overlay (used only when it has the depth's size; else\n"
    "                    the overlay is drawn on a grey canvas)\n"
    "Options:\n"
    "  --labels L,L,...  the labels to evaluate (default: every non-zero label of the mask)\n"
    "  --label-offset K  object_id = label - K for the rows (default 1, GraspNet's label.png)\n"
    "  --proposer P      antipodal (default) | grasps: the ground-truth rows as the proposer\n"
    "  A camera JSON without T_world_camera: the camera is taken to look down on the table (world\n"
    "  = the camera frame turned over, z toward the camera), so grasps approach along the view.\n"
    "  --seed N          antipodal proposer seed (default 42)\n"
    "  --overlay DIR     write an overlay PNG per object (frame<i>_label<L>.png)\n"
    "  --json            JSON on stdout instead of the table\n"
    "  --write-synthetic DIR  write the built-in scene (camera.json, frame.json, depth.png in mm, labels.png,\n"
    "                    rgb.png, grasps.csv: one top-down ground-truth row per object over its true\n"
    "                    centre, truth.json: each label's exact visible-surface centroid), then exit\n"
    "\n"
    "Exit 0 when every frame was read (an object whose lift or grasp fails is a row with its\n"
    "error); data errors 1, usage errors 2.\n";

std::set<std::string> options() {
  return {"frame", "camera", "depth", "depth-f32", "mask", "grasps", "rgb", "labels", "label-offset", "proposer",
          "seed",   "overlay", "write-synthetic", "width", "height"};
}

/// The ground-truth rows as a proposer (GraspNet convention, world frame).
struct rows_proposer {
  static constexpr gvla::grasp_convention convention = gvla::grasp_convention::graspnet;
  std::vector<gvla::grasp_candidate> rows;
  [[nodiscard]] gvla::result<std::vector<gvla::grasp_candidate>> propose(const gvla::grasp_query&) const { return rows; }
};

struct frame_truth {
  std::vector<gvla::grasp_candidate> raw;        ///< GraspNet convention, world frame
  std::vector<double> object_id;                 ///< per raw row
};

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

/// One object: lift, grasp, metrics.
template <class DepthT>
json eval_object(const gvla::depth_view<DepthT>& depth, const gvla::camera& cam, const gvla::scene_cloud& scene,
                 const gvla::image<std::uint8_t>& mask, long label, const gvla::pipeline_settings& ps,
                 const std::string& proposer_name, std::uint32_t seed, const frame_truth* truth, long label_offset,
                 const gvla::image<gvla::rgb8>* rgb, const std::string& overlay_path) {
  json row{{"label", label}};
  std::size_t pixels = 0;
  for (int y = 0; y < mask.height(); ++y)
    for (int x = 0; x < mask.width(); ++x) pixels += mask(x, y) != 0 ? 1 : 0;
  row["mask_pixels"] = pixels;
  // The reference: every mask pixel with valid depth, back-projected (no band, no margin).
  gvla::backproject_options bo;
  bo.frame = gvla::cloud_frame::world;
  auto valid = gvla::backproject(depth, gvla::binary_mask{mask.view()}, cam, bo);
  if (!valid) {
    row["error"] = gvla::cli::error_json(valid.error())["error"];
    return row;
  }
  row["valid_points"] = valid->size();
  const auto ref = gvla::centroid_of(std::span<const Eigen::Vector3f>(valid->xyz));
  if (!ref) {
    row["error"] = {{"message", "no mask pixel has valid depth"}};
    return row;
  }
  row["mask_centroid_world"] = gvla::cli::vec_json(*ref);

  gvla::pipeline_report rep;  // for the overlay; filled as far as the stages get
  gvla::object_mask seg;
  seg.label = "label " + std::to_string(label);
  seg.role = gvla::object_role::target;
  seg.mask = mask;
  rep.perception.segments.push_back(std::move(seg));
  auto lifted = gvla::lift_stage(depth, cam, scene, std::span<const gvla::object_mask>(rep.perception.segments), ps.lift,
                                 ps.depth_band);
  rep.lifted = std::move(lifted.report);
  const auto write_overlay = [&] {
    if (overlay_path.empty()) return;
    gvla::overlay_style st;
    st.gripper = ps.grasp.gripper;
    const auto img = gvla::draw_overlay(rgb ? rgb->view() : gvla::image_view<gvla::rgb8>{}, cam, rep, st);
    if (auto png = gvla::io::encode_png(img.view()); png) {
      if (auto ok = gvla::io::write_file_bytes(overlay_path, *png); ok) row["overlay_png"] = overlay_path;
    }
  };
  if (!lifted) {
    row["error"] = {{"stage", "lift"}, {"step", lifted.failure->step}, {"message", lifted.failure->what()}};
    write_overlay();
    return row;
  }
  const gvla::scene_object& obj = rep.lifted.objects[0];
  // The lifted centre: the object's centre as the pipeline uses it (`scene_object::centre_world`:
  // the centroid of its banded mask cloud); and the centroid of the few points the planner gets.
  row["lifted_points"] = obj.points_world.size();
  row["cloud_points"] = rep.lifted.clouds_world[0].size();
  if (!obj.points_world.empty() || obj.cloud_centre_world) {
    const Eigen::Vector3d lc = obj.centre_world();
    row["lifted_centre_world"] = gvla::cli::vec_json(lc);
    row["centre_error_mm"] = 1000.0 * (lc - *ref).norm();
  }
  if (const auto pc = gvla::centroid_of(std::span<const Eigen::Vector3d>(obj.points_world)))
    row["points_centroid_error_mm"] = 1000.0 * (*pc - *ref).norm();

  // The ground truth of this object, canonical, world frame.
  std::vector<gvla::grasp_candidate> gt_raw, gt;
  if (truth) {
    for (std::size_t i = 0; i < truth->raw.size(); ++i)
      if (truth->object_id[i] == static_cast<double>(label - label_offset)) gt_raw.push_back(truth->raw[i]);
    auto conv = gvla::canonicalise_candidates(gt_raw, gvla::grasp_convention::graspnet, ps.grasp.reorthonormalise_max);
    gt = std::move(conv.candidates);
    row["gt_rows"] = gt_raw.size();
    row["gt_unconvertible"] = conv.unconvertible.size();
  }

  const gvla::grasp_target target{obj.label, 0, obj.points_world, rep.lifted.clouds_world[0].xyz,
                                  rep.lifted.clouds_world[0].pixel_index, rep.perception.segments[0].mask.view()};
  gvla::stage_result<gvla::grasp_report> g;
  if (proposer_name == "grasps") {
    rows_proposer p{gt_raw};
    g = gvla::grasp_stage(p, gvla::no_obstacle_check{}, scene, target, depth, cam, ps.grasp);
  } else {
    gvla::antipodal_proposer p;
    p.gripper = ps.grasp.gripper;
    p.settings.seed = seed;
    g = gvla::grasp_stage(p, gvla::no_obstacle_check{}, scene, target, depth, cam, ps.grasp);
  }
  rep.grasp = std::move(g.report);
  const auto& c = rep.grasp.filter.counts;
  row["candidates"] = rep.grasp.candidates.size() + rep.grasp.unconvertible.size();
  row["accepted"] = c.accepted;
  row["rejected"] = {{"invalid", c.invalid}, {"finger", c.finger},     {"palm", c.palm},         {"corridor", c.corridor},
                     {"empty", c.empty},     {"occluded", c.occluded}, {"obstacle", c.obstacle}};
  const auto chosen = rep.grasp.chosen();
  if (!g || !chosen) {
    row["error"] = {{"stage", "grasp"},
                    {"step", g.failure ? g.failure->step : std::string("select")},
                    {"message", g.failure ? g.failure->what() : std::string("no grasp chosen")}};
    write_overlay();
    return row;
  }
  const gvla::occlusion_count occ =
      gvla::count_occluded(*chosen, ps.grasp.gripper, depth, cam, ps.grasp.filter.occlusion);
  json ch{{"index", rep.grasp.source_index[rep.grasp.selection->index]},
          {"tcp_world", gvla::cli::vec_json(chosen->tcp_world())},
          {"approach_world", gvla::cli::vec_json(chosen->approach_world())},
          {"width_m", chosen->width_m},
          {"score", chosen->score},
          {"to_mask_centroid_mm", 1000.0 * (chosen->tcp_world() - *ref).norm()},
          {"hidden_fraction", occ.fraction()},
          {"visible_points_inside", gvla::points_in_gripper(*chosen, ps.grasp.gripper, scene.points().xyz)}};
  if (truth) {
    if (const auto n = gvla::nearest_grasp_of(*chosen, gt)) {
      ch["nearest_gt"] = {{"index", n->index},
                          {"translation_mm", 1000.0 * n->distance.translation_m},
                          {"rotation_deg", n->distance.rotation_rad * 180.0 / EIGEN_PI}};
    } else {
      ch["nearest_gt"] = nullptr;
    }
  }
  row["chosen"] = ch;
  write_overlay();
  return row;
}

/// A frame's per-object rows.
gvla::result<json> eval_frame(const gvla::cli::loaded_frame& f, const std::optional<std::set<long>>& labels,
                              const gvla::pipeline_settings& ps, const std::string& proposer, std::uint32_t seed,
                              const frame_truth* truth, long label_offset, const gvla::image<gvla::rgb8>* rgb,
                              const std::string& overlay_prefix) {
  const gvla::camera& cam = f.camera.cam;
  // The labels present in the mask.
  std::set<long> present;
  std::visit([&](const auto& img) {
    for (int y = 0; y < img.height(); ++y)
      for (int x = 0; x < img.width(); ++x)
        if (img(x, y) != 0) present.insert(static_cast<long>(img(x, y)));
  }, *f.mask);
  const std::set<long> which = labels ? *labels : present;
  return gvla::cli::with_depth(f, [&](const auto& depth) -> gvla::result<json> {
    auto scene = gvla::scene_cloud::create(depth, cam, ps.scene);
    if (!scene) return gvla::forward_error(scene.error());
    json objects = json::array();
    for (const long L : which) {
      if (!present.count(L)) {
        objects.push_back({{"label", L}, {"mask_pixels", 0}, {"error", {{"message", "no pixel has this label"}}}});
        continue;
      }
      gvla::image<std::uint8_t> m(cam.intrinsics.width, cam.intrinsics.height, 0);
      std::visit([&](const auto& img) {
        for (int y = 0; y < img.height(); ++y)
          for (int x = 0; x < img.width(); ++x) m(x, y) = static_cast<long>(img(x, y)) == L ? 255 : 0;
      }, *f.mask);
      const std::string overlay = overlay_prefix.empty() ? std::string() : overlay_prefix + std::to_string(L) + ".png";
      objects.push_back(eval_object(depth, cam, *scene, m, L, ps, proposer, seed, truth, label_offset, rgb, overlay));
    }
    return json{{"objects", objects}, {"scene_points", scene->points().size()}};
  });
}

std::string cell(const json& j, const char* f, double scale = 1.0) {
  if (!j.is_number()) return "-";
  return fmt(f, j.get<double>() * scale);
}

void print_table(std::ostream& out, const json& frame) {
  const std::string source = frame.contains("mask") ? frame["mask"].get<std::string>() : frame.value("frame", std::string());
  out << "frame " << frame["index"].get<std::size_t>() << ": " << source << " ("
      << frame["proposer"].get<std::string>() << " proposer)\n";
  if (frame.contains("world")) out << "  " << frame["world"].get<std::string>() << "\n";
  char line[256];
  std::snprintf(line, sizeof line, "%6s %7s %7s %13s %10s %9s %7s %7s %9s %7s %7s  %s\n", "label", "pixels", "valid",
                "centre_err_mm", "pts_err_mm", "grasp_mm", "hidden", "inside", "acc/cand", "gt_mm", "gt_deg", "note");
  out << line;
  for (const auto& o : frame["objects"]) {
    const json none;
    const json& ch = o.contains("chosen") ? o["chosen"] : none;
    const json& gt = ch.is_object() && ch.contains("nearest_gt") ? ch["nearest_gt"] : none;
    std::string acc = o.contains("accepted") ? std::to_string(o["accepted"].get<std::size_t>()) + "/" +
                                                   std::to_string(o["candidates"].get<std::size_t>())
                                             : "-";
    std::string note;
    if (o.contains("error")) note = o["error"].value("message", std::string("error"));
    std::snprintf(line, sizeof line, "%6ld %7zu %7s %13s %10s %9s %7s %7s %9s %7s %7s  %s\n", o["label"].get<long>(),
                  o.value("mask_pixels", std::size_t{0}),
                  o.contains("valid_points") ? std::to_string(o["valid_points"].get<std::size_t>()).c_str() : "-",
                  cell(o.value("centre_error_mm", json()), "%.1f").c_str(),
                  cell(o.value("points_centroid_error_mm", json()), "%.1f").c_str(),
                  cell(ch.is_object() ? ch["to_mask_centroid_mm"] : none, "%.1f").c_str(),
                  cell(ch.is_object() ? ch["hidden_fraction"] : none, "%.3f").c_str(),
                  ch.is_object() ? std::to_string(ch["visible_points_inside"].get<std::size_t>()).c_str() : "-",
                  acc.c_str(), cell(gt.is_object() ? gt["translation_mm"] : none, "%.1f").c_str(),
                  cell(gt.is_object() ? gt["rotation_deg"] : none, "%.1f").c_str(), note.substr(0, 80).c_str());
    out << line;
  }
}

/// --write-synthetic: the built-in scene's files and its exact truth.
int write_synthetic(const args& a, std::ostream& out, std::ostream& err) {
  bool bad = false;
  const int width = a.number<int>("width", bad).value_or(640);
  const int height = a.number<int>("height", bad).value_or(480);
  const long long seed = a.number<long long>("seed", bad).value_or(42);
  if (bad || width < 16 || height < 16 || width > 4096 || height > 4096 || seed < 0 || seed > 0xFFFFFFFFLL)
    return gvla::cli::usage_error(err, "--width and --height in [16, 4096], --seed in [0, 2^32)");
  const fs::path dir = *a.get("write-synthetic");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return gvla::cli::fail(err, gvla::error{gvla::make_error_code(gvla::core_errc::io_error), "cannot create " + dir.string()});
  const gvla::sim::scene s =
      gvla::sim::render(gvla::sim::scene_config::tabletop(width, height, static_cast<std::uint32_t>(seed)));
  gvla::io::camera_file cf;
  cf.cam = s.cam;
  cf.depth_scale = 1000.0f;
  cf.has_T_world_camera = true;
  const auto write_png = [&](const fs::path& p, const auto& view) -> gvla::result<void> {
    auto png = gvla::io::encode_png(view);
    if (!png) return gvla::forward_error(png.error());
    return gvla::io::write_file_bytes(p, *png);
  };
  if (auto ok = gvla::io::write_camera_json(dir / "camera.json", cf); !ok) return gvla::cli::fail(err, ok.error());
  if (auto ok = write_png(dir / "depth.png", s.depth_mm.view()); !ok) return gvla::cli::fail(err, ok.error());
  if (auto ok = write_png(dir / "labels.png", s.labels.view()); !ok) return gvla::cli::fail(err, ok.error());
  if (auto ok = write_png(dir / "rgb.png", s.rgb.view()); !ok) return gvla::cli::fail(err, ok.error());
  // frame.json: the camera JSON naming its files, for --frame.
  {
    auto cam_text = gvla::cli::read_input((dir / "camera.json").string());
    if (!cam_text) return gvla::cli::fail(err, cam_text.error());
    json frame = json::parse(*cam_text, nullptr, false);
    if (!frame.is_object()) return gvla::cli::fail(err, gvla::error{gvla::make_error_code(gvla::core_errc::bad_format), "camera.json"});
    frame["depth"] = "depth.png";
    frame["color"] = "rgb.png";
    frame["seg"] = "labels.png";
    if (auto ok = gvla::io::write_file_text(dir / "frame.json", frame.dump(2)); !ok) return gvla::cli::fail(err, ok.error());
  }
  // Exact truth: each label's visible surface (the noise-free depth) back-projected.
  json truth = json::array();
  std::string csv = "score,width,height,depth,r00,r01,r02,r10,r11,r12,r20,r21,r22,tx,ty,tz,object_id\n";
  const Eigen::Isometry3d T_camera_world = s.cam.T_world_camera.inverse();
  for (std::size_t i = 0; i < s.config.objects.size(); ++i) {
    const auto& o = s.config.objects[i];
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::size_t n = 0;
    for (int v = 0; v < height; ++v)
      for (int u = 0; u < width; ++u) {
        if (static_cast<std::size_t>(s.labels(u, v)) != i + 1 || !std::isfinite(s.depth_true(u, v)) || s.depth_mm(u, v) == 0) continue;
        sum += s.cam.T_world_camera * s.cam.intrinsics.unproject(Eigen::Vector2d(u, v), s.depth_true(u, v));
        ++n;
      }
    json t{{"label", i + 1}, {"name", o.label}, {"true_centre_world", gvla::cli::vec_json(s.object_centre(i))},
           {"visible_points", n}};
    if (n > 0) t["visible_centroid_world"] = gvla::cli::vec_json(Eigen::Vector3d(sum / static_cast<double>(n)));
    truth.push_back(t);
    // A top-down grasp at the true centre, closing along the object's x, 1 cm wider than it.
    const double w = o.size.x() + 0.01;
    if (w > 0.08 || o.size.z() < 0.02) continue;  // the mat: too wide and too flat to grasp
    gvla::grasp_candidate g;
    g.T_world_grasp.linear() = Eigen::AngleAxisd(o.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                               Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
    // The TCP 1 cm below the top face: the fingers close on the top of the object and stay
    // mostly above it, so little of them is hidden behind it from the camera.
    g.T_world_grasp.translation() = Eigen::Vector3d(o.xy.x(), o.xy.y(), std::max(o.size.z() - 0.01, o.size.z() / 2.0));
    g.width_m = w;
    g.score = 1.0;
    gvla::grasp_candidate gc = g;
    gc.T_world_grasp = T_camera_world * g.T_world_grasp;  // rows are in the camera frame
    const auto r = gvla::to_graspnet_row(gc, 0.02, 0.02, static_cast<double>(i));
    for (std::size_t k = 0; k < r.size(); ++k) csv += fmt("%.17g", r[k]) + (k + 1 < r.size() ? "," : "\n");
  }
  if (auto ok = gvla::io::write_file_text(dir / "grasps.csv", csv); !ok) return gvla::cli::fail(err, ok.error());
  if (auto ok = gvla::io::write_file_text(dir / "truth.json", json{{"objects", truth}}.dump(2)); !ok)
    return gvla::cli::fail(err, ok.error());
  out << json{{"dir", dir.string()}, {"objects", truth}}.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  return 0;
}

int run(const args& a, std::ostream& out, std::ostream& err) {
  if (a.has("write-synthetic")) return write_synthetic(a, out, err);
  const auto cams = a.all("camera"), depths = a.all("depth"), depthf = a.all("depth-f32"), masks = a.all("mask");
  const auto grasps = a.all("grasps"), rgbs = a.all("rgb"), whole = a.all("frame");
  if (!whole.empty() && (!cams.empty() || !depths.empty() || !depthf.empty() || !masks.empty() || !rgbs.empty()))
    return gvla::cli::usage_error(err, "--frame FILE replaces --camera, --depth, --depth-f32, --mask and --rgb");
  const std::size_t n = whole.empty() ? cams.size() : whole.size();
  if (n == 0) return gvla::cli::usage_error(err, "--camera FILE (or --frame FILE) is required (once per frame)");
  if (!depths.empty() && !depthf.empty()) return gvla::cli::usage_error(err, "give --depth or --depth-f32 for every frame, not both");
  if (whole.empty() && (depths.size() + depthf.size() != n || masks.size() != n))
    return gvla::cli::usage_error(err, "give --depth (or --depth-f32) and --mask once per --camera");
  if (!grasps.empty() && grasps.size() != n) return gvla::cli::usage_error(err, "give --grasps once per frame (\"-\" for none)");
  if (!rgbs.empty() && rgbs.size() != n) return gvla::cli::usage_error(err, "give --rgb once per frame (\"-\" for none)");
  bool bad = false;
  const long offset = a.number<long>("label-offset", bad).value_or(1);
  const long seed = a.number<long>("seed", bad).value_or(42);
  if (bad || seed < 0 || seed > 0xFFFFFFFFL) return gvla::cli::usage_error(err, "--label-offset takes an integer, --seed one in [0, 2^32)" + a.number_problem());
  const std::string proposer = a.get_or("proposer", "antipodal");
  if (proposer != "antipodal" && proposer != "grasps") return gvla::cli::usage_error(err, "--proposer must be antipodal or grasps");
  if (proposer == "grasps" && grasps.empty()) return gvla::cli::usage_error(err, "--proposer grasps needs --grasps FILE");
  std::optional<std::set<long>> labels;
  if (a.has("labels")) {
    labels.emplace();
    std::stringstream ss(*a.get("labels"));
    std::string part;
    while (std::getline(ss, part, ',')) {
      long v = 0;
      auto [p, e] = std::from_chars(part.data(), part.data() + part.size(), v);
      if (e != std::errc() || p != part.data() + part.size() || v <= 0 || v > 65535)
        return gvla::cli::usage_error(err, "--labels takes non-zero integer labels separated by commas");
      labels->insert(v);
    }
    if (labels->empty()) return gvla::cli::usage_error(err, "--labels takes at least one label");
  }
  std::string overlay_dir = a.get_or("overlay", "");
  if (!overlay_dir.empty()) {
    std::error_code ec;
    fs::create_directories(overlay_dir, ec);
    if (ec) return gvla::cli::fail(err, gvla::error{gvla::make_error_code(gvla::core_errc::io_error), "cannot create " + overlay_dir});
  }
  const gvla::pipeline_settings ps{};  // the defaults, as a user gets them
  if (auto ok = ps.validate(); !ok) return gvla::cli::fail(err, ok.error());

  json frames = json::array();
  for (std::size_t i = 0; i < n; ++i) {
    // The frame through the common loader (the label option only lets a 16-bit mask in).
    // With --frame: the camera JSON names the depth, colour and label files (the labels are the mask).
    std::vector<std::string> argv_s =
        whole.empty() ? std::vector<std::string>{"--camera", cams[i], depths.empty() ? "--depth-f32" : "--depth",
                                                 depths.empty() ? depthf[i] : depths[i], "--mask", masks[i], "--label", "0"}
                      : std::vector<std::string>{"--frame", whole[i], "--label", "0"};
    std::vector<char*> argv;
    for (auto& s : argv_s) argv.push_back(s.data());
    std::string perr;
    const auto fa = args::parse(static_cast<int>(argv.size()), argv.data(), {}, perr);
    if (!fa) return gvla::cli::usage_error(err, perr);
    auto f = gvla::cli::load_frame(*fa, true,
                                   "name one in it as 'seg', or give --camera FILE --depth FILE --mask FILE instead of "
                                   "--frame (the frame's camera JSON serves as --camera)");
    if (!f) return gvla::cli::report(err, f.error());
    const bool assumed_pose = gvla::cli::assume_looking_down(f->camera);  // before the rows go to the world
    std::optional<frame_truth> truth;
    if (!grasps.empty() && grasps[i] != "-") {
      auto rows = gvla::io::read_graspnet_file(grasps[i]);
      if (!rows) return gvla::cli::fail(err, rows.error());
      truth.emplace();
      for (std::size_t r = 0; r < rows->rows(); ++r) {
        const auto v = rows->row(r);
        gvla::grasp_candidate c;
        Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
        T.topLeftCorner<3, 3>() << v[4], v[5], v[6], v[7], v[8], v[9], v[10], v[11], v[12];
        T.topRightCorner<3, 1>() << v[13], v[14], v[15];
        c.T_world_grasp = f->camera.cam.T_world_camera * Eigen::Isometry3d(T);
        c.score = v[0];
        c.width_m = v[1];
        c.depth_m = v[3];
        truth->raw.push_back(c);
        truth->object_id.push_back(rows->object_id(r));
      }
    }
    if (proposer == "grasps" && !truth) return gvla::cli::usage_error(err, "--proposer grasps needs --grasps FILE for every frame");
    std::optional<gvla::image<gvla::rgb8>> rgb;
    json rgb_note = nullptr;
    if (!whole.empty() && f->rgb) {
      rgb = std::move(*f->rgb);
      rgb_note = "the frame's, " + f->depth_source;
    } else if (!rgbs.empty() && rgbs[i] != "-") {
      auto img = gvla::io::read_png_rgb8(rgbs[i]);
      if (!img) return gvla::cli::fail(err, img.error());
      if (img->width() == f->camera.cam.intrinsics.width && img->height() == f->camera.cam.intrinsics.height) {
        rgb = std::move(*img);
        rgb_note = "used";
      } else {
        rgb_note = "not the depth's size (" + std::to_string(img->width()) + "x" + std::to_string(img->height()) +
                   "): overlay on a grey canvas";
      }
    }
    const std::string prefix = overlay_dir.empty() ? std::string()
                                                   : (fs::path(overlay_dir) / ("frame" + std::to_string(i) + "_label")).string();
    auto fr = eval_frame(*f, labels, ps, proposer, static_cast<std::uint32_t>(seed), truth ? &*truth : nullptr, offset,
                         rgb ? &*rgb : nullptr, prefix);
    if (!fr) return gvla::cli::fail(err, fr.error());
    json j = *fr;
    j["index"] = i;
    if (whole.empty()) {
      j["camera"] = cams[i];
      j["mask"] = masks[i];
    } else {
      j["frame"] = whole[i];
    }
    j["proposer"] = proposer;
    if (truth) j["grasps"] = grasps[i];
    if (!rgb_note.is_null()) j["rgb"] = rgb_note;
    if (assumed_pose) j["world"] = gvla::cli::looking_down_note;
    frames.push_back(j);
  }
  if (a.has("json")) {
    out << json{{"frames", frames},
                {"settings",
                 {{"depth_band", ps.depth_band.enabled},
                  {"occlusion_max_fraction", ps.grasp.filter.occlusion.max_fraction},
                  {"proposer", proposer},
                  {"seed", seed}}}}
               .dump(2, ' ', false, gvla::cli::replace_invalid)
        << "\n";
  } else {
    for (const auto& fr : frames) {
      print_table(out, fr);
      out << "\n";
    }
  }
  return 0;
}

const gvla::cli::registrar reg_eval{gvla::cli::command{
    "eval", "lift and grasp every labelled object of frames with the defaults; per-object metrics", kUsage, options(),
    {"json"}, run}};

}  // namespace eval_cmd
}  // namespace
