// SPDX-License-Identifier: Apache-2.0
// gvla filter-grasps: grasp candidates (a file, or the antipodal proposer) against a scene
// cloud with the gripper model, optional FCL obstacles, and the nearest-centre pick.
#include "cli.hpp"
#include "io_common.hpp"

#include "gvla/geometry/backproject.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/grasp/collision_filter.hpp"
#include "gvla/grasp/conventions.hpp"
#include "gvla/grasp/selection.hpp"
#include "gvla/io/file.hpp"
#include "gvla/io/grasp_files.hpp"
#include "gvla/io/ply.hpp"
#ifdef GVLA_CLI_HAS_COLLISION
#include "gvla/collision/grasp_obstacles.hpp"
#endif

#include <Eigen/SVD>

#include <map>
#include <string>
#include <vector>

namespace {

using gvla::cli::args;
using nlohmann::json;

const char* kUsage =
    "usage: gvla filter-grasps (--camera FILE --depth FILE | --scene FILE.ply [--camera FILE])\n"
    "                          (--mask FILE [--label V] | --object FILE.ply)\n"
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
    "Candidates:\n"
    "  --candidates FILE .csv / .npy: GraspNet 17-column rows (graspnetAPI GraspGroup layout);\n"
    "                    .json: {\"convention\"?, \"frame\"?, \"candidates\": [{\"T\": 4x4 row-major,\n"
    "                    \"width\": m, \"score\"?, \"depth\"?}]} or a bare array of those objects\n"
    "  --convention C    graspnet | contact-graspnet | canonical: how the poses are expressed\n"
    "                    (default graspnet for rows, the JSON's \"convention\" or canonical)\n"
    "  --frame F         camera | world: the frame of the poses (default camera for rows, the\n"
    "                    JSON's \"frame\" or world)\n"
    "  --object-id N     rows only: keep the rows whose object_id column equals N\n"
    "  --seed N          antipodal proposer seed (default 42)\n"
    "Filter and selection:\n"
    "  --min-points N    scene points inside one gripper part for it to collide (default 1)\n"
    "  --max-opening M   gripper maximum opening, metres (default 0.08, Franka Panda)\n"
    "  --no-corridor     disable the approach corridor behind the palm\n"
    "  --obstacles FILE  JSON {\"boxes\": [{\"T_world_box\": 4x4, \"half_extents\": [x,y,z]}],\n"
    "                    \"cylinders\": [{\"T_world_cylinder\": 4x4, \"radius\": r, \"half_height\": h}]}\n"
    "                    tested with FCL against the gripper boxes (rejection reason obstacle)\n"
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
  std::set<std::string> o = {"scene",   "object", "max-depth", "candidates", "convention", "frame", "object-id",
                             "seed",    "min-points", "max-opening", "obstacles", "list"};
  o.insert(gvla::cli::frame_options.begin(), gvla::cli::frame_options.end());
  return o;
}

gvla::result<Eigen::Matrix4d> json_pose(const json& j, const char* what) {
  auto bad = [&](const std::string& m) { return gvla::make_error(gvla::core_errc::bad_format, std::string(what) + ": " + m); };
  if (!j.is_array() || j.size() != 4) return bad("a pose is a 4x4 array of rows");
  Eigen::Matrix4d T;
  for (int r = 0; r < 4; ++r) {
    if (!j[r].is_array() || j[r].size() != 4) return bad("a pose is a 4x4 array of rows");
    for (int c = 0; c < 4; ++c) {
      if (!j[r][c].is_number()) return bad("pose entries must be numbers");
      T(r, c) = j[r][c].get<double>();
    }
  }
  return T;
}

gvla::result<double> json_num(const json& o, const char* key, std::optional<double> def = std::nullopt) {
  if (!o.contains(key)) {
    if (def) return *def;
    return gvla::make_error(gvla::core_errc::bad_format, std::string("missing \"") + key + "\"");
  }
  if (!o[key].is_number()) return gvla::make_error(gvla::core_errc::bad_format, std::string("\"") + key + "\" must be a number");
  return o[key].get<double>();
}

std::optional<gvla::grasp_convention> parse_convention(const std::string& s) {
  if (s == "graspnet") return gvla::grasp_convention::graspnet;
  if (s == "contact-graspnet" || s == "contact_graspnet") return gvla::grasp_convention::contact_graspnet;
  if (s == "canonical") return gvla::grasp_convention::canonical;
  return std::nullopt;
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
  auto parsed = gvla::cli::read_json_input(path, "obstacles file");
  if (!parsed) return gvla::forward_error(parsed.error());
  const json& j = *parsed;
  if (!j.is_object())
    return gvla::make_error(gvla::core_errc::bad_format, "obstacles file is not a JSON object");
  gvla::obstacle_set set;
  auto pose = [](const json& o, const char* key) -> gvla::result<Eigen::Isometry3d> {
    if (!o.contains(key)) return gvla::make_error(gvla::core_errc::bad_format, std::string("missing \"") + key + "\"");
    auto T = json_pose(o[key], key);
    if (!T) return gvla::forward_error(T.error());
    return gvla::make_isometry(*T);
  };
  std::size_t i = 0;
  const json none = json::array();
  const auto list_of = [&](const char* key) -> const json& {  // a reference, not a copy of the read tree
    const auto it = j.find(key);
    return it == j.end() ? none : *it;
  };
  if (!list_of("boxes").is_array() || !list_of("cylinders").is_array())
    return gvla::make_error(gvla::core_errc::bad_format, "\"boxes\" and \"cylinders\" must be arrays");
  const auto name_of = [](const json& o) {
    return o.contains("name") && o["name"].is_string() ? o["name"].get<std::string>() : std::string();
  };
  for (const json& b : list_of("boxes")) {
    if (!b.is_object()) return gvla::make_error(gvla::core_errc::bad_format, "a box is an object", std::nullopt, i);
    auto T = pose(b, "T_world_box");
    if (!T) return gvla::forward_error(gvla::error{T.error().code, T.error().message, std::nullopt, i});
    const json& h = b.contains("half_extents") ? b["half_extents"] : none;
    if (!h.is_array() || h.size() != 3 || !h[0].is_number() || !h[1].is_number() || !h[2].is_number())
      return gvla::make_error(gvla::core_errc::bad_format, "\"half_extents\" must be 3 numbers", std::nullopt, i);
    auto r = set.add_box(*T, {h[0].get<double>(), h[1].get<double>(), h[2].get<double>()}, name_of(b));
    if (!r) return gvla::forward_error(gvla::error{r.error().code, r.error().message, std::nullopt, i});
    ++i;
  }
  for (const json& c : list_of("cylinders")) {
    if (!c.is_object()) return gvla::make_error(gvla::core_errc::bad_format, "a cylinder is an object", std::nullopt, i);
    auto T = pose(c, "T_world_cylinder");
    if (!T) return gvla::forward_error(gvla::error{T.error().code, T.error().message, std::nullopt, i});
    auto r = json_num(c, "radius");
    auto h = json_num(c, "half_height");
    if (!r || !h) return gvla::make_error(gvla::core_errc::bad_format, "a cylinder needs radius and half_height", std::nullopt, i);
    auto k = set.add_cylinder(*T, *r, *h, name_of(c));
    if (!k) return gvla::forward_error(gvla::error{k.error().code, k.error().message, std::nullopt, i});
    ++i;
  }
  return set;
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
    auto parsed = gvla::cli::read_json_input(path, "candidates file");
    if (!parsed) return gvla::forward_error(parsed.error());
    const json& j = *parsed;
    const json* list = &j;
    if (j.is_object()) {
      if (j.contains("convention")) {
        if (!j["convention"].is_string() || !parse_convention(j["convention"].get<std::string>()))
          return gvla::make_error(gvla::core_errc::bad_format, "\"convention\" must be graspnet, contact-graspnet or canonical");
        out.convention = *parse_convention(j["convention"].get<std::string>());
      }
      if (j.contains("frame")) {
        if (!j["frame"].is_string() || (j["frame"] != "camera" && j["frame"] != "world"))
          return gvla::make_error(gvla::core_errc::bad_format, "\"frame\" must be camera or world");
        out.frame = j["frame"].get<std::string>();
      }
      if (!j.contains("candidates")) return gvla::make_error(gvla::core_errc::bad_format, "missing \"candidates\"");
      list = &j["candidates"];
    }
    if (!list->is_array()) return gvla::make_error(gvla::core_errc::bad_format, "candidates must be an array");
    out.file_rows = list->size();
    for (std::size_t i = 0; i < list->size(); ++i) {
      const json& o = (*list)[i];
      auto fail_at = [&](const gvla::error& e) { return gvla::forward_error(gvla::error{e.code, e.message, std::nullopt, i}); };
      if (!o.is_object()) return fail_at(gvla::error{gvla::make_error_code(gvla::core_errc::bad_format), "a candidate is an object"});
      if (!o.contains("T")) return fail_at(gvla::error{gvla::make_error_code(gvla::core_errc::bad_format), "missing \"T\""});
      auto T = json_pose(o["T"], "T");
      if (!T) return fail_at(T.error());
      auto w = json_num(o, "width");
      if (!w) return fail_at(w.error());
      auto s = json_num(o, "score", 0.0);
      if (!s) return fail_at(s.error());
      auto d = json_num(o, "depth", 0.0);
      if (!d) return fail_at(d.error());
      gvla::grasp_candidate c;
      c.T_world_grasp.matrix() = *T;
      c.width_m = *w;
      c.score = *s;
      c.depth_m = *d;
      out.raw.push_back(c);
      out.source_index.push_back(i);
    }
  }
  if (a.has("convention")) {
    auto c = parse_convention(*a.get("convention"));
    if (!c) {
      usage = "--convention must be graspnet, contact-graspnet or canonical";
      return out;
    }
    out.convention = *c;
  }
  if (a.has("frame")) {
    const std::string f = *a.get("frame");
    if (f != "camera" && f != "world") {
      usage = "--frame must be camera or world";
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
  if (bad) return gvla::cli::usage_error(err, "--list, --min-points, --seed need integers; --max-opening, --max-depth numbers");
  if (list_n < 0 || min_points < 1 || seed < 0 || seed > 0xFFFFFFFFL)
    return gvla::cli::usage_error(err, "--list >= 0, --min-points >= 1, --seed in [0, 2^32)");
  if (a.has("scene") == a.has("depth")) return gvla::cli::usage_error(err, "give exactly one of --depth FILE and --scene FILE.ply");
  if (a.has("object") == a.has("mask")) return gvla::cli::usage_error(err, "give exactly one of --mask FILE and --object FILE.ply");

  // Camera (optional with --scene: the viewpoint of the normals and the frame of the rows).
  gvla::camera cam;
  std::optional<gvla::cli::loaded_frame> frame;
  if (a.has("depth")) {
    auto f = gvla::cli::load_frame(a, false);
    if (!f) return gvla::cli::report(err, f.error());
    frame = std::move(*f);
    cam = frame->camera.cam;
  } else if (a.has("camera")) {
    auto c = gvla::io::read_camera_json(*a.get("camera"));
    if (!c) return gvla::cli::fail(err, c.error());
    cam = c->cam;
  }
  if (a.has("mask") && !frame) return gvla::cli::usage_error(err, "--mask needs --depth and --camera");

  gvla::backproject_options opt;
  opt.frame = gvla::cloud_frame::world;
  if (max_depth) opt.max_depth = static_cast<float>(*max_depth);
  gvla::point_cloud scene, object;
  if (frame) {
    auto s = gvla::cli::with_depth(*frame, [&](const auto& d) { return gvla::backproject(d, cam, opt); });
    if (!s) return gvla::cli::fail(err, s.error());
    scene = std::move(*s);
  } else {
    auto s = gvla::io::read_ply(*a.get("scene"));
    if (!s) return gvla::cli::fail(err, s.error());
    scene = std::move(*s);
  }
  if (a.has("mask")) {
    auto o = gvla::cli::with_depth(*frame, [&](const auto& d) {
      return gvla::cli::with_mask(*frame, [&](const auto& m) { return gvla::backproject(d, m, cam, opt); });
    });
    if (!o) return gvla::cli::fail(err, o.error());
    object = std::move(*o);
  } else {
    auto o = gvla::io::read_ply(*a.get("object"));
    if (!o) return gvla::cli::fail(err, o.error());
    object = std::move(*o);
  }
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  std::size_t n_obj = 0;
  for (const auto& p : object.xyz)
    if (p.allFinite()) {
      centre += p.cast<double>();
      ++n_obj;
    }
  if (n_obj == 0) return gvla::cli::fail(err, gvla::make_error(gvla::grasp_errc::empty_object, "the object has no 3D point").value());
  centre /= static_cast<double>(n_obj);

  gvla::parallel_jaw_gripper gripper;
  gripper.max_opening_m = max_opening;
  if (a.has("no-corridor")) gripper.corridor_length_m = 0.0;
  if (auto ok = gripper.validate(); !ok) return gvla::cli::fail(err, ok.error());

  // Candidates: from the file, or from the antipodal proposer.
  std::vector<gvla::grasp_candidate> cands;
  std::vector<std::size_t> source_index;
  std::vector<std::pair<std::size_t, gvla::error>> unconvertible;
  json source;
  std::size_t reorthonormalised = 0;
  if (a.has("candidates")) {
    std::string usage;
    auto l = read_candidates(a, usage);
    if (!usage.empty()) return gvla::cli::usage_error(err, usage);
    if (!l) return gvla::cli::fail(err, l.error());
    const Eigen::Isometry3d T_frame = l->frame == "camera" ? cam.T_world_camera : Eigen::Isometry3d::Identity();
    for (std::size_t i = 0; i < l->raw.size(); ++i) {
      gvla::grasp_candidate c = l->raw[i];
      // Rotations written in float32 or derived from pixels (fx != fy) are orthonormal to a few
      // 1e-4 only: project those within 1e-3 onto the nearest rotation (SVD), count them, and
      // leave worse ones to fail the conversion.
      const Eigen::Matrix3d R = c.T_world_grasp.linear();
      const double ortho = R.allFinite() ? (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() : 1.0;
      if (ortho > gvla::rotation_tolerance && ortho <= 1e-3 && R.determinant() > 0.0) {
        const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
        c.T_world_grasp.linear() = svd.matrixU() * svd.matrixV().transpose();
        ++reorthonormalised;
      }
      auto k = gvla::to_canonical(c, l->convention);
      if (!k) {  // an unconvertible pose is reported and counted as invalid, not fatal
        unconvertible.emplace_back(l->source_index[i], k.error());
        continue;
      }
      k->T_world_grasp = T_frame * k->T_world_grasp;
      cands.push_back(*k);
      source_index.push_back(l->source_index[i]);
    }
    source = {{"source", "file"},
              {"file", *a.get("candidates")},
              {"file_rows", l->file_rows},
              {"selected_rows", l->raw.size()},
              {"convention", std::string(gvla::to_string(l->convention))},
              {"frame", l->frame},
              {"reorthonormalised", reorthonormalised}};
  } else {
    gvla::antipodal_proposer proposer;
    proposer.gripper = gripper;
    proposer.settings.seed = static_cast<std::uint32_t>(seed);
    gvla::grasp_query q;
    q.object_cloud_world = object.xyz;
    q.scene_cloud_world = scene.xyz;
    q.object_centre_world = centre;
    q.cam = cam;
    auto c = proposer.propose(q);
    if (!c) return gvla::cli::fail(err, c.error());
    cands = std::move(*c);
    for (std::size_t i = 0; i < cands.size(); ++i) source_index.push_back(i);
    source = {{"source", "antipodal"}, {"seed", seed}, {"convention", "canonical"}, {"frame", "world"}};
  }
  source["count"] = cands.size();

  // Filter (invalid candidates are rejected, not fatal) and select.
#ifdef GVLA_CLI_HAS_COLLISION
  gvla::obstacle_set obstacles;
  if (a.has("obstacles")) {
    auto o = read_obstacles(*a.get("obstacles"));
    if (!o) return gvla::cli::fail(err, o.error());
    obstacles = std::move(*o);
  }
  gvla::grasp_filter<gvla::fcl_obstacle_check> filter;
  filter.obstacle = {&obstacles, gripper, 0.0};
#else
  if (a.has("obstacles")) return gvla::cli::usage_error(err, "--obstacles needs a build with FCL (gvla::collision)");
  gvla::grasp_filter<> filter;
#endif
  filter.gripper = gripper;
  filter.settings.min_points = static_cast<std::size_t>(min_points);
  filter.settings.on_invalid = gvla::invalid_candidate_policy::reject;

  json report{{"scene", gvla::cli::cloud_json(scene, "world")},
              {"object", {{"points", n_obj}, {"centre_world", gvla::cli::vec_json(centre)}}},
              {"candidates", source}};
  json counts_j;
  json kept = json::array(), kept_indices = json::array();
  std::map<std::string, json> rejected;
  json unconv = json::array();
  for (const auto& [i, e] : unconvertible) unconv.push_back({{"index", i}, {"error", gvla::cli::error_json(e)["error"]}});
  std::optional<gvla::error> selection_error;
  json chosen = nullptr;
  if (!cands.empty()) {
    auto f = filter.filter(std::span<const gvla::grasp_candidate>(cands), scene.xyz, object.xyz);
    if (!f) return gvla::cli::fail(err, f.error());
    const auto& c = f->counts;
    counts_j = {{"accepted", c.accepted}, {"invalid", c.invalid + unconvertible.size()}, {"finger", c.finger},
                {"palm", c.palm},         {"corridor", c.corridor},                      {"empty", c.empty},
                {"occluded", c.occluded}, {"obstacle", c.obstacle}};
    for (std::size_t i = 0; i < cands.size(); ++i) {
      if (f->reasons[i] == gvla::rejection_reason::none) {
        kept_indices.push_back(source_index[i]);
        if (kept.size() < static_cast<std::size_t>(list_n)) kept.push_back(candidate_json(cands[i], source_index[i]));
      } else {
        rejected[std::string(gvla::to_string(f->reasons[i]))].push_back(source_index[i]);
      }
    }
    auto s = gvla::select_nearest_centre(std::span<const gvla::grasp_candidate>(cands), *f, centre);
    if (s) {
      chosen = candidate_json(cands[s->index], source_index[s->index]);
      chosen["distance_to_centre_m"] = s->distance_m;
    } else {
      selection_error = s.error();
    }
  } else {
    counts_j = {{"accepted", 0}, {"invalid", unconvertible.size()}, {"finger", 0}, {"palm", 0},
                {"corridor", 0}, {"empty", 0}, {"occluded", 0}, {"obstacle", 0}};
    selection_error = gvla::make_error(gvla::grasp_errc::no_candidates,
                                       a.has("candidates") ? "no usable candidate in the file"
                                                           : "the antipodal proposer found no grasp")
                          .value();
  }
  for (const auto& [i, e] : unconvertible) rejected["invalid"].push_back(i);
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
    std::string(kUsage) + gvla::cli::frame_options_help, options(), {"no-corridor"}, run}};

}  // namespace
