// SPDX-License-Identifier: Apache-2.0
/// @file
/// @brief The `gvla` module's frame and file readers, trajectory assembly, demonstration export and the record/replay tapes.
///
/// Everything here is a thin layer over the C++ calls (io/frame.hpp, io/camera_json.hpp,
/// io/depth_file.hpp, io/grasp_files.hpp, trajectory/trajectory.hpp, pipeline/episode.hpp,
/// backends/record_replay.hpp): the file reading, assembly and replay run with the GIL
/// released, and every gvla error raises `gvla.Error` (or its category's subclass) with the
/// C++ code. Dicts passed in are checked strictly: an unknown key is a `ValueError` (a
/// misspelt field is never dropped silently), a value of the wrong type a `TypeError`.

#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/record_replay.hpp"
#include "gvla/backends/template_llm.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/io/camera_json.hpp"
#include "gvla/io/depth_file.hpp"
#include "gvla/io/grasp_files.hpp"
#include "gvla/io/ply.hpp"
#if defined(GVLA_PYTHON_WITH_IO)
#include "gvla/io/frame.hpp"
#include "gvla/io/png.hpp"
#endif
#include "gvla/pipeline/episode.hpp"
#include "gvla/planning/path.hpp"
#include "gvla/trajectory/trajectory.hpp"

#include "module_util.hpp"

#include <pybind11/stl/filesystem.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

namespace gvla::python {

namespace {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------
// Small conversions
// ---------------------------------------------------------------------------------------

/// @brief `d[key]`, a `ValueError` naming it when absent.
py::object required(const py::dict& d, const char* key, const char* what) {
  if (!d.contains(key)) throw py::value_error(std::string(what) + " needs '" + key + "'");
  return d[key];
}

/// @brief Calls `f(dict, name, i)` for each dict of the list `o` (`what` names the list; each
/// dict's keys must be in `keys`).
template <class F>
void each_dict(const py::handle& o, const char* what, std::initializer_list<const char*> keys, F&& f) {
  if (py::isinstance<py::str>(o) || !py::isinstance<py::sequence>(o))
    throw py::type_error(std::string(what) + " must be a list of dicts, got " + type_name(o));
  std::size_t i = 0;
  for (const py::handle item : o) {
    const std::string name = std::string(what) + "[" + std::to_string(i) + "]";
    f(strict_dict(item, name.c_str(), keys), name, i);
    ++i;
  }
}

/// @brief The enumerator of `values` whose `to_string` is `s` (a `ValueError` naming `what` otherwise).
template <class E>
E named_arg(const std::string& s, const std::string& what, std::initializer_list<E> values) {
  std::string names;
  for (const E e : values) {
    if (s == to_string(e)) return e;
    names += (names.empty() ? "'" : ", '") + std::string(to_string(e)) + "'";
  }
  throw py::value_error(what + " must be one of " + names + ", got '" + s + "'");
}

/// @brief N numbers (a tuple, list or 1-D array) as doubles.
template <int N>
Eigen::Matrix<double, N, 1> numbers_arg(const py::handle& o, const char* name) {
  if (py::isinstance<py::str>(o) || !py::isinstance<py::sequence>(o))
    throw py::type_error(std::string(name) + " must be a sequence of " + std::to_string(N) + " numbers, got " + type_name(o));
  const py::sequence s = py::reinterpret_borrow<py::sequence>(o);
  if (s.size() != static_cast<std::size_t>(N))
    throw py::value_error(std::string(name) + " must have " + std::to_string(N) + " numbers, got " + std::to_string(s.size()));
  Eigen::Matrix<double, N, 1> v;
  for (int i = 0; i < N; ++i) v(i) = number_value(s[static_cast<std::size_t>(i)], std::string(name) + "[" + std::to_string(i) + "]");
  return v;
}


/// @brief An (H, W) image as a new array owning the pixels.
template <class T>
py::array_t<T> image2d_out(image<T>&& img) {
  const auto h = static_cast<py::ssize_t>(img.height()), w = static_cast<py::ssize_t>(img.width());
  const T* d = img.empty() ? nullptr : img.data();
  return owned<T>(std::move(img.storage()), d, {h, w});
}

py::array_t<std::uint8_t> rgb_out(image<rgb8>&& img) {
  static_assert(sizeof(rgb8) == 3);
  const auto h = static_cast<py::ssize_t>(img.height()), w = static_cast<py::ssize_t>(img.width());
  const auto* d = img.empty() ? nullptr : reinterpret_cast<const std::uint8_t*>(img.data());
  return owned<std::uint8_t>(std::move(img.storage()), d, {h, w, 3});
}

/// @brief An (H, W, 3) uint8 array, read in place.
image_view<rgb8> rgb_arg(const py::handle& o) {
  const py::array a = as_array(o, "rgb");
  const std::uint8_t* p = c_contiguous<std::uint8_t>(a, "rgb", {-1, -1, 3}, "uint8", "(H, W, 3)");
  if (a.shape(0) > max_image_side || a.shape(1) > max_image_side)
    throw raised_error{error{make_error_code(core_errc::too_large), "rgb is larger than 32768 pixels"}};
  return image_view<rgb8>(reinterpret_cast<const rgb8*>(p), static_cast<int>(a.shape(1)), static_cast<int>(a.shape(0)));
}

/// @brief (K, C) float64 rows read into fixed-size vectors (None: none).
template <class V>
std::vector<V> rows_arg(const py::handle& o, const char* name, const char* shape) {
  std::vector<V> out;
  if (o.is_none()) return out;
  constexpr auto C = static_cast<py::ssize_t>(V::RowsAtCompileTime);
  const py::array a = as_array(o, name);
  const double* p = c_contiguous<double>(a, name, {-1, C}, "float64", shape);
  for (py::ssize_t k = 0; k < a.shape(0); ++k) out.emplace_back(Eigen::Map<const V>(p + k * C));
  return out;
}

py::object json_out(const nlohmann::json& j) {
  return py::module_::import("json").attr("loads")(j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

// ---------------------------------------------------------------------------------------
// Frames and files
// ---------------------------------------------------------------------------------------

py::dict camera_file_out(const io::camera_file& c) {
  py::dict d;
  d["camera"] = c.cam;
  d["depth_scale"] = c.depth_scale ? py::object(py::float_(*c.depth_scale)) : py::object(py::none());
  d["has_T_world_camera"] = c.has_T_world_camera;
  return d;
}

#if defined(GVLA_PYTHON_WITH_IO)
py::dict frame_out(io::loaded_frame&& f) {
  py::dict d = camera_file_out(f.camera);
  d["depth"] = image2d_out(std::move(f.depth));
  d["rgb"] = rgb_out(std::move(f.rgb));
  d["rgb_valid"] = image2d_out(std::move(f.rgb_valid));
  d["labels"] = f.labels ? py::object(image2d_out(std::move(*f.labels))) : py::object(py::none());
  d["registration"] = std::string(io::to_string(f.registration));
  if (f.colour_intrinsics) {
    const pinhole& K = *f.colour_intrinsics;
    d["colour_intrinsics"] = py::dict(py::arg("fx") = K.fx, py::arg("fy") = K.fy, py::arg("cx") = K.cx,
                                      py::arg("cy") = K.cy, py::arg("width") = K.width, py::arg("height") = K.height);
  } else {
    d["colour_intrinsics"] = py::none();
  }
  d["T_colour_depth"] = matrix4_out(f.T_colour_depth.matrix());
  d["colour_unseen"] = f.colour_unseen;
  d["notes"] = f.notes;
  py::list files;
  for (const fs::path& p : f.files) files.append(p.string());
  d["files"] = files;
  return d;
}

py::dict load_frame_py(const fs::path& camera_json, const std::optional<fs::path>& depth, const std::optional<fs::path>& rgb,
                       const std::optional<fs::path>& labels, std::optional<double> occlusion_margin_m) {
  io::frame_load_options o;
  if (depth) o.paths.depth = *depth;
  if (rgb) o.paths.colour = *rgb;
  if (labels) o.paths.labels = *labels;
  if (occlusion_margin_m) o.align.occlusion_margin_m = static_cast<float>(*occlusion_margin_m);
  result<io::loaded_frame> f = make_error(core_errc::io_error, "unreachable");
  {
    py::gil_scoped_release nogil;
    f = io::load_frame(camera_json, o);
  }
  return frame_out(unwrap(std::move(f)));
}
#endif

/// @brief A depth file in metres: .npy ('<f4' metres, '<u2' units), .png (16-bit units) or
/// .bin / .raw (float32 metres, with its size).
py::array_t<float> read_depth_py(const fs::path& path, std::optional<double> depth_scale,
                                 std::optional<int_param<int, "width">> width, std::optional<int_param<int, "height">> height) {
  if (depth_scale && !(std::isfinite(*depth_scale) && *depth_scale > 0.0))
    throw raised_error{error{make_error_code(core_errc::invalid_argument), "depth_scale must be finite and > 0"}};
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  const bool raw = ext == ".bin" || ext == ".raw";
  if (raw && (!width || !height)) throw py::value_error("a raw float32 depth file needs width and height");
  if (!raw && (width || height)) throw py::value_error("width and height go with raw (.bin / .raw) depth files only");
  const auto to_metres = [&](result<image<std::uint16_t>>&& u) -> result<image<float>> {
    if (!u) return forward_error(std::move(u.error()));
    if (!depth_scale)
      return make_error(core_errc::invalid_argument, "'" + path.string() + "' holds uint16 units: give depth_scale (units per metre)");
    return io::units_to_metres(*u, static_cast<float>(*depth_scale));  // the uint16 back-projection's product
  };
  result<image<float>> r = make_error(core_errc::io_error, "unreachable");
  {
    py::gil_scoped_release nogil;
    if (ext == ".npy") {
      auto h = io::read_npy_header(path);
      if (!h)
        r = forward_error(std::move(h.error()));
      else if (h->descr == "<u2")
        r = to_metres(io::read_npy_u16(path));
      else
        r = io::read_npy_f32(path);
    } else if (ext == ".png") {
#if defined(GVLA_PYTHON_WITH_IO)
      r = to_metres(io::read_png_gray16(path));
#else
      r = make_error(core_errc::invalid_argument, "this gvla module is built without gvla::io (no PNG reader)");
#endif
    } else if (raw) {
      r = io::read_depth_f32_raw(path, *width, *height);
    } else {
      r = make_error(core_errc::bad_format, "depth file '" + path.string() + "': the extension must be .npy, .png, .bin or .raw");
    }
  }
  return image2d_out(unwrap(std::move(r)));
}

/// @brief GraspNet rows (CSV, or .npy by the extension) as an (N, 17) float64 array.
py::array_t<double> read_graspnet_py(const fs::path& path) {
  result<io::graspnet_rows> r = make_error(core_errc::io_error, "unreachable");
  {
    py::gil_scoped_release nogil;
    r = io::read_graspnet_file(path);
  }
  io::graspnet_rows rows = unwrap(std::move(r));
  const auto n = static_cast<py::ssize_t>(rows.rows());
  const double* d = rows.values.empty() ? nullptr : rows.values.data();
  return owned<double>(std::move(rows.values), d, {n, static_cast<py::ssize_t>(graspnet_row_size)});
}

/// @brief Candidates as (poses (N, 4, 4), widths (N,), scores (N,)) float64 arrays.
py::tuple candidates_out(const std::vector<grasp_candidate>& cs) {
  const auto n = static_cast<py::ssize_t>(cs.size());
  py::array_t<double> poses({n, py::ssize_t{4}, py::ssize_t{4}}), widths(n), scores(n);
  auto p = poses.mutable_unchecked<3>();
  auto w = widths.mutable_unchecked<1>();
  auto s = scores.mutable_unchecked<1>();
  for (py::ssize_t i = 0; i < n; ++i) {
    const grasp_candidate& c = cs[static_cast<std::size_t>(i)];
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 4; ++k) p(i, r, k) = c.T_world_grasp.matrix()(r, k);
    w(i) = c.width_m;
    s(i) = c.score;
  }
  return py::make_tuple(poses, widths, scores);
}

/// @brief A candidates JSON (io/grasp_files.hpp), poses as written: dict(poses, widths,
/// scores, depths, convention, frame).
py::dict read_candidates_py(const fs::path& path) {
  result<io::candidates_file> r = make_error(core_errc::io_error, "unreachable");
  {
    py::gil_scoped_release nogil;
    r = io::read_candidates_json(path);
  }
  const io::candidates_file f = unwrap(std::move(r));
  const py::tuple pws = candidates_out(f.candidates);
  py::dict d;
  d["poses"] = pws[0];
  d["widths"] = pws[1];
  d["scores"] = pws[2];
  std::vector<double> depths;
  for (const grasp_candidate& c : f.candidates) depths.push_back(c.depth_m);
  d["depths"] = vector_out(std::move(depths));
  d["convention"] = f.convention ? py::object(py::str(std::string(to_string(*f.convention)))) : py::object(py::none());
  d["frame"] = f.frame ? py::object(py::str(*f.frame == io::grasp_pose_frame::camera ? "camera" : "world"))
                       : py::object(py::none());
  return d;
}

/// @brief A PLY cloud: (points (N, 3) float32, colours (N, 3) uint8 or None).
py::tuple read_ply_py(const fs::path& path) {
  result<point_cloud> r = make_error(core_errc::io_error, "unreachable");
  {
    py::gil_scoped_release nogil;
    r = io::read_ply(path);
  }
  point_cloud c = unwrap(std::move(r));
  py::object rgb = py::none();
  if (c.has_rgb()) {
    const auto n = static_cast<py::ssize_t>(c.rgb.size());
    const auto* d = reinterpret_cast<const std::uint8_t*>(c.rgb.data());
    rgb = owned<std::uint8_t>(std::move(c.rgb), d, {n, 3});
  }
  return py::make_tuple(points_out(std::move(c.xyz)), rgb);
}

void write_ply_py(const fs::path& path, const py::object& points, const py::object& rgb, bool binary) {
  const std::span<const Eigen::Vector3f> xyz = points_arg(points, "points");
  std::span<const rgb8> colours;
  if (!rgb.is_none()) {
    const py::array a = as_array(rgb, "rgb");
    const auto n = static_cast<py::ssize_t>(xyz.size());
    const std::uint8_t* p = c_contiguous<std::uint8_t>(a, "rgb", {n, 3}, "uint8", "(N, 3) with N = len(points)");
    colours = {reinterpret_cast<const rgb8*>(p), xyz.size()};
  }
  result<void> r;
  {
    py::gil_scoped_release nogil;
    r = io::write_ply(path, std::vector<Eigen::Vector3f>(xyz.begin(), xyz.end()),
                      binary ? io::ply_format::binary_little_endian : io::ply_format::ascii, colours);
  }
  unwrap(r);
}

// ---------------------------------------------------------------------------------------
// Paths and waypoints
// ---------------------------------------------------------------------------------------

/// @brief Path steps from dicts of the report's shape: kind 'point' with p_world (x, y, z),
/// or kind 'action' with action (a vocabulary name); the other key may be None or absent.
std::vector<world_step> path_arg(const py::handle& o) {
  std::vector<world_step> out;
  each_dict(o, "path", {"kind", "p_world", "action"}, [&out](const py::dict& d, const std::string& what, std::size_t) {
    const std::string kind = py::cast<std::string>(required(d, "kind", what.c_str()));
    world_step s;
    if (kind == "point") {
      s.type = path_step::kind::point;
      s.p_world = numbers_arg<3>(required(d, "p_world", what.c_str()), (what + "['p_world']").c_str());
    } else if (kind == "action") {
      s.type = path_step::kind::action;
      s.action = named_arg(py::cast<std::string>(required(d, "action", what.c_str())), what + "['action']",
                           {gripper_action::open_gripper, gripper_action::close_gripper, gripper_action::grasp});
    } else {
      throw py::value_error(what + "['kind'] must be 'point' or 'action', got '" + kind + "'");
    }
    out.push_back(s);
  });
  return out;
}

/// @brief Waypoints from dicts of `waypoint_out`'s shape (every key required).
std::vector<ee_waypoint> waypoints_arg(const py::handle& o) {
  std::vector<ee_waypoint> out;
  each_dict(o, "waypoints", {"kind", "p_world", "q_world_tcp", "gripper_closed"},
            [&out](const py::dict& d, const std::string& what, std::size_t i) {
    ee_waypoint w;
    w.kind = named_arg(py::cast<std::string>(required(d, "kind", what.c_str())), what + "['kind']",
                       {waypoint_kind::path, waypoint_kind::pre_grasp, waypoint_kind::grasp, waypoint_kind::close,
                        waypoint_kind::open});
    w.p_world = numbers_arg<3>(required(d, "p_world", what.c_str()), (what + "['p_world']").c_str());
    const Eigen::Vector4d q = numbers_arg<4>(required(d, "q_world_tcp", what.c_str()), (what + "['q_world_tcp']").c_str());
    w.q_world_tcp = Eigen::Quaterniond(q(0), q(1), q(2), q(3));
    const py::object closed = required(d, "gripper_closed", what.c_str());
    if (!py::isinstance<py::bool_>(closed)) throw py::type_error(what + "['gripper_closed'] must be a bool, got " + type_name(closed));
    w.gripper_closed = py::cast<bool>(closed);
    w.source_step = i;
    out.push_back(w);
  });
  return out;
}

py::list assemble_trajectory_py(const py::object& path, const py::object& T_world_grasp, double width_m,
                                double pre_grasp_backoff_m, const std::string& orientation,
                                const py::object& start_orientation, bool carry_offset, bool start_open) {
  const std::vector<world_step> steps = path_arg(path);
  std::optional<grasp_candidate> grasp;
  if (!T_world_grasp.is_none()) {
    if (!(std::isfinite(width_m) && width_m >= 0.0))
      throw py::value_error("width_m must be finite and >= 0 (metres), got " + std::to_string(width_m));
    grasp_candidate g;
    g.T_world_grasp.matrix() = matrix4_arg(T_world_grasp, "T_world_grasp");
    g.width_m = width_m;
    grasp = g;
  }
  trajectory_settings s;
  s.pre_grasp_backoff_m = pre_grasp_backoff_m;
  if (orientation == "hold")
    s.orientation = orientation_mode::hold;
  else if (orientation == "interpolate")
    s.orientation = orientation_mode::interpolate;
  else
    throw py::value_error("orientation must be 'hold' or 'interpolate', got '" + orientation + "'");
  const Eigen::Vector4d q = numbers_arg<4>(start_orientation, "start_orientation");
  s.start_orientation = Eigen::Quaterniond(q(0), q(1), q(2), q(3));
  s.carry_offset = carry_offset;
  s.start_open = start_open;
  result<trajectory> t = make_error(trajectory_errc::empty_path, "unreachable");
  {
    py::gil_scoped_release nogil;
    t = assemble_trajectory(steps, grasp, s);
  }
  return waypoints_out(unwrap(std::move(t)).waypoints);
}

// ---------------------------------------------------------------------------------------
// Demonstrations
// ---------------------------------------------------------------------------------------

py::dict demonstration_out(const demonstration& d) {
  py::dict out;
  out["id"] = d.id;
  out["instruction"] = d.instruction;
  out["camera"] = d.cam;
  py::list objects;
  for (const scene_object& o : d.objects) {
    py::dict od;
    od["label"] = o.label;
    od["role"] = std::string(to_string(o.role));
    od["points_px"] = rows_out(o.points_px);
    od["points_world"] = rows_out(o.points_world);
    objects.append(od);
  }
  out["objects"] = objects;
  out["waypoints"] = waypoints_out(d.waypoints);
  out["outcome"] = std::string(to_string(d.outcome));
  out["outcome_reason"] = d.outcome_reason;
  out["seed"] = d.seed ? py::object(py::int_(*d.seed)) : py::object(py::none());
  return out;
}

/// @brief A demonstration from a dict of `demonstration_out`'s shape: `instruction` and
/// `camera` are required, the rest default as in the C++ struct.
demonstration demonstration_arg(const py::handle& o) {
  const py::dict d = strict_dict(o, "demonstration",
                                 {"id", "instruction", "camera", "objects", "waypoints", "outcome", "outcome_reason", "seed"});
  demonstration out;
  out.instruction = py::cast<std::string>(required(d, "instruction", "a demonstration"));
  const py::object cam = required(d, "camera", "a demonstration");
  if (!py::isinstance<camera>(cam)) throw py::type_error("demonstration['camera'] must be a gvla.Camera, got " + type_name(cam));
  out.cam = py::cast<camera>(cam);
  if (d.contains("id")) out.id = py::cast<std::string>(d["id"]);
  if (d.contains("outcome")) out.outcome = named_arg(py::cast<std::string>(d["outcome"]), "demonstration['outcome']",
                                                   {episode_outcome::success, episode_outcome::failure, episode_outcome::unknown});
  if (d.contains("outcome_reason")) out.outcome_reason = py::cast<std::string>(d["outcome_reason"]);
  if (d.contains("seed") && !d["seed"].is_none()) {
    out.seed = int_value<std::uint64_t>(d["seed"], "demonstration['seed']");
  }
  if (d.contains("objects"))
    each_dict(d["objects"], "demonstration['objects']", {"label", "role", "points_px", "points_world"},
              [&out](const py::dict& od, const std::string& what, std::size_t) {
      scene_object so;
      so.label = py::cast<std::string>(required(od, "label", what.c_str()));
      if (od.contains("role")) so.role = role_arg(py::cast<std::string>(od["role"]));
      if (od.contains("points_px")) so.points_px = rows_arg<Eigen::Vector2d>(od["points_px"], "points_px", "(K, 2)");
      if (od.contains("points_world"))
        so.points_world = rows_arg<Eigen::Vector3d>(od["points_world"], "points_world", "(K, 3)");
      out.objects.push_back(std::move(so));
    });
  if (d.contains("waypoints")) out.waypoints = waypoints_arg(d["waypoints"]);
  return out;
}

template <class T>
T released(const std::function<result<T>()>& f) {
  result<T> r = make_error(core_errc::io_error, "unreachable");
  {
    py::gil_scoped_release nogil;
    r = f();
  }
  return unwrap(std::move(r));
}

/// @brief `dataset_writer` as Python holds it.
struct py_dataset_writer {
  std::unique_ptr<dataset_writer> w;
};

// ---------------------------------------------------------------------------------------
// Tapes
// ---------------------------------------------------------------------------------------

/// @brief A tape as Python holds it (shared by the backends made from it).
struct py_tape {
  std::shared_ptr<tape> t;
  std::string path;
  bool recording{false};
};

std::shared_ptr<tape> load_tape(const fs::path& path) {
  result<std::shared_ptr<tape>> t = make_error(core_errc::io_error, "unreachable");
  {
    py::gil_scoped_release nogil;
    t = tape::load(path.string());
  }
  return unwrap(std::move(t));
}

/// @brief A backend's tape argument: a `gvla.Tape`, or the path of a tape to load.
std::shared_ptr<tape> tape_arg(const py::object& o) {
  if (py::isinstance<py_tape>(o)) return py::cast<const py_tape&>(o).t;
  return load_tape(py::cast<fs::path>(o));
}

/// @brief Every record of a tape as dicts (the JSON of a line, parsed by Python's json).
py::list read_tape_py(const fs::path& path) {
  (void)load_tape(path);  // the checks and errors of tape::load (a torn last line is skipped)
  std::vector<std::pair<std::size_t, nlohmann::json>> lines;
  {
    py::gil_scoped_release nogil;
    std::ifstream in(path, std::ios::binary);
    std::string line;
    std::size_t n = 0;
    while (std::getline(in, line)) {
      ++n;
      if (line.empty()) continue;
      auto j = text::read_json(line, {}, "tape line");
      if (j && j->is_object()) lines.emplace_back(n, std::move(*j));  // else: the torn last line tape::load skipped
    }
  }
  py::list out;
  for (auto& [n, j] : lines) {
    py::dict d = py::reinterpret_borrow<py::dict>(json_out(j));
    d["line"] = n;
    out.append(d);
  }
  return out;
}

/// @brief The LLM protocol's options (`options_arg`); a replayed request is keyed by its
/// constraint's text too, so a constraint must come with it.
completion_options replay_options_arg(const py::object& o) {
  completion_options opt = options_arg(o);
  if (opt.constraint.type != output_constraint::kind::none && opt.constraint.text.empty())
    throw py::value_error("a constrained request is keyed by its grammar or schema: pass options['constraint_text']");
  return opt;
}

py::list segments_out(std::vector<object_mask>&& segs) {
  py::list out;
  for (object_mask& s : segs) {
    for (std::uint8_t& v : s.mask.storage()) v = v != 0 ? 255 : 0;
    py::dict d;
    d["label"] = s.label;
    d["mask"] = image2d_out(std::move(s.mask));
    d["role"] = std::string(to_string(s.role));
    d["score"] = s.score;
    out.append(d);
  }
  return out;
}

/// @brief The proposer's query from the dict `run_pipeline` passes to `propose`; `keep`
/// owns the object points the query's spans view.
/// @brief What a grasp_query built from a Python dict points into.
struct query_storage {
  std::vector<Eigen::Vector3d> points;
  std::string label;
  std::vector<std::uint32_t> pixels;
};

/// @brief run_pipeline's query dict (see its docstring) as a grasp_query; `target_mask` and
/// `depth_m` are read in place (the dict must outlive the call), the rest is kept in `keep`.
grasp_query query_arg(const py::object& o, query_storage& keep) {
  const py::dict d = strict_dict(o, "query",
                                 {"object_cloud_world", "scene_cloud_world", "object_points_world", "object_centre_world",
                                  "camera", "target_label", "target_mask", "target_pixels", "depth_m"});
  grasp_query q;
  q.object_cloud_world = points_arg(required(d, "object_cloud_world", "query"), "object_cloud_world");
  q.scene_cloud_world = points_arg(required(d, "scene_cloud_world", "query"), "scene_cloud_world");
  keep.points = rows_arg<Eigen::Vector3d>(required(d, "object_points_world", "query"), "object_points_world", "(K, 3)");
  q.object_points_world = keep.points;
  q.object_centre_world = numbers_arg<3>(required(d, "object_centre_world", "query"), "object_centre_world");
  const py::object cam = required(d, "camera", "query");
  if (!py::isinstance<camera>(cam)) throw py::type_error("query['camera'] must be a gvla.Camera, got " + type_name(cam));
  q.cam = py::cast<camera>(cam);
  if (d.contains("target_label")) {
    keep.label = py::cast<std::string>(d["target_label"]);
    q.target_label = keep.label;
  }
  if (d.contains("target_pixels") && !d["target_pixels"].is_none()) {
    const py::array a = as_array(d["target_pixels"], "target_pixels");
    const auto* p = c_contiguous<std::uint32_t>(a, "target_pixels", {-1}, "uint32", "(N,)");
    keep.pixels.assign(p, p + a.shape(0));
    q.target_pixels = keep.pixels;
  }
  if (d.contains("target_mask") && !d["target_mask"].is_none())
    q.target_mask = image_arg<std::uint8_t>(as_array(d["target_mask"], "target_mask"), "target_mask");
  if (d.contains("depth_m") && !d["depth_m"].is_none())
    q.depth = unwrap(depth_view<float>::create(image_arg<float>(as_array(d["depth_m"], "depth_m"), "depth_m"), 1.0f));
  return q;
}

/// @brief A backend over a tape: `B` replays (or records around gvla's built-in backend).
template <class B>
struct py_backend {
  B b;
};

/// @brief A replaying backend over a tape (a `gvla.Tape` or a path), or a recorder around
/// gvla's built-in backend over a recording `gvla.Tape`.
template <class B>
py_backend<B> make_backend(const py::object& t) {
  if constexpr (std::is_constructible_v<B, std::shared_ptr<tape>>) {
    return py_backend<B>{B(tape_arg(t))};
  } else {
    if (!py::isinstance<py_tape>(t) || !py::cast<const py_tape&>(t).recording)
      throw py::type_error("a recorder needs a recording gvla.Tape (gvla.Tape.record(path) or gvla.Tape.in_memory()), got " +
                           type_name(t));
    return py_backend<B>{B(decltype(B::inner){}, py::cast<const py_tape&>(t).t)};
  }
}

template <class B, class F>
auto call_released(const B& b, F&& f) {
  decltype(f(b)) r = make_error(core_errc::io_error, "unreachable");
  {
    py::gil_scoped_release nogil;
    r = f(b);
  }
  return unwrap(std::move(r));
}

using recording_llm_t = recording_llm<template_llm>;
using recording_segmenter_t = recording_segmenter<color_segmenter>;
using recording_proposer_t = recording_proposer<antipodal_proposer>;

/// @brief The shared `complete`, `segment` and `propose` of the replaying and recording classes.
template <class B>
void bind_llm(py::module_& m, const char* name, const char* doc) {
  py::class_<py_backend<B>>(m, name, doc)
      .def(py::init(&make_backend<B>), py::arg("tape"))
      .def(
          "complete",
          [](const py_backend<B>& self, const py::object& messages, const py::object& options) {
            const std::vector<chat_message> msgs = messages_arg(messages);
            const completion_options opt = replay_options_arg(options);
            return completion_out(call_released(self.b, [&](const B& b) { return b.complete(msgs, opt); }));
          },
          py::arg("messages"), py::arg("options") = py::none(),
          "The completion for (messages, options), as run_pipeline asks it: dict(text, reasoning, finish, "
          "prompt_tokens, completion_tokens).");
}

template <class B>
void bind_segmenter(py::module_& m, const char* name, const char* doc) {
  py::class_<py_backend<B>>(m, name, doc)
      .def(py::init(&make_backend<B>), py::arg("tape"))
      .def(
          "segment",
          [](const py_backend<B>& self, const py::object& rgb, const std::string& query) {
            const image_view<rgb8> v = rgb_arg(rgb);
            return segments_out(call_released(self.b, [&](const B& b) { return b.segment(v, query); }));
          },
          py::arg("rgb"), py::arg("query"),
          "The segments of (rgb (H, W, 3) uint8, query): a list of dict(label, mask (H, W) uint8 0/255, role, score).");
}

template <class B>
void bind_proposer(py::module_& m, const char* name, const char* doc) {
  py::class_<py_backend<B>>(m, name, doc)
      .def(py::init(&make_backend<B>), py::arg("tape"))
      .def(
          "propose",
          [](const py_backend<B>& self, const py::object& query) {
            query_storage keep;
            const grasp_query q = query_arg(query, keep);
            return candidates_out(call_released(self.b, [&](const B& b) { return b.propose(q); }));
          },
          py::arg("query"),
          "The candidates for run_pipeline's query dict: (poses (N, 4, 4) float64 canonical world, widths (N,), "
          "scores (N,)).");
}

}  // namespace

void bind_io(py::module_& m) {
  using namespace pybind11::literals;

  // ----- Frames and files ----------------------------------------------------------------
#if defined(GVLA_PYTHON_WITH_IO)
  m.def("load_frame", &load_frame_py, "camera_json"_a, py::kw_only(), "depth"_a = py::none(), "rgb"_a = py::none(),
        "labels"_a = py::none(), "occlusion_margin_m"_a = py::none(),
        "Loads the RGB-D frame a camera JSON describes (io/frame.hpp: depth_npy / depth_bin / depth_png / depth, "
        "color, seg keys; depth, rgb, labels replace them), the colour registered onto the depth grid. Returns "
        "dict(camera, depth_scale, has_T_world_camera, depth (H, W) float32 metres, rgb (H, W, 3) uint8, rgb_valid "
        "(H, W) uint8, labels (H, W) uint8 or None, registration, colour_intrinsics, T_colour_depth, colour_unseen, "
        "notes, files). occlusion_margin_m: align_options' (None: its default, 0.01 m).");
#endif
  m.def(
      "read_camera_json",
      [](const fs::path& path) {
        result<io::camera_file> c = make_error(core_errc::io_error, "unreachable");
        {
          py::gil_scoped_release nogil;
          c = io::read_camera_json(path);
        }
        return camera_file_out(unwrap(std::move(c)));
      },
      "path"_a,
      "Reads a camera JSON (io/camera_json.hpp): dict(camera gvla.Camera, depth_scale float or None, "
      "has_T_world_camera bool).");
  m.def("read_depth", &read_depth_py, "path"_a, py::kw_only(), "depth_scale"_a = py::none(), "width"_a = py::none(),
        "height"_a = py::none(),
        "Reads a depth file as (H, W) float32 metres: .npy ('<f4' metres, or '<u2' units with depth_scale), .png "
        "(16-bit units, with depth_scale), .bin / .raw (float32 metres, with width and height).");
  m.def("read_graspnet_file", &read_graspnet_py, "path"_a,
        "Reads GraspNet rows (io/grasp_files.hpp: .npy by the extension, else CSV) as an (N, 17) float64 array, "
        "for gvla.candidates_from_graspnet.");
  m.def("read_ply", &read_ply_py, "path"_a,
        "Reads a PLY point cloud (ASCII or binary little-endian): (points (N, 3) float32, rgb (N, 3) uint8 or None).");
  m.def("write_ply", &write_ply_py, "path"_a, "points"_a, "rgb"_a = py::none(), py::kw_only(), "binary"_a = true,
        "Writes points (N, 3) float32 (and rgb (N, 3) uint8) as PLY, binary little-endian or ASCII.");
  m.def("read_candidates_json", &read_candidates_py, "path"_a,
        "Reads a candidates JSON (io/grasp_files.hpp; poses as written, in the file's convention and frame): "
        "dict(poses (N, 4, 4) float64, widths, scores, depths (N,), convention str or None, frame 'camera' | "
        "'world' or None).");

  // ----- Trajectory ----------------------------------------------------------------------
  const trajectory_settings ts{};
  m.def("assemble_trajectory", &assemble_trajectory_py, "path"_a, "T_world_grasp"_a, "width_m"_a = 0.0, py::kw_only(),
        "pre_grasp_backoff_m"_a = ts.pre_grasp_backoff_m, "orientation"_a = "hold",
        "start_orientation"_a = py::make_tuple(ts.start_orientation.w(), ts.start_orientation.x(),
                                               ts.start_orientation.y(), ts.start_orientation.z()),
        "carry_offset"_a = ts.carry_offset, "start_open"_a = ts.start_open,
        "Assembles a world path (dicts as the report's 'path') and the grasp (T_world_grasp (4, 4) float64 "
        "canonical, or None for a path without Grasp) into waypoints (dicts as the report's 'trajectory').");
  m.def(
      "validate_trajectory",
      [](const py::object& waypoints, bool start_open) {
        trajectory t;
        t.waypoints = waypoints_arg(waypoints);
        unwrap(validate_trajectory(t, start_open));
      },
      "waypoints"_a, "start_open"_a = true,
      "Checks waypoints: finite positions, unit quaternions, gripper changes only at close / open waypoints "
      "(gvla.TrajectoryError invalid_trajectory with the index).");
  m.def(
      "describe_trajectory",
      [](const py::object& waypoints) {
        trajectory t;
        t.waypoints = waypoints_arg(waypoints);
        return describe_trajectory(t);
      },
      "waypoints"_a, "The waypoints as text, one a line (what the judge reads).");

  // ----- Demonstrations ------------------------------------------------------------------
  m.def(
      "save_demonstration",
      [](const fs::path& path, const py::object& demo) {
        const demonstration d = demonstration_arg(demo);
        result<void> r;
        {
          py::gil_scoped_release nogil;
          r = save_demonstration(path, d);
        }
        unwrap(r);
      },
      "path"_a, "demonstration"_a, "Writes an episode document (pipeline/episode.hpp), fsynced.");
  m.def(
      "load_demonstration",
      [](const fs::path& path) {
        return demonstration_out(released<demonstration>([&] { return load_demonstration(path); }));
      },
      "path"_a, "Reads an episode document (strict) as a demonstration dict.");
  m.def(
      "load_dataset",
      [](const fs::path& dir) {
        py::list out;
        for (const demonstration& d : released<std::vector<demonstration>>([&] { return load_dataset(dir); }))
          out.append(demonstration_out(d));
        return out;
      },
      "dir"_a, "Reads every episode a dataset's index.json lists, in order.");
  py::class_<py_dataset_writer>(m, "DatasetWriter",
                                "A dataset directory of episodes with an index (pipeline/episode.hpp dataset_writer): "
                                "safe across threads and processes; every add is complete on return.")
      .def(py::init([](const fs::path& dir) {
             return py_dataset_writer{released<std::unique_ptr<dataset_writer>>([&] { return dataset_writer::open(dir); })};
           }),
           "dir"_a)
      .def(
          "add",
          [](py_dataset_writer& self, const py::object& demo) {
            demonstration d = demonstration_arg(demo);
            return released<std::string>([&] { return self.w->add(std::move(d)); });
          },
          "demonstration"_a, "Saves the episode under the next free episode_NNNNNN.json; returns the file name.")
      .def("__len__", [](const py_dataset_writer& self) { return self.w->size(); });

  // ----- Record / replay tapes -----------------------------------------------------------
  py::class_<py_tape>(m, "Tape", "A record/replay tape (backends/record_replay.hpp), shared by the backends made from it.")
      .def_static(
          "load", [](const fs::path& path) { return py_tape{load_tape(path), path.string(), false}; }, "path"_a,
          "A recorded tape for replay.")
      .def_static(
          "record",
          [](const fs::path& path) {
            result<std::shared_ptr<tape>> t = make_error(core_errc::io_error, "unreachable");
            {
              py::gil_scoped_release nogil;
              t = tape::record_to(path.string());
            }
            return py_tape{unwrap(std::move(t)), path.string(), true};
          },
          "path"_a, "A tape that records to path (created or truncated; a line a call, flushed).")
      .def_static(
          "in_memory", [] { return py_tape{tape::in_memory(), "", true}; }, "A tape in memory (record, then replay from it).")
      .def_readonly("path", &py_tape::path)
      .def("__len__", [](const py_tape& self) { return self.t->size(); });
  m.def("read_tape", &read_tape_py, "path"_a,
        "The records of a tape file as dicts (v, kind, key, request, response or error, line), after the checks of "
        "loading it for replay.");

  bind_llm<replaying_llm>(m, "ReplayingLLM", "Replays a tape's completions (a path or a gvla.Tape); for run_pipeline(llm=...).");
  bind_segmenter<replaying_segmenter>(m, "ReplayingSegmenter",
                                      "Replays a tape's segments (a path or a gvla.Tape); for run_pipeline(segmenter=...).");
  bind_proposer<replaying_proposer<>>(m, "ReplayingProposer",
                                      "Replays a tape's grasp candidates (canonical); for run_pipeline(proposer=...).");
  py::class_<py_backend<replaying_locator>>(m, "ReplayingLocator", "Replays a tape's locator (VLM) answers.")
      .def(py::init([](const py::object& t) { return py_backend<replaying_locator>{replaying_locator(tape_arg(t))}; }),
           "tape"_a)
      .def(
          "locate_objects",
          [](const py_backend<replaying_locator>& self, const py::object& rgb, const std::string& instruction) {
            const image_view<rgb8> v = rgb_arg(rgb);
            return location_out(
                call_released(self.b, [&](const replaying_locator& b) { return b.locate_objects(v, instruction); }));
          },
          "rgb"_a, "instruction"_a,
          "The answer for (rgb (H, W, 3) uint8, instruction): dict(objects [dict(label, role, points_n (K, 2), "
          "negatives_n (J, 2))], warnings, texts).");

  // Recorders around gvla's built-in backends (the ones run_pipeline uses for None).
  bind_llm<recording_llm_t>(m, "RecordingLLM", "gvla's template LLM, recording to a gvla.Tape.");
  bind_segmenter<recording_segmenter_t>(m, "RecordingSegmenter", "gvla's colour segmenter, recording to a gvla.Tape.");
  bind_proposer<recording_proposer_t>(m, "RecordingProposer", "gvla's antipodal proposer, recording to a gvla.Tape.");
}

}  // namespace gvla::python
