// SPDX-License-Identifier: Apache-2.0
// gvla demo: the whole pipeline with the embedded defaults (colour segmenter, template
// LLM, antipodal proposer, optional hashing knowledge bank) on the built-in synthetic
// tabletop or on a user frame; writes an overlay PNG, a PLY of the scene with the path and
// the gripper, and the demonstration JSON. With --episodes N: a dataset of N randomised
// scenes made on a small thread pool (one pipeline per thread).
#include "cli.hpp"
#include "front_end.hpp"
#include "io_common.hpp"

#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/mask_segmenter.hpp"
#include "gvla/backends/region_predictor.hpp"
#include "gvla/backends/template_llm.hpp"
#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/knowledge/bank.hpp"
#include "gvla/pipeline/episode.hpp"
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/pipeline/visualize.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

using gvla::cli::args;
using nlohmann::json;
namespace fs = std::filesystem;

using demo_pipeline = gvla::pipeline<gvla::color_segmenter, gvla::template_llm, gvla::antipodal_proposer,
                                     gvla::knowledge_bank<>>;
/// On a user frame with --mask: the user's segmentation instead of the colour segmenter.
using mask_pipeline = gvla::pipeline<gvla::given_mask_segmenter, gvla::template_llm, gvla::antipodal_proposer,
                                     gvla::knowledge_bank<>>;

/// With --points / --vlm-*: the point front end (the clicks or the VLM's points -> masks by
/// region growing over the frame's points).
using point_pipeline = gvla::pipeline<gvla::point_front_end<gvla::cli::any_locator, gvla::region_grow_predictor>,
                                      gvla::template_llm, gvla::antipodal_proposer, gvla::knowledge_bank<>>;

const char* default_task = "pick up the green block and put it on the red mat";

std::string fmt(const char* f, double a) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, a);
  return buf;
}

std::string vec_str(const Eigen::Vector3d& v, int decimals = 3) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%.*f, %.*f, %.*f)", decimals, v.x(), decimals, v.y(), decimals, v.z());
  return buf;
}

// ---------------------------------------------------------------------------------------
// Report -> JSON / text
// ---------------------------------------------------------------------------------------

json timings_json(const gvla::pipeline_report& r) {
  json t = json::array();
  for (const auto& x : r.timings) t.push_back({{"stage", std::string(to_string(x.which))}, {"seconds", x.seconds}});
  return t;
}

json grasp_json(const gvla::pipeline_report& r) {
  const auto& g = r.grasp;
  json j{{"scene_points", g.scene_points},
         {"object_points", g.object_points},
         {"candidates", g.candidates.size()},
         {"object_centre_world", gvla::cli::vec_json(g.object_centre_world)}};
  const auto& c = g.filter.counts;
  j["filter"] = {{"accepted", c.accepted}, {"invalid", c.invalid},   {"finger", c.finger},   {"palm", c.palm},
                 {"corridor", c.corridor}, {"empty", c.empty},       {"occluded", c.occluded}, {"obstacle", c.obstacle}};
  if (g.selection && g.selection->index < g.candidates.size()) {
    const auto& s = *g.selection;
    const auto& k = g.candidates[s.index];
    const Eigen::Quaterniond q(k.T_world_grasp.linear());
    j["chosen"] = {{"index", s.index},
                   {"tcp_world", gvla::cli::vec_json(k.tcp_world())},
                   {"approach_world", gvla::cli::vec_json(k.approach_world())},
                   {"closing_world", gvla::cli::vec_json(k.closing_world())},
                   {"q_world_grasp", {q.w(), q.x(), q.y(), q.z()}},
                   {"width_m", k.width_m},
                   {"score", k.score},
                   {"distance_to_centre_m", s.distance_m},
                   {"considered", s.considered}};
  }
  return j;
}

json trajectory_json(const gvla::pipeline_report& r) {
  json w = json::array();
  if (!r.trajectory_world) return w;
  for (const auto& p : r.trajectory_world->waypoints) {
    const auto& q = p.q_world_tcp;
    w.push_back({{"kind", std::string(to_string(p.kind))},
                 {"p_world", gvla::cli::vec_json(p.p_world)},
                 {"q_world_tcp", {q.w(), q.x(), q.y(), q.z()}},
                 {"gripper", p.gripper_closed ? "closed" : "open"}});
  }
  return w;
}

json report_json(const gvla::pipeline_report& r) {
  json j;
  j["instruction"] = r.instruction;
  j["ok"] = r.ok();
  if (r.failed_stage) {
    j["failed_stage"] = std::string(to_string(*r.failed_stage));
    j["failure"] = gvla::cli::error_json(r.failure->error)["error"];
    j["failed_step"] = std::string(r.failure->step);
  }
  j["timings"] = timings_json(r);
  json objs = json::array();
  for (const auto& o : r.lifted.objects) {
    json pts = json::array(), px = json::array();
    for (const auto& p : o.points_world) pts.push_back(gvla::cli::vec_json(p));
    for (const auto& p : o.points_px) px.push_back(gvla::cli::vec_json(p));
    objs.push_back({{"label", o.label}, {"role", std::string(to_string(o.role))}, {"score", o.score},
                    {"points_px", px}, {"points_world", pts}});
  }
  j["objects"] = objs;
  j["segments"] = r.perception.segments.size();
  if (!r.perception.located.empty() || !r.perception.texts.empty()) j["located"] = gvla::cli::located_json(r.perception);
  j["lift_drops"] = r.lifted.drops.size();
  j["knowledge"] = r.knowledge.items.size();
  json attempts = json::array();
  for (const auto& a : r.plan.attempts) {
    json errs = json::array();
    for (const auto& e : a.errors) errs.push_back(gvla::cli::error_json(e)["error"]);
    attempts.push_back({{"errors", errs}, {"answer_chars", a.answer ? a.answer->text.size() : 0}});
  }
  j["plan"] = {{"attempts", attempts}, {"ok", r.plan.path.has_value()}};
  if (r.plan.path) {
    json steps = json::array();
    for (const auto& s : r.plan.path->path_world) {
      if (s.is_point())
        steps.push_back({{"point", gvla::cli::vec_json(s.p_world)}});
      else
        steps.push_back({{"action", std::string(to_string(s.action))}});
    }
    j["plan"]["path_world"] = steps;
  }
  j["grasp"] = grasp_json(r);
  // The plan-grasp consistency check (settings.plan_grasp): the path's point before Grasp
  // against the chosen grasp's TCP, per checked plan.
  json checks = json::array();
  for (const auto& c : r.plan_grasp.checks)
    checks.push_back({{"plan_attempt", c.plan_attempt},
                      {"path_grasp_world", gvla::cli::vec_json(c.path_grasp_world)},
                      {"grasp_tcp_world", gvla::cli::vec_json(c.grasp_tcp_world)},
                      {"distance_m", c.distance_m},
                      {"within", c.within}});
  j["plan_grasp"] = {{"checks", checks}, {"consistent", r.plan_grasp.consistent()}, {"replanned", r.plan_grasp.replanned}};
  j["warnings"] = r.warnings;
  j["waypoints"] = trajectory_json(r);
  if (r.learned) j["learned"] = {{"items", r.learned->items.size()}, {"verdict", r.learned->verdict.status == gvla::outcome::success ? "success" : "failure"}, {"thoughts", r.learned->verdict.thoughts}};
  return j;
}

void print_report(std::ostream& out, const gvla::pipeline_report& r, double total_s) {
  out << "stage       time (ms)  status\n";
  for (const auto& t : r.timings) {
    std::string status = "ok";
    if (r.failed_stage && *r.failed_stage == t.which) status = "FAILED";
    for (const auto& [s, e] : r.other_failures)
      if (s == t.which) status = "failed";
    char buf[128];
    std::snprintf(buf, sizeof buf, "%-10s %10.2f  %s\n", std::string(to_string(t.which)).c_str(), t.seconds * 1e3,
                  status.c_str());
    out << buf;
  }
  out << fmt("total      %10.2f\n", total_s * 1e3);
  if (r.failure) out << "failure: " << to_string(*r.failed_stage) << ": " << r.failure->what() << "\n";
  for (const auto& [s, e] : r.other_failures) out << "also failed: " << to_string(s) << ": " << e.what() << "\n";

  out << "\nobjects:\n";
  for (const auto& o : r.lifted.objects) {
    out << "  " << o.label << " (" << to_string(o.role) << "): " << o.points_world.size() << " points";
    if (!o.points_world.empty()) out << ", centre " << vec_str(o.centre_world()) << " m";
    out << "\n";
  }
  if (r.lifted.objects.empty()) out << "  (none)\n";

  const auto& g = r.grasp;
  out << "\ngrasp: " << g.candidates.size() << " candidates from " << g.object_points << " object points, "
      << g.filter.counts.accepted << " collision-free (rejected: finger " << g.filter.counts.finger << ", palm "
      << g.filter.counts.palm << ", corridor " << g.filter.counts.corridor << ", empty " << g.filter.counts.empty
      << ", occluded " << g.filter.counts.occluded << ", obstacle " << g.filter.counts.obstacle << ", invalid "
      << g.filter.counts.invalid << ")\n";
  if (g.selection && g.selection->index < g.candidates.size()) {
    const auto& k = g.candidates[g.selection->index];
    out << "  chosen #" << g.selection->index << ": TCP " << vec_str(k.tcp_world()) << " m, approach "
        << vec_str(k.approach_world()) << ", closing " << vec_str(k.closing_world()) << ", width "
        << fmt("%.3f", k.width_m) << " m, " << fmt("%.3f", g.selection->distance_m) << " m from the object centre\n";
  }
  out << "\nplan: " << r.plan.attempts.size() << " attempt(s)";
  if (!r.plan.path && !r.plan.attempts.empty() && r.failed_stage == gvla::stage::plan && r.failure)
    out << ", last error: " << r.failure->error.what();
  out << "\n";
  if (r.trajectory_world) {
    out << "path (" << r.trajectory_world->waypoints.size() << " waypoints, TCP in the world frame, metres):\n";
    std::size_t i = 0;
    for (const auto& w : r.trajectory_world->waypoints) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "  %2zu  %-9s %s  gripper %s\n", i++, std::string(to_string(w.kind)).c_str(),
                    vec_str(w.p_world).c_str(), w.gripper_closed ? "closed" : "open");
      out << buf;
    }
  }
  for (const auto& c : r.plan_grasp.checks)
    out << "plan-grasp check (plan " << c.plan_attempt << "): the path's point before Grasp is "
        << fmt("%.3f", c.distance_m) << " m from the chosen grasp's TCP" << (c.within ? "" : ", over the limit") << "\n";
  if (!r.warnings.empty()) {
    out << "\nwarnings:\n";
    for (const auto& w : r.warnings) out << "  " << w << "\n";
  }
}

// ---------------------------------------------------------------------------------------
// Pipeline setup, files
// ---------------------------------------------------------------------------------------

/// Settings shared by the single run and the episodes.
struct demo_options {
  std::optional<gvla::workspace> workspace;
  bool concurrent{false};
  int ply_stride{2};
};

template <class Pipeline>
void configure(Pipeline& p, const demo_options& o) {
  p.settings.plan.workspace_world = o.workspace;
  p.settings.concurrent_branches = o.concurrent;
  p.settings.knowledge.k = 0;
}

gvla::demonstration demonstration_of(const gvla::pipeline_report& r, const gvla::camera& cam) {
  gvla::demonstration d;
  d.instruction = r.instruction;
  d.cam = cam;
  d.objects = r.lifted.objects;
  if (r.trajectory_world) d.waypoints = r.trajectory_world->waypoints;
  d.outcome = r.ok() ? gvla::episode_outcome::unknown : gvla::episode_outcome::failure;
  if (r.failure) d.outcome_reason = std::string(to_string(*r.failed_stage)) + ": " + r.failure->what();
  return d;
}

/// Writes the overlay PNG, the PLY and the episode JSON into `dir`; returns their names.
template <class DepthT, class Pipeline>
gvla::result<json> write_outputs(const fs::path& dir, const gvla::rgbd_view<DepthT>& frame, const gvla::pipeline_report& r,
                                 const Pipeline& p, const gvla::demonstration& d, const demo_options& o) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return gvla::make_error(gvla::core_errc::io_error, "cannot create " + dir.string() + ": " + ec.message());
  json files;
  gvla::overlay_style style;
  style.gripper = p.settings.grasp.gripper;
  const auto overlay = gvla::draw_overlay(frame.rgb, frame.cam, r, style);
  if (!overlay.empty()) {
    const auto png = dir / "overlay.png";
    if (auto ok = gvla::io::write_png(png, overlay.view()); !ok) return gvla::forward_error(ok.error());
    files["overlay_png"] = png.string();
  }
  gvla::backproject_options bo;
  bo.min_depth = p.settings.scene.min_depth;
  bo.max_depth = p.settings.scene.max_depth;
  bo.frame = gvla::cloud_frame::world;
  bo.stride = o.ply_stride;
  auto cloud = frame.rgb.empty() ? gvla::backproject(frame.depth, frame.cam, bo)
                                 : gvla::backproject(frame.depth, frame.rgb, frame.cam, bo);
  if (!cloud) return gvla::forward_error(cloud.error());
  const auto c = gvla::scene_cloud_with_overlay(*cloud, r, p.settings.grasp.gripper);
  const auto ply = dir / "scene.ply";
  if (auto ok = gvla::io::write_ply(ply, c, gvla::io::ply_format::binary_little_endian); !ok)
    return gvla::forward_error(ok.error());
  files["scene_ply"] = ply.string();
  files["scene_ply_points"] = c.size();
  const auto ep = dir / "episode.json";
  if (auto ok = gvla::save_demonstration(ep, d); !ok) return gvla::forward_error(ok.error());
  files["episode_json"] = ep.string();
  return files;
}

/// The foundation summary of the built-in scene: the back-projected cloud, k samples of the
/// target's true mask, and their distance to its true surface; plus each lifted object's
/// points against the true surface of the object it names.
json synthetic_summary(const gvla::sim::scene& s, const gvla::pipeline_report& r, std::size_t target_index,
                       std::size_t k) {
  json j;
  gvla::backproject_options opt;
  opt.frame = gvla::cloud_frame::world;
  if (auto cloud = gvla::backproject(s.depth_view_mm(), s.cam, opt)) j["cloud"] = gvla::cli::cloud_json(*cloud, "world");
  const auto label = static_cast<std::uint8_t>(target_index + 1);
  const gvla::label_mask<std::uint8_t> mask{s.labels.view(), label};
  std::size_t mask_pixels = 0;
  for (const auto v : s.labels.storage()) mask_pixels += v == label ? 1 : 0;
  gvla::mask_sampling_options mopt;
  mopt.k = k;
  json samples = json::array();
  if (auto px = gvla::sample_mask_points(s.depth_view_mm(), mask, s.cam.intrinsics, mopt)) {
    double max_err = 0.0, sum_err = 0.0;
    for (const gvla::pixel& p : *px) {
      const Eigen::Vector2d uv(p.x, p.y);
      const Eigen::Vector3d p_camera = s.cam.intrinsics.unproject(uv, s.depth_view_mm().metres(p.x, p.y));
      const Eigen::Vector3d p_world = s.cam.T_world_camera * p_camera;
      const double e = s.distance_to_object(target_index, p_world);
      max_err = std::max(max_err, e);
      sum_err += e;
      samples.push_back({{"px", {p.x, p.y}}, {"world", gvla::cli::vec_json(p_world)}, {"error_m", e}});
    }
    if (!px->empty()) j["sample_error_m"] = {{"max", max_err}, {"mean", sum_err / static_cast<double>(px->size())}};
  }
  j["true_target"] = {{"label", s.config.objects[target_index].label},
                      {"mask_pixels", mask_pixels},
                      {"centre_world", gvla::cli::vec_json(s.object_centre(target_index))}};
  j["true_target"]["samples"] = samples;
  json lifted = json::array();
  for (const auto& o : r.lifted.objects) {
    const auto& objs = s.config.objects;
    const auto it = std::find_if(objs.begin(), objs.end(), [&](const auto& x) { return x.label == o.label; });
    if (it == objs.end() || o.points_world.empty()) continue;
    const auto i = static_cast<std::size_t>(it - objs.begin());
    double mx = 0.0;
    for (const auto& p : o.points_world) mx = std::max(mx, s.distance_to_object(i, p));
    lifted.push_back({{"label", o.label}, {"points", o.points_world.size()}, {"max_surface_error_m", mx}});
  }
  j["lifted_vs_truth"] = lifted;
  return j;
}

// ---------------------------------------------------------------------------------------
// Randomised scenes
// ---------------------------------------------------------------------------------------

struct episode_spec {
  gvla::sim::scene_config config;
  std::string instruction;
  std::string task_kind;        // pick_and_place, pick_and_lift, push
  std::size_t target{0};        // index into config.objects
  std::optional<std::size_t> destination;
  std::uint64_t seed{0};
};

struct palette_entry {
  const char* name;
  gvla::rgb8 rgb;
};
// Hues well inside the colour segmenter's bands (red 0, orange 28, yellow 55, green 125,
// cyan 185, blue 225, purple 275, pink 320 degrees).
constexpr palette_entry palette[] = {{"red", {210, 40, 40}},    {"green", {40, 180, 60}},  {"blue", {40, 70, 210}},
                                     {"yellow", {225, 205, 40}}, {"purple", {140, 50, 200}}, {"orange", {230, 120, 30}},
                                     {"cyan", {40, 190, 200}},   {"pink", {225, 60, 170}}};

episode_spec make_episode(std::uint64_t base_seed, std::size_t i, int width, int height) {
  std::seed_seq seq{static_cast<std::uint32_t>(base_seed), static_cast<std::uint32_t>(base_seed >> 32),
                    static_cast<std::uint32_t>(i), 0x9e3779b9u};
  std::mt19937 rng(seq);
  auto uni = [&](double a, double b) { return a + (b - a) * gvla::sim::detail::uniform01(rng); };
  auto pick = [&](int n) { return std::min(n - 1, static_cast<int>(gvla::sim::detail::uniform01(rng) * n)); };
  episode_spec e;
  e.seed = rng();
  e.config = gvla::sim::scene_config::tabletop(width, height, static_cast<std::uint32_t>(e.seed));
  e.config.objects.clear();
  std::vector<int> colours(std::size(palette));
  for (std::size_t k = 0; k < colours.size(); ++k) colours[k] = static_cast<int>(k);
  for (std::size_t k = colours.size(); k > 1; --k)  // Fisher-Yates on the portable uniform
    std::swap(colours[k - 1], colours[static_cast<std::size_t>(pick(static_cast<int>(k)))]);
  const int blocks = 2 + pick(3);  // 2..4 blocks, then a mat
  std::vector<Eigen::Vector2d> placed;
  std::vector<double> radii;
  auto place = [&](double radius) {
    for (int tries = 0; tries < 200; ++tries) {
      const Eigen::Vector2d xy(uni(-0.22, 0.22), uni(-0.18, 0.16));
      bool free = true;
      for (std::size_t k = 0; k < placed.size(); ++k) free = free && (xy - placed[k]).norm() > radius + radii[k] + 0.04;
      if (free) {
        placed.push_back(xy);
        radii.push_back(radius);
        return xy;
      }
    }
    placed.emplace_back(0.0, 0.0);  // crowded: accept an overlap (the episode may fail; that is data too)
    radii.push_back(radius);
    return placed.back();
  };
  const int mat_colour = colours[static_cast<std::size_t>(blocks)];
  const Eigen::Vector2d mat_xy = place(0.10);
  for (int b = 0; b < blocks; ++b) {
    const auto& c = palette[colours[static_cast<std::size_t>(b)]];
    gvla::sim::object_spec o;
    const bool can = pick(4) == 0;
    o.shape = can ? gvla::sim::shape_kind::cylinder : gvla::sim::shape_kind::box;
    o.label = std::string(c.name) + (can ? " can" : " block");
    const double w = uni(0.035, 0.06);
    o.size = can ? Eigen::Vector3d(w, w, uni(0.06, 0.11)) : Eigen::Vector3d(w, uni(0.035, 0.06), uni(0.04, 0.08));
    o.xy = place(0.5 * o.size.head<2>().norm());
    o.yaw = uni(-1.5, 1.5);
    o.colour = c.rgb;
    e.config.objects.push_back(o);
  }
  gvla::sim::object_spec mat;
  mat.label = std::string(palette[mat_colour].name) + " mat";
  mat.size = Eigen::Vector3d(uni(0.12, 0.18), uni(0.10, 0.14), 0.004);
  mat.xy = mat_xy;
  mat.yaw = uni(-0.6, 0.6);
  mat.colour = palette[mat_colour].rgb;
  e.config.objects.push_back(mat);
  e.target = static_cast<std::size_t>(pick(blocks));
  const std::string t = e.config.objects[e.target].label, m = mat.label;
  switch (pick(3)) {
    case 0:
      e.task_kind = "pick_and_place";
      e.instruction = "pick up the " + t + " and put it on the " + m;
      e.destination = e.config.objects.size() - 1;
      break;
    case 1:
      e.task_kind = "pick_and_lift";
      e.instruction = "pick up the " + t + " and lift it";
      break;
    default:
      e.task_kind = "push";
      e.instruction = "push the " + t + " towards the " + m;
      e.destination = e.config.objects.size() - 1;
      break;
  }
  return e;
}

/// Checks a finished run against the scene's truth: the grasp (or the push start) is on the
/// target, and a placing run releases above the destination. Empty string = success.
std::string check_against_truth(const episode_spec& e, const gvla::sim::scene& s, const gvla::pipeline_report& r) {
  if (!r.trajectory_world) return "no trajectory";
  const auto& tgt = e.config.objects[e.target];
  const double reach = 0.5 * tgt.size.head<2>().norm() + 0.02;
  const Eigen::Vector3d centre = s.object_centre(e.target);
  if (e.task_kind != "push") {
    if (!r.trajectory_world->grasp_waypoint) return "the path never grasps";
    const auto& g = r.trajectory_world->waypoints[*r.trajectory_world->grasp_waypoint];
    if ((g.p_world.head<2>() - centre.head<2>()).norm() > reach)
      return "the grasp is " + fmt("%.3f", (g.p_world.head<2>() - centre.head<2>()).norm()) + " m from the target";
  }
  if (e.task_kind == "pick_and_place") {
    const auto& mat = e.config.objects[*e.destination];
    // The last release, in the mat's frame (yaw about z), must be over its footprint.
    std::optional<Eigen::Vector2d> release;
    for (const auto& w : r.trajectory_world->waypoints)
      if (w.kind == gvla::waypoint_kind::open) release = w.p_world.head<2>();
    if (!release) return "the path never releases";
    const Eigen::Vector2d local = Eigen::Rotation2Dd(-mat.yaw) * (*release - mat.xy);
    if (std::abs(local.x()) > 0.5 * mat.size.x() || std::abs(local.y()) > 0.5 * mat.size.y())
      return "the release is " + fmt("%.3f", local.norm()) + " m from the mat centre, off its footprint";
  }
  return {};
}

struct episode_result {
  bool done{false};
  gvla::demonstration demo;
  std::string failed;  // "" = success; a stage name, or "truth"
  std::string reason;
  double seconds{0};
};

int run_episodes(const args& a, std::ostream& out, std::ostream& err, std::size_t n, std::uint64_t seed, int width,
                 int height, const fs::path& dir, const demo_options& o, bool as_json) {
  bool bad = false;
  const long threads_opt = a.number<long>("threads", bad).value_or(0);
  if (bad || threads_opt < 0 || threads_opt > 256) return gvla::cli::usage_error(err, "--threads must be in [0, 256] (0 = all cores)" + a.number_problem());
  unsigned threads = threads_opt > 0 ? static_cast<unsigned>(threads_opt) : std::max(1u, std::thread::hardware_concurrency());
  threads = static_cast<unsigned>(std::min<std::size_t>(threads, n));
  auto writer = gvla::dataset_writer::open(dir);
  if (!writer) return gvla::cli::fail(err, writer.error());
  const bool overlays = a.has("overlays");

  std::vector<episode_result> results(n);
  std::mutex mutex;  // guards results, next_write, the writer order and the progress line
  std::size_t next_write = 0, finished = 0, successes = 0;
  std::optional<gvla::error> write_error;
  std::atomic<std::size_t> next{0};
  const auto t0 = std::chrono::steady_clock::now();
  auto worker = [&] {
    demo_pipeline p;  // each thread its own pipeline
    configure(p, o);
    for (std::size_t i = next++; i < n; i = next++) {
      const auto te = std::chrono::steady_clock::now();
      const episode_spec e = make_episode(seed, i, width, height);
      const gvla::sim::scene s = gvla::sim::render(e.config);
      const gvla::rgbd_view<float> frame{s.rgb.view(), s.depth_view_m(), s.cam};
      if (!o.workspace) p.settings.plan.workspace_world = s.suggested_workspace();
      const auto r = p.run(frame, e.instruction);
      episode_result res;
      res.demo = demonstration_of(r, s.cam);
      res.demo.seed = e.seed;
      if (!r.ok()) {
        res.failed = std::string(to_string(*r.failed_stage));
        res.reason = r.failure->what();
      } else if (auto why = check_against_truth(e, s, r); !why.empty()) {
        res.failed = "truth";
        res.reason = why;
        res.demo.outcome = gvla::episode_outcome::failure;
        res.demo.outcome_reason = "checked against the scene: " + why;
      } else {
        res.demo.outcome = gvla::episode_outcome::success;
        res.demo.outcome_reason = "grasp on the target" + std::string(e.destination && e.task_kind == "pick_and_place"
                                                                           ? ", released above the destination"
                                                                           : "");
      }
      if (overlays) {
        gvla::overlay_style style;
        style.gripper = p.settings.grasp.gripper;
        char name[64];
        std::snprintf(name, sizeof name, "overlay_%06zu.png", i);
        (void)gvla::io::write_png(dir / name, gvla::draw_overlay(frame.rgb, frame.cam, r, style).view());
      }
      res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - te).count();
      res.done = true;
      std::scoped_lock lock(mutex);
      results[i] = std::move(res);
      ++finished;
      successes += results[i].failed.empty() ? 1 : 0;
      // Episodes are written in index order, whichever thread finishes first.
      while (next_write < n && results[next_write].done) {
        if (!write_error)
          if (auto w = (*writer)->add(results[next_write].demo); !w) write_error = w.error();
        results[next_write].demo = {};  // keep memory flat
        ++next_write;
      }
      const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      err << "\r[" << finished << "/" << n << "] " << successes << " ok, " << (finished - successes) << " failed, "
          << fmt("%.1f", static_cast<double>(finished) / std::max(el, 1e-9)) << " episodes/s" << std::flush;
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  err << "\n";
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (write_error) return gvla::cli::fail(err, *write_error);

  std::map<std::string, std::size_t> by_stage;
  json failures = json::array();
  for (std::size_t i = 0; i < n; ++i)
    if (!results[i].failed.empty()) {
      ++by_stage[results[i].failed];
      failures.push_back({{"episode", i}, {"stage", results[i].failed}, {"reason", results[i].reason}});
    }
  json j{{"episodes", n},
         {"successes", successes},
         {"failures", n - successes},
         {"failures_by_stage", by_stage},
         {"seconds", elapsed},
         {"episodes_per_second", static_cast<double>(n) / std::max(elapsed, 1e-9)},
         {"threads", threads},
         {"seed", seed},
         {"dataset", dir.string()},
         {"failed_episodes", failures}};
  if (as_json) {
    out << j.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
    return 0;
  }
  out << "episodes: " << n << " (" << threads << " threads, seed " << seed << ")\n"
      << "successes: " << successes << "\nfailures: " << (n - successes) << "\n";
  for (const auto& [stage, count] : by_stage) out << "  " << stage << ": " << count << "\n";
  for (std::size_t i = 0; i < n; ++i)
    if (!results[i].failed.empty())
      out << "  episode " << i << " [" << results[i].failed << "] " << results[i].reason << "\n";
  out << fmt("%.2f", elapsed) << " s, " << fmt("%.1f", static_cast<double>(n) / std::max(elapsed, 1e-9))
      << " episodes/s\ndataset: " << dir.string() << " (index.json + episode_NNNNNN.json)\n";
  return 0;
}

// ---------------------------------------------------------------------------------------
// The command
// ---------------------------------------------------------------------------------------

template <class Pipeline, class DepthT>
int run_one(const args& a, std::ostream& out, std::ostream& err, Pipeline& p, const gvla::rgbd_view<DepthT>& frame,
            const std::string& task, const fs::path& dir, const demo_options& o, bool as_json, json header,
            const gvla::sim::scene* synthetic, std::size_t k) {
  configure(p, o);
  if (a.has("bank")) {
    if (auto ok = p.knowledge.open_file(*a.get("bank")); !ok) return gvla::cli::fail(err, ok.error());
    p.settings.knowledge.k = 3;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const auto r = a.has("learn") ? p.run_and_learn(frame, task) : p.run(frame, task);
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  auto d = demonstration_of(r, frame.cam);
  if (synthetic) d.seed = synthetic->config.seed;
  json files;
  if (!a.has("no-files")) {
    auto f = write_outputs(dir, frame, r, p, d, o);
    if (!f) return gvla::cli::fail(err, f.error());
    files = *f;
  }
  json summary;
  if (synthetic) {
    std::size_t ti = 0;
    const auto& objs = synthetic->config.objects;
    if (const auto* t = r.target())
      for (std::size_t i = 0; i < objs.size(); ++i)
        if (objs[i].label == t->label) ti = i;
    summary = synthetic_summary(*synthetic, r, ti, k);
  }
  if (as_json) {
    json j = header;
    j["report"] = report_json(r);
    j["total_seconds"] = total;
    if (!summary.is_null()) j["foundation"] = summary;
    if (!files.is_null()) j["files"] = files;
    out << j.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  } else {
    out << "gvla demo: \"" << task << "\" on " << header["frame"]["source"].get<std::string>() << " ("
        << frame.cam.intrinsics.width << "x" << frame.cam.intrinsics.height << ")\n";
    if (header["frame"].contains("world")) out << header["frame"]["world"].get<std::string>() << "\n";
    out << "\n";
    print_report(out, r, total);
    if (!summary.is_null()) {
      out << "\ntruth check (built-in scene):\n";
      if (summary.contains("cloud")) out << "  scene cloud: " << summary["cloud"]["count"].get<std::size_t>() << " points\n";
      if (summary.contains("sample_error_m"))
        out << "  " << k << " samples of the true target mask: max distance to its surface "
            << fmt("%.4f", summary["sample_error_m"]["max"].get<double>()) << " m\n";
      for (const auto& l : summary["lifted_vs_truth"])
        out << "  lifted " << l["label"].get<std::string>() << ": " << l["points"].get<std::size_t>()
            << " points, max distance to the true surface " << fmt("%.4f", l["max_surface_error_m"].get<double>()) << " m\n";
    }
    if (!files.is_null()) {
      out << "\nwrote:\n";
      for (const char* key : {"overlay_png", "scene_ply", "episode_json"})
        if (files.contains(key)) out << "  " << files[key].get<std::string>() << "\n";
    }
  }
  if (!r.ok()) return gvla::cli::fail(err, r.failure->error);
  return 0;
}

/// Runs `f` with a point pipeline whose locator the command line names (--points, --vlm-*);
/// a bad option is a usage error, an unreadable file or tape a data error.
template <class F>
int with_point_pipeline(const args& a, std::ostream& err, const gvla::pinhole& K, const std::string& label, json& header,
                        F&& f) {
  auto loc = gvla::cli::make_locator(a, K, label);
  if (!loc) {
    if (loc.error().code == gvla::core_errc::invalid_argument) return gvla::cli::usage_error(err, loc.error().message);
    return gvla::cli::fail(err, loc.error());
  }
  point_pipeline p;
  p.segmenter.locator = std::move(*loc);
  header["frame"]["front_end"] = "points";
  return f(p);
}

int run_demo(const args& a, std::ostream& out, std::ostream& err) {
  bool bad = false;
  const int width = a.number<int>("width", bad).value_or(640);
  const int height = a.number<int>("height", bad).value_or(480);
  const long long seed = a.number<long long>("seed", bad).value_or(42);
  const long k = a.number<long>("k", bad).value_or(3);
  const long episodes = a.number<long>("episodes", bad).value_or(0);
  const long stride = a.number<long>("ply-stride", bad).value_or(2);
  if (bad) return gvla::cli::usage_error(err, "--width, --height, --seed, --k, --episodes, --threads and --ply-stride take integers" + a.number_problem());
  if (width < 16 || height < 16 || width > 4096 || height > 4096)
    return gvla::cli::usage_error(err, "--width and --height must be in [16, 4096]");
  if (seed < 0 || seed > 0xFFFFFFFFLL) return gvla::cli::usage_error(err, "--seed must be in [0, 2^32)");
  if (k < 1 || k > 1000) return gvla::cli::usage_error(err, "--k must be in [1, 1000]");
  if (episodes < 0 || episodes > 1000000) return gvla::cli::usage_error(err, "--episodes must be in [0, 1000000]");
  if (stride < 1 || stride > 64) return gvla::cli::usage_error(err, "--ply-stride must be in [1, 64]");
  const bool as_json = a.has("json");
  const fs::path dir = a.get_or("out", "gvla-demo-out");
  demo_options o;
  o.concurrent = a.has("concurrent");
  o.ply_stride = static_cast<int>(stride);
  if (a.has("workspace")) {
    std::vector<double> v;
    std::stringstream ss(*a.get("workspace"));
    std::string part;
    while (std::getline(ss, part, ',')) {
      const auto x = a.number_in<double>("workspace", part, bad);
      if (!x) return gvla::cli::usage_error(err, "--workspace takes 6 numbers" + a.number_problem());
      v.push_back(*x);
    }
    if (v.size() != 6) return gvla::cli::usage_error(err, "--workspace takes xmin,ymin,zmin,xmax,ymax,zmax (metres, world)");
    auto ws = gvla::workspace::create({v[0], v[1], v[2]}, {v[3], v[4], v[5]});
    if (!ws) return gvla::cli::fail_usage(err, ws.error());
    o.workspace = *ws;
  }
  const bool user_frame = a.has("frame") || a.has("camera") || a.has("depth") || a.has("depth-f32") || a.has("rgb");
  if (episodes > 0) {
    if (user_frame) return gvla::cli::usage_error(err, "--episodes makes its own scenes: drop the frame options");
    if (gvla::cli::wants_point_front_end(a) || a.has("record-vlm"))
      return gvla::cli::usage_error(err, "--points and --vlm-* are for a single run");
    if (a.has("bank") || a.has("learn")) return gvla::cli::usage_error(err, "--bank and --learn are for a single run");
    return run_episodes(a, out, err, static_cast<std::size_t>(episodes), static_cast<std::uint64_t>(seed), width, height,
                        dir, o, as_json);
  }
  if (a.has("learn") && !a.has("bank")) return gvla::cli::usage_error(err, "--learn needs --bank FILE");
  if (!gvla::cli::wants_point_front_end(a) && (a.has("record-vlm") || a.has("negative") || a.has("normalised")))
    return gvla::cli::usage_error(err, "--record-vlm, --negative and --normalised go with --points or --vlm-*");
  const std::string task = a.get_or("task", default_task);

  if (user_frame) {
    if (!a.has("rgb") && !a.has("frame"))
      return gvla::cli::usage_error(err, "--rgb FILE (or --frame FILE) is required (the segmenter and the overlay read colours)");
    if (a.has("name") && !a.has("points") && !a.has("mask") && !(a.has("frame") && a.has("label")))
      return gvla::cli::usage_error(err, "--name goes with --points or --mask (or --frame with --label)");
    auto f = gvla::cli::load_frame(a);
    if (!f) return gvla::cli::report(err, f.error());
    json header{{"frame", {{"source", "user frame"}, {"depth", gvla::cli::depth_json(*f)}}}};
    // Without the camera's pose, "up" is unknown: the camera is taken to look down on the
    // table, and the world is the camera frame turned over (x right, y up the image, z toward
    // the camera), so grasps approach along the view and the path lifts toward the camera.
    const bool assumed_pose = gvla::cli::assume_looking_down(f->camera);
    if (assumed_pose) header["frame"]["world"] = gvla::cli::looking_down_note;
    return gvla::cli::with_depth(*f, [&](const auto& depth) {
      using D = typename std::decay_t<decltype(depth)>::value_type;
      const gvla::rgbd_view<D> frame{f->rgb->view(), depth, f->camera.cam};
      if (gvla::cli::wants_point_front_end(a)) {
        if (f->mask) return gvla::cli::usage_error(err, "--points / --vlm-* replace the segmentation: drop --mask / --label");
        // The target is the first --points' object: its label names it in the default task.
        const std::string name = a.get_or("name", "object");
        const std::string point_task = a.get_or("task", "pick up the " + gvla::cli::points_target_label(a, name));
        return with_point_pipeline(a, err, frame.cam.intrinsics, name, header, [&](point_pipeline& p) {
          return run_one(a, out, err, p, frame, point_task, dir, o, as_json, header, nullptr, static_cast<std::size_t>(k));
        });
      }
      if (!f->mask) {  // the colour segmenter reads the task's colour words
        demo_pipeline p;
        return run_one(a, out, err, p, frame, task, dir, o, as_json, header, nullptr, static_cast<std::size_t>(k));
      }
      // The user's segmentation: the mask (or the pixels of --label) is the target object.
      mask_pipeline p;
      const std::string name = a.get_or("name", "object");
      gvla::result<void> added = std::visit(
          [&](const auto& img) -> gvla::result<void> {
            using L = std::decay_t<decltype(img(0, 0))>;
            if (f->label) return p.segmenter.add_label(img.view(), static_cast<L>(*f->label), name, gvla::object_role::target);
            gvla::image<std::uint8_t> binary(img.width(), img.height(), 0);
            for (int y = 0; y < img.height(); ++y)
              for (int x = 0; x < img.width(); ++x) binary(x, y) = img(x, y) != 0 ? 1 : 0;
            return p.segmenter.add_label(binary.view(), std::uint8_t{1}, name, gvla::object_role::target);
          },
          *f->mask);
      if (!added) return gvla::cli::fail(err, added.error());
      header["frame"]["mask"] = {{"label", f->label ? json(*f->label) : json(nullptr)}, {"name", name}};
      const std::string mask_task = a.get_or("task", "pick up the " + name);
      return run_one(a, out, err, p, frame, mask_task, dir, o, as_json, header, nullptr, static_cast<std::size_t>(k));
    });
  }
  const gvla::sim::scene s =
      gvla::sim::render(gvla::sim::scene_config::tabletop(width, height, static_cast<std::uint32_t>(seed)));
  if (!o.workspace) o.workspace = s.suggested_workspace();
  json header{{"frame",
               {{"source", "the built-in scene"},
                {"width", width},
                {"height", height},
                {"seed", seed},
                {"objects", s.config.objects.size()},
                {"invalid_pixels", s.invalid_count}}}};
  const gvla::rgbd_view<std::uint16_t> frame{s.rgb.view(), s.depth_view_mm(), s.cam};
  if (gvla::cli::wants_point_front_end(a)) {
    return with_point_pipeline(a, err, s.cam.intrinsics, a.get_or("name", "green block"), header, [&](point_pipeline& p) {
      return run_one(a, out, err, p, frame, task, dir, o, as_json, header, &s, static_cast<std::size_t>(k));
    });
  }
  demo_pipeline p;
  return run_one(a, out, err, p, frame, task, dir, o, as_json, header, &s, static_cast<std::size_t>(k));
}

const gvla::cli::registrar reg_demo{gvla::cli::command{
    "demo", "the whole pipeline with the embedded defaults: built-in scene, your frame, or a dataset",
    "usage: gvla demo [--task TEXT] [--out DIR] [--json] [scene or frame options]\n"
    "       gvla demo --episodes N [--seed S] [--threads T] [--out DIR] [--json] [--overlays]\n\n"
    "Runs perceive -> lift -> (plan || grasp) -> assemble with the embedded defaults: the colour\n"
    "segmenter (colour words of the task), the template LLM (pick-and-place, pick-and-lift and push\n"
    "tasks), the antipodal grasp proposer and the Panda gripper model. Prints a per-stage timing\n"
    "table, the objects, the chosen grasp and the 6-DoF path (TCP in the world frame, metres), and\n"
    "writes into --out DIR:\n"
    "  overlay.png   the RGB with the objects' points, the projected path and the gripper outline\n"
    "  scene.ply     the scene cloud (world frame) with the path (yellow) and the gripper (magenta)\n"
    "  episode.json  the demonstration (gvla.episode format, see pipeline/episode.hpp)\n"
    "On the built-in scene it also checks the lift against the rendered truth (back-projection,\n"
    "k samples of the target's true mask, each lifted object's distance to its true surface).\n"
    "A failing stage is shown in the table; the error is then also JSON on stderr (exit 1).\n\n"
    "options:\n"
    "  --task TEXT        the instruction (default \"pick up the green block and put it on the red mat\";\n"
    "                     on your frame with --mask or --points \"pick up the NAME\", NAME the target's)\n"
    "  --out DIR          output directory (default gvla-demo-out)\n"
    "  --json             one JSON document on stdout instead of the text report\n"
    "  --no-files         write nothing\n"
    "  --workspace X0,Y0,Z0,X1,Y1,Z1  the planner's workspace box, metres, world frame\n"
    "                     (default: the built-in scene's table area; on a user frame the box of the\n"
    "                     objects' points grown by 0.2 m, plus 0.4 m up)\n"
    "  --concurrent       run the grasp branch on a second thread\n"
    "  --ply-stride N     back-project every N-th pixel for scene.ply (default 2)\n"
    "  --bank FILE        a knowledge bank (JSONL) to retrieve from (3 items)\n"
    "  --learn            with --bank: judge the run and add what was learnt to the bank\n\n"
    "built-in scene:\n"
    "  --width W, --height H  image size in pixels, [16, 4096] (default 640 x 480)\n"
    "  --seed S               noise / hole seed (default 42); with --episodes, the dataset seed\n"
    "  --k N                  samples of the true target mask in the truth check (default 3)\n\n"
    "user frame (instead of the built-in scene; T_world_camera from the camera JSON):\n"
    "  --frame FILE       a camera JSON that names its depth, colour and label files\n"
    "                     (gvla/io/frame.hpp; a colour image at k x the depth's size or with\n"
    "                     its own color_camera is registered onto the depth grid), instead of\n"
    "                     --camera, --depth and --rgb; with --label V the frame's labels pick the target\n"
    "  --rgb FILE         8-bit RGB PNG registered to the depth (required without --frame)\n"
    "  --camera FILE      camera JSON: width, height, fx, fy, cx, cy (or K), depth_scale,\n"
    "                     optional 4x4 T_world_camera (required); without T_world_camera the\n"
    "                     camera is taken to look down on the table (world = camera turned\n"
    "                     over, z toward the camera) and the output says so\n"
    "  --depth FILE       16-bit PNG in units of depth_scale, or .npy ('<f4' metres / '<u2' units)\n"
    "  --depth-f32 FILE   raw little-endian float32 metres, width x height of the camera\n"
    "  --mask FILE        your segmentation instead of the colour segmenter: an 8-bit PNG\n"
    "                     (non-zero = the target) or instance labels with --label V (8 or 16 bit)\n"
    "  --label V          with --mask: the target is the pixels whose label is V\n"
    "  --name TEXT        with --mask, or --points without LABEL=: the target's name in the\n"
    "                     planner's prompt (default \"object\"; the default task is then \"pick up\n"
    "                     the TEXT\")\n\n"
    "point front end (a VLM's points or your clicks -> masks by RGB-D region growing), on the\n"
    "built-in scene or your frame; exactly one of --points, --vlm-text, --vlm-file, --vlm-tape:\n"
    "  --points [LABEL=]U,V[;U,V...]  one object's clicks, repeatable (the first is the target,\n"
    "                     default label --name, or \"green block\" on the built-in scene; on your\n"
    "                     frame the default task is \"pick up the LABEL\" of the first); pixels\n"
    "                     (origin top-left, centres at integers: u in [-0.5, W - 0.5), v in\n"
    "                     [-0.5, H - 0.5), as segment takes), or normalised (origin bottom-left,\n"
    "                     [0, 1]) with --normalised\n"
    "  --negative U,V[;U,V...]  negative clicks of the target (same units)\n"
    "  --vlm-text TEXT    a VLM's ASM answer, e.g. \"<ans>[[cup, (0.41, 0.52), (0.42, 0.50)]]</ans>\"\n"
    "  --vlm-file FILE    the same, from a file\n"
    "  --vlm-tape FILE    replay the locator answers recorded in FILE (gvla's record/replay tape)\n"
    "  --record-vlm FILE  record the locator's answers to FILE (replay with --vlm-tape)\n\n"
    "dataset:\n"
    "  --episodes N       N randomised scenes (2-4 coloured blocks or cans and a mat, random\n"
    "                     placement, colours, target and task: pick-and-place, pick-and-lift or\n"
    "                     push), run on a thread pool, written as a dataset into --out DIR\n"
    "                     (index.json + episode_NNNNNN.json). Each run is checked against the\n"
    "                     scene's truth (grasp on the target, release above the mat). Progress on\n"
    "                     stderr; a summary (successes, failures by stage, episodes/s) on stdout.\n"
    "  --threads T        worker threads (default 0 = all cores), one pipeline each\n"
    "  --overlays         also write overlay_NNNNNN.png per episode\n",
    {"task", "out", "workspace", "ply-stride", "bank", "width", "height", "seed", "k", "episodes", "threads", "frame", "camera",
     "depth", "depth-f32", "rgb", "mask", "label", "name", "points", "negative", "vlm-text", "vlm-file", "vlm-tape",
     "record-vlm"},
    {"json", "no-files", "concurrent", "learn", "overlays", "normalised"},
    run_demo}};

}  // namespace
