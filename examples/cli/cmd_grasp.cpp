// SPDX-License-Identifier: Apache-2.0
// gvla filter-grasps: grasp candidates (a file, or the antipodal proposer) against a scene
// cloud with the gripper model, optional FCL obstacles, and the nearest-centre pick.
#include "cli.hpp"
#include "io_common.hpp"

#include "gvla/backends/mask_segmenter.hpp"
#include "gvla/geometry/backproject.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/grasp/collision_filter.hpp"
#include "gvla/grasp/conventions.hpp"
#include "gvla/geometry/scene_cloud.hpp"
#include "gvla/grasp/grasp_stage.hpp"
#include "gvla/perception/lift_stage.hpp"
#include "gvla/grasp/selection.hpp"
#include "gvla/io/file.hpp"
#include "gvla/io/grasp_files.hpp"
#include "gvla/io/ply.hpp"
#ifdef GVLA_CLI_HAS_COLLISION
#include "gvla/collision/grasp_obstacles.hpp"
#include "gvla/collision/obstacles_json.hpp"
#endif

#include <Eigen/SVD>

#include <cmath>
#include <map>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

namespace {

using gvla::cli::args;
using nlohmann::json;

const char* kUsage =
    "usage: gvla filter-grasps (--frame FILE | --camera FILE --depth FILE | --scene FILE.ply [--camera FILE])\n"
    "                          (--mask FILE [--label V] | --frame's labels with --label V | --object FILE.ply)\n"
    "                          [--candidates FILE] [options]\n"
    "\n"
    "Filters 6-DoF grasp candidates against the scene with the parallel-jaw gripper model\n"
    "(fingers, palm, approach corridor), rejects grasps with no object points between the\n"
    "fingers, optionally tests them against FCL obstacles, and picks the accepted grasp whose\n"
    "TCP is nearest the object centre. Without --candidates, the embedded antipodal proposer\n"
    "makes them (deterministic for --seed).\n"
    "\n"
    "Scene and object (world frame = the camera JSON's T_world_camera):\n"
    "  --scene FILE.ply  the scene cloud (world frame), instead of back-projecting --depth\n"
    "  --object FILE.ply the object cloud (world frame), instead of --mask\n"
    "  --max-depth M     ignore depth beyond M metres when back-projecting (default: none)\n"
    "  --no-depth-band   keep every mask point; by default the mask's points outside its robust\n"
    "                    depth band (median +- 6 x 1.4826 x MAD, clamped to 2..25 cm, then cut\n"
    "                    at the first depth gap of more than 2 cm on each side of the median:\n"
    "                    flying pixels at the mask's edge, the table or an object behind) are\n"
    "                    dropped, as the pipeline's lift stage does (gvla::depth_band_options);\n"
    "                    the object centre is the centroid of the object cloud, as in the pipeline\n"
    "Candidates:\n"
    "  --candidates FILE .csv / .npy: GraspNet 17-column rows (graspnetAPI GraspGroup layout);\n"
    "                    .json: {\"convention\"?, \"frame\"?, \"candidates\": [{\"T\": 4x4 row-major,\n"
    "                    \"width\": m, \"score\"?, \"depth\"?}]} or a bare array of those objects\n"
    "  --convention C    graspnet | contact-graspnet | canonical: how the poses are expressed\n"
    "                    (default graspnet for rows, the JSON's \"convention\" or canonical)\n"
    "  --pose-frame F    camera | world: the frame of the poses (default camera for rows, the\n"
    "                    JSON's \"frame\" or world)\n"
    "  --object-id N     rows only: keep the rows whose object_id column equals N\n"
    "  --seed N          antipodal proposer seed (default 42)\n"
    "Filter and selection:\n"
    "  --min-points N    scene points inside one gripper part for it to collide (default 1)\n"
    "  --max-opening M   gripper maximum opening, metres (default 0.08, Franka Panda)\n"
    "  --no-corridor     disable the approach corridor behind the palm\n"
    "  --obstacles FILE  JSON {\"boxes\": [{\"T_world_box\": 4x4, \"half_extents\": [x,y,z]}],\n"
    "                    \"cylinders\": [{\"T_world_cylinder\": 4x4, \"radius\": r, \"half_height\": h}]}\n"
    "                    tested with FCL against the gripper boxes (rejection reason obstacle);\n"
    "                    the output's \"obstacles\" gives the file, the count and the count by kind\n"
    "  --occlusion P     reject | count | off: the occluded-space test against the depth image\n"
    "                    (default reject with --depth: a grasp with more than --max-hidden of its\n"
    "                    gripper volume behind the observed surface is rejected as occluded; off\n"
    "                    with --scene, which has no depth image)\n"
    "  --max-hidden F    the largest hidden fraction of the gripper volume (default 0.05)\n"
    "  --fail-on-invalid an invalid candidate (bad rotation, too wide, NaN) fails the command\n"
    "                    instead of being rejected as invalid and counted\n"
    "                    (rotations orthonormal to within 1e-3 are first re-orthonormalised)\n"
    "  --list N          list at most N kept candidates (default 20; all indices are always given)\n"
    "\n"
    "Output (stdout, JSON): scene / object summaries, candidate source and count, the counts\n"
    "per rejection reason (accepted, invalid, finger, palm, corridor, empty, occluded,\n"
    "obstacle), the kept candidates, the rejected indices per reason, and the chosen grasp\n"
    "(canonical frame: z approach, x closing, origin at the TCP). When nothing is feasible the\n"
    "report is still printed with \"chosen\": null and the error goes to stderr (exit 1).\n"
    "\n"
    "Frame options:\n";

std::set<std::string> options() {
  std::set<std::string> o = {"scene",      "object",      "max-depth", "candidates", "convention", "pose-frame",
                             "object-id",  "seed",        "min-points", "max-opening", "obstacles", "list",
                             "occlusion",  "max-hidden"};
  o.insert(gvla::cli::frame_options.begin(), gvla::cli::frame_options.end());
  return o;
}

json candidate_json(const gvla::grasp_candidate& c, std::size_t index) {
  json j{{"index", index},
         {"score", c.score},
         {"width_m", c.width_m},
         {"tcp_world", gvla::cli::vec_json(c.tcp_world())},
         {"approach_world", gvla::cli::vec_json(c.approach_world())},
         {"closing_world", gvla::cli::vec_json(c.closing_world())}};
  json T = json::array();
  for (int r = 0; r < 4; ++r)
    T.push_back({c.T_world_grasp.matrix()(r, 0), c.T_world_grasp.matrix()(r, 1), c.T_world_grasp.matrix()(r, 2),
                 c.T_world_grasp.matrix()(r, 3)});
  j["T_world_grasp"] = T;
  if (c.contact_world) j["contact_world"] = gvla::cli::vec_json(*c.contact_world);
  return j;
}

#ifdef GVLA_CLI_HAS_COLLISION
gvla::result<gvla::obstacle_set> read_obstacles(const std::string& path) {
  // Read through the CLI's bounded input reader (stdin, FIFOs), parsed by the library.
  auto text = gvla::cli::read_input(path, gvla::max_obstacles_json_bytes);
  if (!text) return gvla::forward_error(std::move(text.error()));
  return gvla::read_obstacle_set(*text);
}
#endif

struct loaded_candidates {
  std::vector<gvla::grasp_candidate> raw;  ///< in `convention`, in `frame`
  std::vector<std::size_t> source_index;   ///< row / element in the file
  gvla::grasp_convention convention{gvla::grasp_convention::canonical};
  std::string frame{"world"};
  std::size_t file_rows{0};
};

gvla::result<loaded_candidates> read_candidates(const args& a, std::string& usage) {
  loaded_candidates out;
  const std::string path = *a.get("candidates");
  const bool rows = gvla::cli::ends_with(path, ".csv") || gvla::cli::ends_with(path, ".npy");
  if (rows) {
    auto r = gvla::io::read_graspnet_file(path);
    if (!r) return gvla::forward_error(r.error());
    out.convention = gvla::grasp_convention::graspnet;
    out.frame = "camera";
    out.file_rows = r->rows();
    std::optional<double> id;
    if (a.has("object-id")) {
      bool bad = false;
      auto v = a.number<long>("object-id", bad);
      if (bad || !v) {
        usage = "--object-id must be an integer";
        return out;
      }
      id = static_cast<double>(*v);
    }
    for (std::size_t i = 0; i < r->rows(); ++i) {
      if (id && r->object_id(i) != *id) continue;
      const auto row = r->row(i);
      gvla::grasp_candidate c;
      Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
      T.topLeftCorner<3, 3>() << row[4], row[5], row[6], row[7], row[8], row[9], row[10], row[11], row[12];
      T.topRightCorner<3, 1>() << row[13], row[14], row[15];
      c.T_world_grasp.matrix() = T;
      c.score = row[0];
      c.width_m = row[1];
      c.depth_m = row[3];
      out.raw.push_back(c);
      out.source_index.push_back(i);
    }
  } else {
    if (a.has("object-id")) {
      usage = "--object-id applies to CSV / NPY rows only";
      return out;
    }
    auto text = gvla::cli::read_input(path, static_cast<std::size_t>(gvla::io::max_candidates_json_bytes));
    if (!text) return gvla::forward_error(std::move(text.error()));
    auto f = gvla::io::parse_candidates_json(*text);
    if (!f) return gvla::forward_error(std::move(f.error()));
    if (f->convention) out.convention = *f->convention;
    if (f->frame) out.frame = *f->frame == gvla::io::grasp_pose_frame::camera ? "camera" : "world";
    out.file_rows = f->candidates.size();
    out.raw = std::move(f->candidates);
    for (std::size_t i = 0; i < out.raw.size(); ++i) out.source_index.push_back(i);
  }
  if (a.has("convention")) {
    auto c = gvla::io::parse_grasp_convention(*a.get("convention"));
    if (!c) {
      usage = "--convention must be graspnet, contact-graspnet or canonical";
      return out;
    }
    out.convention = *c;
  }
  if (a.has("pose-frame")) {
    const std::string f = *a.get("pose-frame");
    if (f != "camera" && f != "world") {
      usage = "--pose-frame must be camera or world";
      return out;
    }
    out.frame = f;
  }
  return out;
}

int run(const args& a, std::ostream& out, std::ostream& err) {
  bool bad = false;
  const auto list_n = a.number<long>("list", bad).value_or(20);
  const auto min_points = a.number<long>("min-points", bad).value_or(1);
  const auto max_opening = a.number<double>("max-opening", bad).value_or(0.08);
  const auto seed = a.number<long>("seed", bad).value_or(42);
  const auto max_depth = a.number<double>("max-depth", bad);
  if (bad) return gvla::cli::usage_error(err, "--list, --min-points, --seed need integers; --max-opening, --max-depth numbers" + a.number_problem());
  if (list_n < 0 || min_points < 1 || seed < 0 || seed > 0xFFFFFFFFL)
    return gvla::cli::usage_error(err, "--list >= 0, --min-points >= 1, --seed in [0, 2^32)");
  if (!(std::isfinite(max_opening) && max_opening > 0.0) || (max_depth && !(*max_depth > 0.0)))
    return gvla::cli::usage_error(err, "--max-opening must be finite and > 0, --max-depth > 0 (metres)");
  // Depth from --depth / --depth-f32 or a whole frame (--frame FILE); the object's mask from
  // --mask or the frame's labels (--frame FILE --label V).
  const bool has_depth = a.has("depth") || a.has("depth-f32") || a.has("frame");
  const bool has_mask = a.has("mask") || (a.has("frame") && a.has("label"));
  if (a.has("scene") == has_depth)
    return gvla::cli::usage_error(err, "give exactly one of --depth FILE (or --frame FILE) and --scene FILE.ply");
  if (a.has("object") == has_mask)
    return gvla::cli::usage_error(err, "give exactly one of --mask FILE (or --frame FILE --label V) and --object FILE.ply");

  // Camera (optional with --scene: the viewpoint of the normals and the frame of the rows).
  gvla::camera cam;
  std::optional<gvla::cli::loaded_frame> frame;
  if (has_depth) {
    auto f = gvla::cli::load_frame(a, false);
    if (!f) return gvla::cli::report(err, f.error());
    frame = std::move(*f);
    cam = frame->camera.cam;
  } else if (a.has("camera")) {
    auto c = gvla::io::read_camera_json(*a.get("camera"));
    if (!c) return gvla::cli::fail(err, c.error());
    cam = c->cam;
  }
  if (has_mask && !frame) return gvla::cli::usage_error(err, "--mask needs --depth and --camera (or --frame)");
  if (has_mask && frame->label) {
    // A label no pixel has is told as demo tells it (the given-mask segmenter's check), not
    // as an object without points.
    gvla::given_mask_segmenter labelled;
    auto present = std::visit(
        [&](const auto& img) {
          using L = std::decay_t<decltype(img(0, 0))>;
          return labelled.add_label(img.view(), static_cast<L>(*frame->label), "object", gvla::object_role::target);
        },
        *frame->mask);
    if (!present) return gvla::cli::fail(err, present.error());
  }

  // The scene: the depth back-projected once (gvla::scene_cloud), or a PLY. The object: the
  // mask's scene points within its robust depth band (the lift stage's rule), or a PLY.
  gvla::scene_depth_range range;
  range.min_depth = 0.0f;
  range.max_depth = max_depth ? static_cast<float>(*max_depth) : std::numeric_limits<float>::infinity();
  gvla::point_cloud scene, object;
  std::optional<gvla::scene_cloud> shared;
  std::size_t band_outliers = 0;
  if (frame) {
    auto s = gvla::cli::with_depth(*frame, [&](const auto& d) { return gvla::scene_cloud::create(d, cam, range); });
    if (!s) return gvla::cli::fail(err, s.error());
    shared = std::move(*s);
    scene = shared->points();
  } else {
    auto s = gvla::io::read_ply(*a.get("scene"));
    if (!s) return gvla::cli::fail(err, s.error());
    scene = std::move(*s);
  }
  if (has_mask) {
    gvla::depth_band_options band;
    band.enabled = !a.has("no-depth-band");
    auto o = gvla::cli::with_depth(*frame, [&](const auto& d) {
      return gvla::cli::with_mask(*frame, [&](const auto& m) { return gvla::banded_mask_cloud(*shared, d, m, band); });
    });
    if (!o) return gvla::cli::fail(err, o.error());
    object = std::move(o->cloud_world);
    band_outliers = o->outliers;
  } else {
    auto o = gvla::io::read_ply(*a.get("object"));
    if (!o) return gvla::cli::fail(err, o.error());
    object = std::move(*o);
  }

  gvla::parallel_jaw_gripper gripper;
  gripper.max_opening_m = max_opening;
  if (a.has("no-corridor")) gripper.corridor_length_m = 0.0;
  if (auto ok = gripper.validate(); !ok) return gvla::cli::fail(err, ok.error());

  // The grasp stage's own rules: the object's cloud and centre, the conversion (with the
  // re-orthonormalisation), the filter and the selection (gvla/grasp/grasp_stage.hpp).
  gvla::grasp_stage_settings gs;
  gs.gripper = gripper;
  gs.filter.min_points = static_cast<std::size_t>(min_points);
  gs.filter.on_invalid = a.has("fail-on-invalid") ? gvla::invalid_candidate_policy::fail : gvla::invalid_candidate_policy::reject;
  gs.centre = gvla::centre_source::object_cloud;
  // The occluded-space test needs the depth image: on by default with --depth, off with --scene.
  std::string occlusion = a.get("occlusion").value_or(frame ? "reject" : "off");
  if (occlusion == "reject") {
    gs.filter.occlusion.policy = gvla::occlusion_policy::reject_above_fraction;
  } else if (occlusion == "count") {
    gs.filter.occlusion.policy = gvla::occlusion_policy::count_only;
  } else if (occlusion == "off") {
    gs.filter.occlusion.policy = gvla::occlusion_policy::off;
  } else {
    return gvla::cli::usage_error(err, "--occlusion must be reject, count or off");
  }
  if (gs.filter.occlusion.policy != gvla::occlusion_policy::off && !frame)
    return gvla::cli::usage_error(err, "--occlusion reject|count needs --depth (the occluded-space test reads the depth image)");
  if (a.has("max-hidden")) {
    bool bad_h = false;
    const auto h = a.number<double>("max-hidden", bad_h);
    if (bad_h || !h || !(*h >= 0.0 && *h <= 1.0)) return gvla::cli::usage_error(err, "--max-hidden must be a fraction in [0, 1]");
    gs.filter.occlusion.max_fraction = *h;
  }
  const gvla::grasp_target target{"object", 0, {}, object.xyz, object.pixel_index};
  auto obj = gvla::grasp_object_of(scene.xyz, target, gs);
  if (!obj) return gvla::cli::fail(err, obj.error());
  const std::size_t n_obj = obj->cloud_world.size();
  const Eigen::Vector3d centre = obj->centre_world;

  // Candidates: from the file (in its convention and frame), or from the antipodal proposer.
  std::vector<gvla::grasp_candidate> raw;
  std::vector<std::size_t> file_index;  // file row of each raw candidate
  gvla::grasp_convention convention = gvla::grasp_convention::canonical;
  json source;
  if (a.has("candidates")) {
    std::string usage;
    auto l = read_candidates(a, usage);
    if (!usage.empty()) return gvla::cli::usage_error(err, usage);
    if (!l) return gvla::cli::fail(err, l.error());
    const Eigen::Isometry3d T_frame = l->frame == "camera" ? cam.T_world_camera : Eigen::Isometry3d::Identity();
    raw = std::move(l->raw);
    for (auto& c : raw) c.T_world_grasp = T_frame * c.T_world_grasp;
    file_index = std::move(l->source_index);
    convention = l->convention;
    source = {{"source", "file"},
              {"file", *a.get("candidates")},
              {"file_rows", l->file_rows},
              {"selected_rows", raw.size()},
              {"convention", std::string(gvla::to_string(l->convention))},
              {"frame", l->frame}};
  } else {
    gvla::antipodal_proposer proposer;
    proposer.gripper = gripper;
    proposer.settings.seed = static_cast<std::uint32_t>(seed);
    gvla::grasp_query q;
    q.object_cloud_world = obj->cloud_world;
    q.scene_cloud_world = scene.xyz;
    q.object_centre_world = centre;
    q.cam = cam;
    auto c = proposer.propose(q);
    if (!c) return gvla::cli::fail(err, c.error());
    raw = std::move(*c);
    for (std::size_t i = 0; i < raw.size(); ++i) file_index.push_back(i);
    source = {{"source", "antipodal"}, {"seed", seed}, {"convention", "canonical"}, {"frame", "world"}};
  }

  // Convert, filter (invalid candidates are rejected, not fatal) and select.
#ifdef GVLA_CLI_HAS_COLLISION
  gvla::obstacle_set obstacles;
  json obstacles_j = nullptr;
  if (a.has("obstacles")) {
    auto o = read_obstacles(*a.get("obstacles"));
    if (!o) return gvla::cli::fail(err, o.error());
    obstacles = std::move(*o);
    // What was loaded: the count, by kind.
    std::map<std::string, std::size_t> by_kind{{"box", 0}, {"cylinder", 0}, {"mesh", 0}};
    for (std::size_t i = 0; i < obstacles.size(); ++i) ++by_kind[std::string(gvla::to_string(obstacles.at(i).kind))];
    obstacles_j = {{"file", *a.get("obstacles")}, {"count", obstacles.size()}, {"by_kind", by_kind}};
  }
  const gvla::fcl_obstacle_check obstacle{&obstacles, gripper, 0.0};
#else
  if (a.has("obstacles")) return gvla::cli::usage_error(err, "--obstacles needs a build with FCL (gvla::collision)");
  const gvla::no_obstacle_check obstacle{};
#endif
  gvla::grasp_report g;
  const auto failure =
      frame ? gvla::cli::with_depth(*frame, [&](const auto& d) {
                return gvla::filter_and_select(std::span<const gvla::grasp_candidate>(raw), convention, scene.xyz, *obj,
                                               &d, cam, obstacle, gs, 0, g);
              })
            : gvla::filter_and_select(std::span<const gvla::grasp_candidate>(raw), convention, scene.xyz, *obj,
                                      static_cast<const gvla::depth_view<float>*>(nullptr), cam, obstacle, gs, 0, g);
  if (failure && failure->step == "filter") return gvla::cli::fail(err, failure->error);
  source["count"] = g.candidates.size();
  source["reorthonormalised"] = g.reorthonormalised;
  const auto row = [&](std::size_t k) { return file_index[g.source_index[k]]; };

  json report{{"scene", gvla::cli::cloud_json(scene, "world")},
              {"object", {{"points", n_obj}, {"depth_band_outliers", band_outliers}, {"centre_world", gvla::cli::vec_json(centre)}}},
              {"candidates", source}};
#ifdef GVLA_CLI_HAS_COLLISION
  if (!obstacles_j.is_null()) report["obstacles"] = obstacles_j;
#endif
  const auto& c = g.filter.counts;
  json counts_j = {{"accepted", c.accepted}, {"invalid", c.invalid}, {"finger", c.finger},
                   {"palm", c.palm},         {"corridor", c.corridor}, {"empty", c.empty},
                   {"occluded", c.occluded}, {"obstacle", c.obstacle}};
  json kept = json::array(), kept_indices = json::array();
  std::map<std::string, json> rejected;
  json unconv = json::array();
  for (const auto& [i, e] : g.unconvertible)
    unconv.push_back({{"index", file_index[i]}, {"error", gvla::cli::error_json(e)["error"]}});
  json chosen = nullptr;
  for (std::size_t k = 0; k < g.filter.reasons.size(); ++k) {
    if (g.filter.reasons[k] == gvla::rejection_reason::none) {
      kept_indices.push_back(row(k));
      if (kept.size() < static_cast<std::size_t>(list_n)) kept.push_back(candidate_json(g.candidates[k], row(k)));
    } else {
      rejected[std::string(gvla::to_string(g.filter.reasons[k]))].push_back(row(k));
    }
  }
  if (g.selection) {
    chosen = candidate_json(g.candidates[g.selection->index], row(g.selection->index));
    chosen["distance_to_centre_m"] = g.selection->distance_m;
  }
  std::optional<gvla::error> selection_error;
  if (failure) {
    selection_error = failure->error;
    if (selection_error->code == gvla::grasp_errc::no_candidates)
      selection_error->message = a.has("candidates") ? "no usable candidate in the file" : "the antipodal proposer found no grasp";
  }
  for (const auto& [i, e] : g.unconvertible) rejected["invalid"].push_back(file_index[i]);
  report["counts"] = counts_j;
  report["kept_indices"] = kept_indices;
  report["kept"] = kept;
  json rej = json::object();
  for (auto& [k, v] : rejected) rej[k] = v;
  report["rejected"] = rej;
  if (!unconv.empty()) report["unconvertible"] = unconv;
  report["chosen"] = chosen;
  out << report.dump(2, ' ', false, gvla::cli::replace_invalid) << "\n";
  if (selection_error) return gvla::cli::fail(err, *selection_error);
  return 0;
}

const gvla::cli::registrar reg_filter_grasps{gvla::cli::command{
    "filter-grasps", "filter grasp candidates (file or antipodal proposer) and pick one",
    std::string(kUsage) + gvla::cli::frame_options_help, options(), {"no-corridor", "no-depth-band", "fail-on-invalid"}, run}};

}  // namespace
