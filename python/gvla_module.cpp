// SPDX-License-Identifier: Apache-2.0
/// @file
/// @brief The `gvla` Python module: the geometry and grasp kernels on NumPy arrays (read in
/// place, never copied), and the text protocols (parsers with their warnings, prompts,
/// grammars).
///
/// **Arrays in.** Every array argument must already be a `numpy.ndarray` of the documented
/// dtype in native byte order (else `TypeError`, which is also what `None` or a list gives),
/// of the documented shape (else `ValueError`), aligned, and laid out with positive strides:
/// point arrays C-contiguous, images with contiguous rows (a row stride larger than a row,
/// as from `depth[:, :320]`, is fine; a negative or gapped stride, as from `depth[::-1]` or
/// `depth[:, ::2]`, is a `ValueError` that names `numpy.ascontiguousarray`). The images and
/// clouds are not cast or copied: the kernels read the caller's buffer, with the GIL released,
/// so the caller must not write to it from another thread during the call. A few small inputs
/// are read into C++ values and take float32 as well as float64 (a 3-vector, GraspNet rows,
/// float32 on disk), a widening that loses nothing; any other dtype is still a `TypeError`.
///
/// **Scalars in.** An integer argument takes any Python int (numpy integers too, not a bool or
/// a float: `TypeError`); outside its C++ range it is a `ValueError` naming the argument and
/// the range (`int_param`). Text takes a str (one with a lone surrogate, which has no UTF-8
/// form, is a `ValueError`) or UTF-8 bytes; a value of the wrong type inside a dict argument is
/// a `TypeError` naming the field.
///
/// **Arrays out.** New arrays that own their memory (the C++ result is moved into them).
///
/// **Errors.** A gvla `error` raises `gvla.Error` or the subclass of its category
/// (`gvla.CoreError` for "gvla.core", `gvla.ParseError` for "gvla.parse", ...) with the
/// attributes `category`, `code` (the enum value), `code_name`, `message`, `offset` and
/// `index` (None when unset).

#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/fixed_locator.hpp"
#include "gvla/backends/region_predictor.hpp"
#include "gvla/backends/template_llm.hpp"
#include "gvla/core/camera.hpp"
#include "gvla/core/cloud.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/geometry/backproject.hpp"
#include "gvla/geometry/crop.hpp"
#include "gvla/geometry/fps.hpp"
#include "gvla/geometry/kdtree.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/geometry/pixel_lookup.hpp"
#include "gvla/grasp/collision_filter.hpp"
#include "gvla/grasp/conventions.hpp"
#include "gvla/grasp/grasp.hpp"
#include "gvla/grasp/grasp_stage.hpp"
#include "gvla/grasp/selection.hpp"
#include "gvla/knowledge/extract.hpp"
#include "gvla/knowledge/judge.hpp"
#include "gvla/perception/asm_grammar.hpp"
#include "gvla/perception/asm_parser.hpp"
#include "gvla/perception/asm_prompt.hpp"
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/planning/grammar.hpp"
#include "gvla/planning/path_parser.hpp"
#include "gvla/planning/prompt.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include "module_util.hpp"

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cctype>
#include <cmath>
#include <cstring>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace py = pybind11;

namespace gvla::python {

/// @brief The enumerator names of every error enum the module includes (a renamed or removed
/// enumerator fails to compile; tests/test_errors.py checks that none is missing).
struct error_tables {
  std::map<std::pair<std::string, int>, std::string> names;                   ///< (category, value) -> enumerator
  std::map<std::string, const std::error_category*, std::less<>> categories;  ///< category name -> category
};

inline const error_tables& errors_known() {
  static const error_tables tables = [] {
    error_tables t;
    const auto add = [&t](auto e, const char* name) {
      const std::error_code code = make_error_code(e);
      t.names[{code.category().name(), static_cast<int>(e)}] = name;
      t.categories.emplace(code.category().name(), &code.category());
    };
    add(core_errc::invalid_argument, "invalid_argument");
    add(core_errc::shape_mismatch, "shape_mismatch");
    add(core_errc::empty_input, "empty_input");
    add(core_errc::no_valid_depth, "no_valid_depth");
    add(core_errc::too_few_points, "too_few_points");
    add(core_errc::out_of_range, "out_of_range");
    add(core_errc::buffer_too_small, "buffer_too_small");
    add(core_errc::too_large, "too_large");
    add(core_errc::io_error, "io_error");
    add(core_errc::bad_format, "bad_format");
    add(core_errc::invalid_settings, "invalid_settings");
    add(parse_errc::no_answer_block, "no_answer_block");
    add(parse_errc::unclosed_block, "unclosed_block");
    add(parse_errc::empty_answer, "empty_answer");
    add(parse_errc::bad_tuple, "bad_tuple");
    add(parse_errc::bad_number, "bad_number");
    add(parse_errc::unknown_action, "unknown_action");
    add(parse_errc::missing_label, "missing_label");
    add(parse_errc::value_out_of_range, "value_out_of_range");
    add(parse_errc::unexpected_character, "unexpected_character");
    add(parse_errc::unexpected_end, "unexpected_end");
    add(parse_errc::too_large, "too_large");
    add(parse_errc::too_deep, "too_deep");
    add(parse_errc::too_many_items, "too_many_items");
    add(parse_errc::missing_field, "missing_field");
    add(parse_errc::bad_value, "bad_value");
    add(planning_errc::too_few_object_points, "too_few_object_points");
    add(planning_errc::non_finite_input, "non_finite_input");
    add(planning_errc::empty_task, "empty_task");
    add(planning_errc::no_points, "no_points");
    add(planning_errc::too_many_points, "too_many_points");
    add(planning_errc::non_finite_point, "non_finite_point");
    add(planning_errc::outside_workspace, "outside_workspace");
    add(planning_errc::gripper_already_closed, "gripper_already_closed");
    add(planning_errc::gripper_already_open, "gripper_already_open");
    add(planning_errc::action_before_point, "action_before_point");
    add(planning_errc::step_too_long, "step_too_long");
    add(planning_errc::obstacle_too_close, "obstacle_too_close");
    add(planning_errc::truncated_answer, "truncated_answer");
    add(planning_errc::invalid_answer, "invalid_answer");
    add(planning_errc::invalid_path, "invalid_path");
    add(planning_errc::segment_hits_obstacle, "segment_hits_obstacle");
    add(planning_errc::obstacle_check_failed, "obstacle_check_failed");
    add(planning_errc::invalid_settings, "invalid_settings");
    add(planning_errc::no_objects, "no_objects");
    add(perception_errc::no_segments, "no_segments");
    add(perception_errc::empty_mask, "empty_mask");
    add(perception_errc::unknown_placeholder, "unknown_placeholder");
    add(perception_errc::missing_placeholder, "missing_placeholder");
    add(perception_errc::bad_template, "bad_template");
    add(perception_errc::empty_query, "empty_query");
    add(perception_errc::too_few_points, "too_few_points");
    add(perception_errc::bad_feedback, "bad_feedback");
    add(perception_errc::no_points, "no_points");
    add(perception_errc::no_target, "no_target");
    add(perception_errc::invalid_settings, "invalid_settings");
    add(grasp_errc::non_finite_pose, "non_finite_pose");
    add(grasp_errc::not_orthonormal, "not_orthonormal");
    add(grasp_errc::negative_width, "negative_width");
    add(grasp_errc::width_too_large, "width_too_large");
    add(grasp_errc::non_finite_score, "non_finite_score");
    add(grasp_errc::invalid_gripper, "invalid_gripper");
    add(grasp_errc::invalid_settings, "invalid_settings");
    add(grasp_errc::bad_row, "bad_row");
    add(grasp_errc::empty_scene, "empty_scene");
    add(grasp_errc::empty_object, "empty_object");
    add(grasp_errc::no_candidates, "no_candidates");
    add(grasp_errc::no_feasible_grasp, "no_feasible_grasp");
    add(grasp_errc::size_mismatch, "size_mismatch");
    add(grasp_errc::convention_mismatch, "convention_mismatch");
    add(knowledge_errc::dimension_mismatch, "dimension_mismatch");
    add(knowledge_errc::bad_embedding, "bad_embedding");
    add(knowledge_errc::bad_item, "bad_item");
    add(knowledge_errc::duplicate_id, "duplicate_id");
    add(knowledge_errc::corrupt_line, "corrupt_line");
    add(knowledge_errc::torn_line, "torn_line");
    add(knowledge_errc::unsupported_version, "unsupported_version");
    add(knowledge_errc::io_error, "io_error");
    add(knowledge_errc::too_large, "too_large");
    add(knowledge_errc::judge_unparseable, "judge_unparseable");
    add(knowledge_errc::extraction_unparseable, "extraction_unparseable");
    add(knowledge_errc::invalid_settings, "invalid_settings");
    add(backend_errc::unavailable, "unavailable");
    add(backend_errc::timeout, "timeout");
    add(backend_errc::rate_limited, "rate_limited");
    add(backend_errc::server_error, "server_error");
    add(backend_errc::bad_request, "bad_request");
    add(backend_errc::unauthorized, "unauthorized");
    add(backend_errc::bad_response, "bad_response");
    add(backend_errc::refused, "refused");
    add(backend_errc::not_recorded, "not_recorded");
    add(backend_errc::internal, "internal");
    add(backend_errc::invalid_settings, "invalid_settings");
    add(pipeline_errc::no_target, "no_target");
    add(pipeline_errc::invalid_settings, "invalid_settings");
    add(pipeline_errc::not_run, "not_run");
    add(pipeline_errc::plan_grasp_mismatch, "plan_grasp_mismatch");
    add(trajectory_errc::empty_path, "empty_path");
    add(trajectory_errc::bad_path, "bad_path");
    add(trajectory_errc::bad_grasp, "bad_grasp");
    add(trajectory_errc::invalid_settings, "invalid_settings");
    add(trajectory_errc::invalid_trajectory, "invalid_trajectory");
    return t;
  }();
  return tables;
}

inline const std::map<std::pair<std::string, int>, std::string>& code_names() { return errors_known().names; }

const std::error_category* category_named(std::string_view name) {
  const auto& c = errors_known().categories;
  const auto it = c.find(name);
  return it == c.end() ? nullptr : it->second;
}

/// @brief The enumerator's name, or for a category the module does not include its
/// description in snake case ("i/o error" -> "io_error").
std::string code_name(const std::error_code& code) {
  if (auto it = code_names().find({code.category().name(), code.value()}); it != code_names().end()) return it->second;
  std::string out;
  for (const char c : code.message()) {
    if (c == '/' || c == '\'') continue;
    if (std::isalnum(static_cast<unsigned char>(c)))
      out.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
    else if (!out.empty() && out.back() != '_')
      out.push_back('_');
  }
  while (!out.empty() && out.back() == '_') out.pop_back();
  return out;
}

inline cloud_frame frame_arg(const std::string& s) {
  if (s == "camera") return cloud_frame::camera;
  if (s == "world") return cloud_frame::world;
  throw py::value_error("frame must be 'camera' or 'world', got '" + s + "'");
}

py::object backproject_py(const py::object& depth, const camera& cam, std::optional<double> depth_scale,
                          const py::object& mask, const py::object& labels, const py::object& label,
                          const std::string& frame, bool organized, double min_depth, double max_depth,
                          int_param<int, "stride"> stride,
                          const std::optional<std::tuple<int_param<int, "roi.x">, int_param<int, "roi.y">,
                                                         int_param<int, "roi.width">, int_param<int, "roi.height">>>& roi,
                          bool return_pixels) {
  backproject_options opt;
  opt.min_depth = finite_float(min_depth, "min_depth", true);
  opt.max_depth = finite_float(max_depth, "max_depth", true);
  opt.stride = stride;
  if (roi) opt.roi = pixel_roi{std::get<0>(*roi), std::get<1>(*roi), std::get<2>(*roi), std::get<3>(*roi)};
  opt.frame = frame_arg(frame);
  const mask_arg m = make_mask(mask, labels, label);
  if (organized && m.any()) throw py::value_error("organized=True takes no mask or labels");
  if (organized && return_pixels) throw py::value_error("organized=True has no pixel indices (the layout is the index)");
  return with_depth(depth, depth_scale, [&](const auto& dv) -> py::object {
    if (organized) {
      image<Eigen::Vector3f> img;
      {
        py::gil_scoped_release nogil;
        img = unwrap(backproject_organized(dv, cam, opt));
      }
      const auto h = static_cast<py::ssize_t>(img.height()), w = static_cast<py::ssize_t>(img.width());
      const float* d = img.empty() ? nullptr : img.data()->data();
      return owned<float>(std::move(img.storage()), d, {h, w, 3});
    }
    point_cloud pc;
    {
      py::gil_scoped_release nogil;
      if (m.any())
        pc = with_mask(m, [&](const auto& mk) { return unwrap(backproject(dv, mk, cam, opt)); });
      else
        pc = unwrap(backproject(dv, cam, opt));
    }
    py::object pts = points_out(std::move(pc.xyz));
    if (!return_pixels) return pts;
    return py::make_tuple(pts, vector_out(std::move(pc.pixel_index)));
  });
}

// ---------------------------------------------------------------------------------------
// Kd-tree
// ---------------------------------------------------------------------------------------

/// @brief A kd-tree over its own copy of the points (so later writes to the caller's array
/// cannot reach it).
class py_kdtree {
 public:
  py_kdtree(std::vector<Eigen::Vector3f> pts, std::size_t leaf_size)
      : pts_(std::move(pts)), tree_(pts_, leaf_size) {}
  [[nodiscard]] const kdtree<std::vector<Eigen::Vector3f>>& tree() const noexcept { return tree_; }
  [[nodiscard]] std::size_t points() const noexcept { return pts_.size(); }

 private:
  std::vector<Eigen::Vector3f> pts_;
  kdtree<std::vector<Eigen::Vector3f>> tree_;
};

inline std::unique_ptr<py_kdtree> make_kdtree(const py::object& points, size_param<"leaf_size", 1> leaf_size) {
  const auto span = points_arg(points, "points");
  if (span.size() >= std::size_t{0xFFFFFFFEu}) throw py::value_error("more than 2^32 - 2 points");
  std::vector<Eigen::Vector3f> copy(span.begin(), span.end());
  py::gil_scoped_release nogil;
  return std::make_unique<py_kdtree>(std::move(copy), leaf_size);
}

inline Eigen::Vector3f query_arg(const py::handle& o) {
  const Eigen::Vector3d q = vector3_arg(o, "query");
  return q.cast<float>();
}

// ---------------------------------------------------------------------------------------
// Grasps
// ---------------------------------------------------------------------------------------

struct py_candidates {
  std::vector<grasp_candidate> items;
};

inline py_candidates candidates_from_graspnet(const py::object& rows, const py::object& T, double reorthonormalise_max) {
  const py::array a = as_array(rows, "rows");
  Eigen::Isometry3d T_world_frame = Eigen::Isometry3d::Identity();
  if (!T.is_none()) T_world_frame = unwrap(make_isometry(matrix4_arg(T, "T_world_frame")));
  if (!(reorthonormalise_max >= 0.0 && reorthonormalise_max <= 0.1))
    throw py::value_error("reorthonormalise_max must be in [0, 0.1], got " + std::to_string(reorthonormalise_max));
  // The rows as float64, each rotation (columns 4..12, row-major) within reorthonormalise_max
  // of one projected onto it, as the grasp stage and `gvla filter-grasps` do.
  std::vector<double> v;
  if (has_dtype<float>(a)) {
    const float* p = c_contiguous<float>(a, "rows", {-1, 17}, "float64 or float32", "(N, 17)");
    v.assign(p, p + a.size());
  } else {
    const double* p = c_contiguous<double>(a, "rows", {-1, 17}, "float64 or float32", "(N, 17)");
    v.assign(p, p + a.size());
  }
  for (std::size_t r = 0; r + graspnet_row_size <= v.size(); r += graspnet_row_size) {
    Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(v.data() + r + 4);
    if (const auto Rn = nearest_rotation_within(R, reorthonormalise_max)) R = *Rn;
  }
  py_candidates out;
  out.items = unwrap(from_graspnet_array(std::span<const double>(v)));
  for (grasp_candidate& c : out.items) c.T_world_grasp = T_world_frame * c.T_world_grasp;
  return out;
}

/// @brief (N, 4, 4) poses, widths and scores as raw candidates (no conversion yet).
inline std::vector<grasp_candidate> raw_poses(const py::handle& poses, const py::handle& widths, const py::handle& scores) {
  const py::array pa = as_array(poses, "poses");
  const double* p = c_contiguous<double>(pa, "poses", {-1, 4, 4}, "float64", "(N, 4, 4)");
  const auto n = pa.shape(0);
  const py::array wa = as_array(widths, "widths");
  const double* w = c_contiguous<double>(wa, "widths", {n}, "float64", "(N,) with N = len(poses)");
  const double* s = nullptr;
  if (!scores.is_none()) {
    const py::array sa = as_array(scores, "scores");
    s = c_contiguous<double>(sa, "scores", {n}, "float64", "(N,) with N = len(poses)");
  }
  std::vector<grasp_candidate> out(static_cast<std::size_t>(n));
  for (py::ssize_t i = 0; i < n; ++i) {
    grasp_candidate& c = out[static_cast<std::size_t>(i)];
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 4; ++k) c.T_world_grasp.matrix()(r, k) = p[i * 16 + r * 4 + k];
    c.width_m = w[i];
    c.score = s ? s[i] : 0.0;
  }
  return out;
}

inline py_candidates candidates_from_poses(const py::object& poses, const py::object& widths, const py::object& scores,
                                           const std::string& convention, double tcp_offset_m) {
  if (convention != "contact_graspnet" && convention != "canonical")
    throw py::value_error("convention must be 'contact_graspnet' or 'canonical', got '" + convention + "'");
  const grasp_convention from = convention == "contact_graspnet" ? grasp_convention::contact_graspnet : grasp_convention::canonical;
  py_candidates out;
  out.items = raw_poses(poses, widths, scores);
  for (std::size_t i = 0; i < out.items.size(); ++i) {
    result<grasp_candidate> c = to_canonical(out.items[i], from, tcp_offset_m);
    if (!c) {
      error e = c.error();
      e.index = i;
      throw raised_error{std::move(e)};
    }
    out.items[i] = *c;
  }
  return out;
}

inline invalid_candidate_policy policy_arg(const std::string& s) {
  if (s == "fail") return invalid_candidate_policy::fail;
  if (s == "reject") return invalid_candidate_policy::reject;
  throw py::value_error("on_invalid must be 'fail' or 'reject', got '" + s + "'");
}


/// The gripper's fields by name, for the dicts in and out.
inline constexpr std::pair<const char*, double parallel_jaw_gripper::*> gripper_fields[] = {
    {"max_opening_m", &parallel_jaw_gripper::max_opening_m},
    {"finger_width_m", &parallel_jaw_gripper::finger_width_m},
    {"finger_length_m", &parallel_jaw_gripper::finger_length_m},
    {"finger_height_m", &parallel_jaw_gripper::finger_height_m},
    {"palm_thickness_m", &parallel_jaw_gripper::palm_thickness_m},
    {"palm_height_m", &parallel_jaw_gripper::palm_height_m},
    {"corridor_length_m", &parallel_jaw_gripper::corridor_length_m},
    {"corridor_height_m", &parallel_jaw_gripper::corridor_height_m},
    {"tcp_from_hand_base_m", &parallel_jaw_gripper::tcp_from_hand_base_m}};

/// @brief A parallel-jaw gripper from a dict of its fields (metres; unset = the Panda's).
inline parallel_jaw_gripper gripper_arg(const py::object& o) {
  parallel_jaw_gripper g;
  if (o.is_none()) return g;
  if (!py::isinstance<py::dict>(o)) throw py::type_error("gripper must be a dict of parallel_jaw_gripper fields");
  static const auto names = [] {
    std::array<const char*, std::size(gripper_fields)> n{};
    for (std::size_t i = 0; i < n.size(); ++i) n[i] = gripper_fields[i].first;
    return n;
  }();
  for (const auto& [k, v] : strict_dict(o, "gripper", names))
    for (const auto& [name, member] : gripper_fields)
      if (py::str(k).cast<std::string>() == name) g.*member = number_value(v, "gripper['" + std::string(name) + "']");
  unwrap(g.validate());
  return g;
}

inline py::dict gripper_out(const parallel_jaw_gripper& g) {
  py::dict d;
  for (const auto& [name, member] : gripper_fields) d[name] = g.*member;
  return d;
}

inline py::dict counts_dict(const rejection_counts& c) {
  py::dict d;
  d["accepted"] = c.accepted;
  d["invalid"] = c.invalid;
  d["finger"] = c.finger;
  d["palm"] = c.palm;
  d["corridor"] = c.corridor;
  d["empty"] = c.empty;
  d["occluded"] = c.occluded;
  d["obstacle"] = c.obstacle;
  return d;
}

// ---------------------------------------------------------------------------------------
// Text
// ---------------------------------------------------------------------------------------

inline parse_limits limits_arg(std::size_t max_input_bytes, std::size_t max_items, std::size_t max_warnings) {
  parse_limits l;
  l.max_input_bytes = max_input_bytes;
  l.max_items = max_items;
  l.max_warnings = max_warnings;
  return l;
}

inline episode_summary episode_arg(std::string task, std::string scene_summary, std::string trajectory) {
  episode_summary ep;
  ep.task = std::move(task);
  ep.scene_summary = std::move(scene_summary);
  ep.trajectory = std::move(trajectory);
  return ep;
}

/// @brief A form's bound `value` that must be at least `least` (else a `ValueError` naming it).
inline void check_at_least(std::size_t value, std::size_t least, const char* name) {
  if (value < least)
    throw py::value_error(std::string(name) + " must be >= " + std::to_string(least) + ", got " + std::to_string(value));
}

/// @brief The path form (grammars, schemas and strict parsers): at least one point.
inline path_form path_form_arg(std::size_t max_points, std::size_t max_action_run, bool reasoning) {
  check_at_least(max_points, 1, "max_points");
  path_form f;
  f.max_points = max_points;
  f.max_action_run = max_action_run;
  f.reasoning = reasoning;
  return f;
}

/// @brief The object-answer form (grammars and schemas): 1 <= min_points <= max_points, at least one object.
inline asm_form asm_form_arg(std::size_t max_objects, std::size_t min_points, std::size_t max_points, bool reasoning) {
  check_at_least(max_objects, 1, "max_objects");
  check_at_least(min_points, 1, "min_points");
  if (min_points > max_points)
    throw py::value_error("min_points must be <= max_points, got min_points=" + std::to_string(min_points) +
                          " and max_points=" + std::to_string(max_points));
  asm_form f;
  f.max_objects = max_objects;
  f.min_points = min_points;
  f.max_points = max_points;
  f.reasoning = reasoning;
  return f;
}

inline asm_parse_options asm_options_arg(const std::string& coordinates, std::size_t min_points, bool strict,
                                         std::size_t max_input_bytes, std::size_t max_items) {
  asm_parse_options o;
  if (coordinates == "unit")
    o.coordinates = asm_coordinates::unit;
  else if (coordinates == "grid_1000")
    o.coordinates = asm_coordinates::grid_1000;
  else
    throw py::value_error("coordinates must be 'unit' or 'grid_1000', got '" + coordinates + "'");
  o.min_points = min_points;
  o.strict = strict;
  o.limits.max_input_bytes = max_input_bytes;
  o.limits.max_items = max_items;
  return o;
}

inline std::string action_name(gripper_action a) {
  const auto i = static_cast<std::size_t>(a);
  return i < vocabulary::action_names.size() ? std::string(vocabulary::action_names[i]) : std::string("?");
}


// ---------------------------------------------------------------------------------------
// The built-in synthetic scene
// ---------------------------------------------------------------------------------------

template <class T>
py::array_t<T> image_out(image<T>&& img) {
  const auto h = static_cast<py::ssize_t>(img.height()), w = static_cast<py::ssize_t>(img.width());
  const T* d = img.empty() ? nullptr : img.data();
  return owned<T>(std::move(img.storage()), d, {h, w});
}

inline py::dict scene_out(sim::scene&& s) {
  py::dict d;
  const auto h = static_cast<py::ssize_t>(s.rgb.height()), w = static_cast<py::ssize_t>(s.rgb.width());
  static_assert(sizeof(rgb8) == 3);
  const auto* rgb = reinterpret_cast<const std::uint8_t*>(s.rgb.data());
  d["rgb"] = owned<std::uint8_t>(std::move(s.rgb.storage()), rgb, {h, w, 3});
  d["depth"] = image_out(std::move(s.depth));
  d["depth_mm"] = image_out(std::move(s.depth_mm));
  d["labels"] = image_out(std::move(s.labels));
  d["camera"] = s.cam;
  py::list objects;
  for (std::size_t i = 0; i < s.config.objects.size(); ++i) {
    py::dict o;
    o["label"] = s.config.objects[i].label;
    o["label_id"] = i + 1;
    const Eigen::Vector3d c = s.object_centre(i);
    o["centre_world"] = py::make_tuple(c.x(), c.y(), c.z());
    o["T_world_object"] = matrix4_out(s.T_world_object(i).matrix());
    objects.append(o);
  }
  d["objects"] = objects;
  return d;
}

inline py::dict render_scene(const std::string& kind, int_param<int, "width"> width, int_param<int, "height"> height,
                             int_param<std::uint32_t, "seed"> seed) {
  if (width < 1 || width > 8192 || height < 1 || height > 8192)
    throw raised_error{error{make_error_code(core_errc::invalid_argument), "scene width and height must be in [1, 8192]"}};
  sim::scene_config c;
  if (kind == "tabletop")
    c = sim::scene_config::tabletop(width, height, seed);
  else if (kind == "benchmark")
    c = sim::scene_config::benchmark(width, height, seed);
  else
    throw py::value_error("kind must be 'tabletop' or 'benchmark', got '" + kind + "'");
  sim::scene s;
  {
    py::gil_scoped_release nogil;
    s = sim::render(c);
  }
  return scene_out(std::move(s));
}

// ---------------------------------------------------------------------------------------
// The pipeline with Python backends
// ---------------------------------------------------------------------------------------

/// @brief A copy of an RGB view as a new (H, W, 3) uint8 array (the view may be strided, and a
/// Python backend may keep what it is given).
inline py::array_t<std::uint8_t> rgb_out(image_view<rgb8> rgb) {
  py::array_t<std::uint8_t> img({static_cast<py::ssize_t>(rgb.height()), static_cast<py::ssize_t>(rgb.width()), py::ssize_t{3}});
  auto* dst = img.mutable_data();
  const auto row = static_cast<std::size_t>(rgb.width()) * 3;
  for (int y = 0; y < rgb.height(); ++y) std::memcpy(dst + static_cast<std::size_t>(y) * row, rgb.row(y), row);
  return img;
}

/// @brief A copy of a mask view as a new (H, W) uint8 array, 0 or 255 (gvla's masks are
/// "non-zero = set"; Python gets one value for set).
inline py::array_t<std::uint8_t> mask_out(image_view<std::uint8_t> m) {
  py::array_t<std::uint8_t> a({static_cast<py::ssize_t>(m.height()), static_cast<py::ssize_t>(m.width())});
  auto* dst = a.mutable_data();
  for (int y = 0; y < m.height(); ++y) {
    const std::uint8_t* src = m.row(y);
    for (int x = 0; x < m.width(); ++x) *dst++ = src[x] != 0 ? 255 : 0;
  }
  return a;
}

/// @brief A bool or uint8 (H, W) mask from Python as gvla's 0 / 255 mask.
inline image<std::uint8_t> mask_in(const py::handle& o, const char* name) {
  const py::array a = as_array(o, name);
  if (!(a.dtype().kind() == 'b' || has_dtype<std::uint8_t>(a)) || a.dtype().itemsize() != 1) bad_dtype(a, name, "bool or uint8");
  const image_view<std::uint8_t> v = image_arg<std::uint8_t>(a, name);
  image<std::uint8_t> m(v.width(), v.height());
  for (int y = 0; y < v.height(); ++y)
    for (int x = 0; x < v.width(); ++x) m(x, y) = v(x, y) != 0 ? 255 : 0;
  return m;
}

/// @brief Clicks as a Python list of (u, v, positive) tuples, pixels of the full image.
inline py::list clicks_out(std::span<const click> cs) {
  py::list l;
  for (const click& c : cs) l.append(py::make_tuple(c.px.x(), c.px.y(), c.positive));
  return l;
}

/// @brief Clicks from an iterable of (u, v) or (u, v, positive) (positive by default). Values
/// are not checked here: the loops reject non-finite or off-image clicks (`bad_feedback`).
inline std::vector<click> clicks_arg(const py::handle& o) {
  std::vector<click> out;
  for (const py::handle item : o) {
    const py::tuple t = py::cast<py::tuple>(item);
    if (t.size() < 2 || t.size() > 3) throw py::value_error("a click is (u, v) or (u, v, positive)");
    out.push_back(click{Eigen::Vector2d(number_value(t[0], "a click's u"), number_value(t[1], "a click's v")),
                        t.size() < 3 || py::cast<bool>(t[2])});
  }
  return out;
}

/// @brief A segment from Python: dict(label, mask, role='target', score=1) or
/// (label, mask[, role[, score]]).
inline gvla::object_mask segment_arg(const py::handle& item) {
  py::object label, mask, role = py::str("target"), score = py::float_(1.0);
  if (py::isinstance<py::dict>(item)) {
    const py::dict d = strict_dict(item, "segment", {"label", "mask", "role", "score"});
    if (!d.contains("label") || !d.contains("mask")) throw py::value_error("a segment dict needs label and mask");
    label = d["label"];
    mask = d["mask"];
    if (d.contains("role")) role = d["role"];
    if (d.contains("score")) score = d["score"];
  } else {
    const py::tuple t = py::cast<py::tuple>(item);
    if (t.size() < 2 || t.size() > 4) throw py::value_error("a segment is (label, mask[, role[, score]]) or a dict");
    label = t[0];
    mask = t[1];
    if (t.size() > 2) role = t[2];
    if (t.size() > 3) score = t[3];
  }
  return gvla::object_mask{text_value(label, "segment label"), role_arg(text_value(role, "segment role")),
                           number_value(score, "segment score"), mask_in(mask, "mask")};
}

inline py::dict segment_out(const gvla::object_mask& m) {
  py::dict d;
  d["label"] = m.label;
  d["role"] = std::string(to_string(m.role));
  d["score"] = m.score;
  d["mask"] = mask_out(m.mask.view());
  return d;
}

/// @brief A KeyboardInterrupt or SystemExit raised in a Python backend during `run_pipeline`:
/// not the backend's failure but the user stopping the program. The backend's call fails (so
/// the run stops at that stage) and `run_pipeline` raises the exception again when the run
/// returns. Read and written with the GIL held; never destroyed (no Python object is released
/// after the interpreter ends).
inline std::optional<py::error_already_set>& pending_interrupt() {
  static auto* slot = new std::optional<py::error_already_set>();
  return *slot;
}

/// @brief Calls `f()` with the GIL held; a Python exception (or a result that does not convert)
/// becomes the backend's error, a gvla error raised inside stays itself.
template <class T, class F>
result<T> call_python(const char* method, F&& f) {
  py::gil_scoped_acquire gil;
  try {
    return f();
  } catch (const raised_error& e) {
    return forward_error(e.e);
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_KeyboardInterrupt) || e.matches(PyExc_SystemExit)) {
      if (!pending_interrupt()) pending_interrupt() = std::move(e);
      return make_error(backend_errc::internal, std::string("Python ") + method + "() was interrupted");
    }
    return forward_error(backend_error(method, e));
  } catch (const std::exception& e) {
    return forward_error(python_error(method, e));
  }
}

inline py::object borrowed(PyObject* o) { return py::reinterpret_borrow<py::object>(o); }

/// @brief The interactive segmenter over a Python object's `segment(rgb, query)` and, when the
/// run has a refiner, `resegment(rgb, query, clicks, previous_mask)`; gvla's colour segmenter
/// when there is none. Holds a borrowed pointer: the object outlives the run (it is an argument
/// of `run_pipeline`), and copies of this wrapper made without the GIL never touch a reference
/// count.
struct py_segmenter {
  PyObject* obj{nullptr};
  color_segmenter fallback{};
  [[nodiscard]] result<std::vector<gvla::object_mask>> segment(image_view<rgb8> rgb, std::string_view query) const {
    if (obj == nullptr) return fallback.segment(rgb, query);
    return call_python<std::vector<gvla::object_mask>>("segment", [&] {
      const py::object out = borrowed(obj).attr("segment")(rgb_out(rgb), py::str(std::string(query)));
      std::vector<gvla::object_mask> masks;
      for (const py::handle item : out) masks.push_back(segment_arg(item));
      return masks;
    });
  }
  [[nodiscard]] result<gvla::object_mask> resegment(image_view<rgb8> rgb, std::string_view query, std::span<const click> clicks,
                                                    image_view<std::uint8_t> previous) const {
    // run_pipeline refuses a refiner with a segmenter that cannot re-segment, so this is
    // reached only through a Python object that has the method.
    if (obj == nullptr) return make_error(backend_errc::internal, "gvla's colour segmenter does not re-segment from clicks");
    return call_python<gvla::object_mask>("resegment", [&] {
      return segment_arg(borrowed(obj).attr("resegment")(rgb_out(rgb), py::str(std::string(query)), clicks_out(clicks),
                                                         previous.empty() ? py::object(py::none()) : py::object(mask_out(previous))));
    });
  }
};

/// @brief The point refiner over a Python object's `refine(rgb, query, segment, history)`
/// returning dict(clicks, done=False), an iterable of clicks, or None (accept); none = accept
/// every segment at once.
struct py_refiner {
  PyObject* obj{nullptr};
  [[nodiscard]] result<feedback> refine(image_view<rgb8> rgb, std::string_view query, const gvla::object_mask& current,
                                        std::span<const click> history) const {
    if (obj == nullptr) return feedback{{}, true};
    return call_python<feedback>("refine", [&] {
      const py::object out =
          borrowed(obj).attr("refine")(rgb_out(rgb), py::str(std::string(query)), segment_out(current), clicks_out(history));
      feedback f;
      if (out.is_none()) {
        f.done = true;
      } else if (py::isinstance<py::dict>(out)) {
        const py::dict d = strict_dict(out, "refine() result", {"clicks", "done"});
        if (d.contains("clicks")) f.clicks = clicks_arg(d["clicks"]);
        if (d.contains("done")) f.done = py::cast<bool>(d["done"]);
      } else {
        f.clicks = clicks_arg(out);
      }
      return f;
    });
  }
};

/// @brief The knowledge retriever over a Python object's `retrieve(query, k)` (item dicts with a
/// `score`, best first) and `add(item)` (dict(id, action) or None = added), e.g. a
/// gvla.KnowledgeBank; none = knowledge off.
struct py_retriever {
  PyObject* obj{nullptr};
  [[nodiscard]] result<std::vector<scored_item>> retrieve(std::string_view query, std::size_t k) const {
    if (obj == nullptr) return std::vector<scored_item>{};
    return call_python<std::vector<scored_item>>("retrieve", [&] {
      std::vector<scored_item> out;
      for (const py::handle item : borrowed(obj).attr("retrieve")(py::str(std::string(query)), k)) {
        scored_item s{item_arg(item), 0.0f};
        const py::dict d = py::reinterpret_borrow<py::dict>(item);
        if (d.contains("score")) s.score = static_cast<float>(number_value(d["score"], "retrieve() item's score"));
        out.push_back(std::move(s));
      }
      return out;
    });
  }
  [[nodiscard]] result<add_report> add(knowledge_item item) {
    if (obj == nullptr) return add_report{std::move(item.id), add_action::discarded};
    return call_python<add_report>("add", [&] {
      const py::object out = borrowed(obj).attr("add")(item_out(item));
      add_report r{item.id, add_action::added};
      if (out.is_none()) return r;
      const py::dict d = strict_dict(out, "add() result", {"id", "action"});
      if (d.contains("id")) r.id = py::cast<std::string>(d["id"]);
      if (d.contains("action")) {
        const std::string a = py::cast<std::string>(d["action"]);
        constexpr add_action actions[] = {add_action::added, add_action::skipped, add_action::merged, add_action::discarded};
        bool known = false;
        for (const add_action x : actions)
          if (a == to_string(x)) r.action = x, known = true;
        if (!known) throw py::value_error("add() action must be 'added', 'skipped', 'merged' or 'discarded', got '" + a + "'");
      }
      return r;
    });
  }
};

/// @brief The llm_backend concept over a Python object's `complete(messages, options)`, or
/// gvla's template LLM when there is none.
struct py_llm {
  PyObject* obj{nullptr};
  template_llm fallback{};
  [[nodiscard]] result<completion> complete(std::span<const chat_message> msgs, const completion_options& opt) const {
    if (obj == nullptr) return fallback.complete(msgs, opt);
    return call_python<completion>("complete", [&] {
      py::dict o;
      o["temperature"] = opt.temperature ? py::object(py::float_(*opt.temperature)) : py::object(py::none());
      o["max_tokens"] = opt.max_tokens ? py::object(py::int_(*opt.max_tokens)) : py::object(py::none());
      o["stop"] = opt.stop;
      o["seed"] = opt.seed ? py::object(py::int_(*opt.seed)) : py::object(py::none());
      o["constraint"] = opt.constraint.type == output_constraint::kind::gbnf          ? "gbnf"
                        : opt.constraint.type == output_constraint::kind::json_schema ? "json_schema"
                                                                                       : "none";
      o["constraint_text"] = opt.constraint.text;  // the grammar or the JSON schema
      o["constraint_gbnf"] = opt.constraint.gbnf;  // for json_schema: an equivalent GBNF (may be empty)
      py::object out = borrowed(obj).attr("complete")(
          messages_out(std::vector<chat_message>(msgs.begin(), msgs.end())), o);
      completion c;
      if (py::isinstance<py::dict>(out)) {
        // The shape of gvla.OpenAIChat.complete's result.
        const py::dict d = strict_dict(out, "complete() result", {"text", "reasoning", "finish", "usage"});
        if (!d.contains("text")) throw py::value_error("complete() result needs 'text'");
        c.text = text_value(d["text"], "complete() text");
        if (d.contains("reasoning") && !d["reasoning"].is_none()) c.reasoning = text_value(d["reasoning"], "complete() reasoning");
      } else {
        c.text = text_value(out, "complete() result");
      }
      return c;
    });
  }
};

/// @brief Normalised (K, 2) points from a Python array-like of (u, v) rows.
inline std::vector<Eigen::Vector2d> points2_arg(const py::handle& o) {
  std::vector<Eigen::Vector2d> out;
  for (const py::handle row : o) {
    const py::sequence s = py::cast<py::sequence>(row);
    if (s.size() != 2) throw py::value_error("a point is (u, v)");
    out.emplace_back(number_value(s[0], "a point's u"), number_value(s[1], "a point's v"));
  }
  return out;
}

/// @brief The VLM of the point front end over a Python object's `locate_objects(rgb,
/// instruction)`: an ASM answer text (parsed as gvla.parse_asm_answer does; the first object is
/// the target) or a list of dict(label, points_n, role='target' for the first else 'other',
/// negatives_n=[]), points normalised [0, 1] with the origin at the bottom-left (the ASM
/// convention); and `locate(rgb, query)` -> (K, 2) normalised points for the zoom-in
/// re-localisation (run_pipeline asks for the method when zoom=True).
struct py_locator {
  PyObject* obj{nullptr};
  [[nodiscard]] result<location_answer> locate_objects(image_view<rgb8> rgb, std::string_view instruction) const {
    std::optional<std::string> text;
    auto answer = call_python<location_answer>("locate_objects", [&] {
      const py::object out = borrowed(obj).attr("locate_objects")(rgb_out(rgb), py::str(std::string(instruction)));
      location_answer a;
      if (py::isinstance<py::str>(out)) {
        text = py::cast<std::string>(out);
        return a;
      }
      std::size_t i = 0;
      for (const py::handle item : out) {
        const py::dict d = strict_dict(item, "located object", {"label", "points_n", "role", "negatives_n"});
        if (!d.contains("label") || !d.contains("points_n"))
          throw py::value_error("a located object is dict(label, points_n[, role, negatives_n])");
        located_object o{text_value(d["label"], "located object label"),
                         d.contains("role") ? role_arg(text_value(d["role"], "located object role"))
                                            : (i == 0 ? object_role::target : object_role::other),
                         points2_arg(d["points_n"])};
        if (d.contains("negatives_n")) o.negatives_n = points2_arg(d["negatives_n"]);
        a.objects.push_back(std::move(o));
        ++i;
      }
      return a;
    });
    if (!answer || !text) return answer;
    // The text is parsed without the GIL (a tolerant parse of a long answer is real work).
    auto parsed = parse_asm_answer(*text);
    if (!parsed) return forward_error(std::move(parsed.error()));
    return to_location_answer(std::move(*parsed), std::move(*text));
  }
  [[nodiscard]] result<std::vector<Eigen::Vector2d>> locate(image_view<rgb8> rgb, std::string_view query) const {
    return call_python<std::vector<Eigen::Vector2d>>("locate", [&] {
      return points2_arg(borrowed(obj).attr("locate")(rgb_out(rgb), py::str(std::string(query))));
    });
  }
};

/// @brief The mask predictor over a Python object's `predict(frame, prompt)`, with SAM's
/// argument names: frame dict(rgb (H, W, 3) uint8, depth_m (H, W) float32 or None, camera or
/// None), prompt dict(point_coords (K, 2) float64 pixels, point_labels (K,) int32 1 = positive
/// 0 = negative, box (4,) float64 x0 y0 x1 y1 or None, mask_input (H, W) uint8 or None,
/// multimask_output bool) -> (masks (M, H, W) or (H, W) bool/uint8, scores (M,)[, anything]),
/// what SamPredictor.predict returns; none = gvla's region-growing predictor.
struct py_predictor {
  PyObject* obj{nullptr};
  region_grow_predictor fallback{};
  [[nodiscard]] result<std::vector<scored_mask>> predict(const mask_frame& f, const mask_prompt& q) const {
    if (obj == nullptr) return fallback.predict(f, q);
    return call_python<std::vector<scored_mask>>("predict", [&] {
      py::dict frame;
      frame["rgb"] = rgb_out(f.rgb);
      if (f.has_depth()) {
        py::array_t<float> d({static_cast<py::ssize_t>(f.depth_m.height()), static_cast<py::ssize_t>(f.depth_m.width())});
        for (int y = 0; y < f.depth_m.height(); ++y)
          std::memcpy(d.mutable_data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(f.depth_m.width()),
                      f.depth_m.row(y), static_cast<std::size_t>(f.depth_m.width()) * sizeof(float));
        frame["depth_m"] = d;
        frame["camera"] = *f.cam;
      } else {
        frame["depth_m"] = py::none();
        frame["camera"] = py::none();
      }
      const auto k = static_cast<py::ssize_t>(q.clicks.size());
      py::array_t<double> coords({k, py::ssize_t{2}});
      py::array_t<std::int32_t> labels(k);
      for (py::ssize_t i = 0; i < k; ++i) {
        coords.mutable_at(i, 0) = q.clicks[static_cast<std::size_t>(i)].px.x();
        coords.mutable_at(i, 1) = q.clicks[static_cast<std::size_t>(i)].px.y();
        labels.mutable_at(i) = q.clicks[static_cast<std::size_t>(i)].positive ? 1 : 0;
      }
      py::dict prompt;
      prompt["point_coords"] = coords;
      prompt["point_labels"] = labels;
      if (q.box) {
        py::array_t<double> b(4);
        b.mutable_at(0) = q.box->x0, b.mutable_at(1) = q.box->y0, b.mutable_at(2) = q.box->x1, b.mutable_at(3) = q.box->y1;
        prompt["box"] = b;
      } else {
        prompt["box"] = py::none();
      }
      prompt["mask_input"] = q.previous.empty() ? py::object(py::none()) : py::object(mask_out(q.previous));
      prompt["multimask_output"] = q.multimask;
      const py::tuple t = py::cast<py::tuple>(borrowed(obj).attr("predict")(frame, prompt));
      if (t.size() < 2) throw py::value_error("predict() returns (masks, scores[, ...])");
      const py::array masks = as_array(t[0], "masks");
      const py::array scores = py::array::ensure(t[1]);
      if (!scores || scores.ndim() > 1) throw py::value_error("predict() scores must be a number or a (M,) array");
      std::vector<scored_mask> out;
      if (masks.ndim() == 2) {
        if (scores.size() != 1) throw py::value_error("predict() returned one mask and " + std::to_string(scores.size()) + " scores");
        out.push_back(scored_mask{mask_in(masks, "masks"), py::cast<double>(scores.attr("item")(0))});
        return out;
      }
      if (masks.ndim() != 3) throw py::value_error("predict() masks must be (M, H, W) or (H, W)");
      if (scores.size() != masks.shape(0))
        throw py::value_error("predict() returned " + std::to_string(masks.shape(0)) + " masks and " +
                              std::to_string(scores.size()) + " scores");
      for (py::ssize_t i = 0; i < masks.shape(0); ++i)
        out.push_back(scored_mask{mask_in(masks[py::int_(i)], "masks[i]"), py::cast<double>(scores.attr("item")(i))});
      return out;
    });
  }
};

/// @brief A grasp convention by name.
inline grasp_convention convention_arg(const std::string& s) {
  if (s == "canonical") return grasp_convention::canonical;
  if (s == "graspnet") return grasp_convention::graspnet;
  if (s == "contact_graspnet") return grasp_convention::contact_graspnet;
  throw py::value_error("convention must be 'canonical', 'graspnet' or 'contact_graspnet', got '" + s + "'");
}

/// @brief The grasp proposer over a Python object's `propose(query)`, in the convention and frame
/// the object declares (attributes `convention`: 'canonical' (default), 'graspnet' or
/// 'contact_graspnet'; `frame`: 'world' (default) or 'camera', as Contact-GraspNet, M2T2 and
/// graspnet-baseline answer); gvla's antipodal proposer when there is none. The candidates are
/// converted here, with the stage's own conversion (re-orthonormalisation included); one that
/// does not convert is handed on with a non-finite pose, so the stage counts it as `invalid`
/// (or fails on it with `on_invalid = fail`), as it does for a C++ proposer's.
struct py_proposer {
  static constexpr grasp_convention convention = grasp_convention::canonical;
  PyObject* obj{nullptr};
  grasp_convention from{grasp_convention::canonical};
  bool camera_frame{false};
  double reorthonormalise_max{1e-3};
  antipodal_proposer fallback{};

  [[nodiscard]] result<std::vector<grasp_candidate>> propose(const grasp_query& q) const {
    if (obj == nullptr) return fallback.propose(q);
    auto raw = call_python<std::vector<grasp_candidate>>("propose", [&] {
      const py::object out = borrowed(obj).attr("propose")(query_out(q));
      if (py::isinstance<py::array>(out)) {
        if (from != grasp_convention::graspnet)
          throw py::value_error("propose() returned an (N, 17) array: GraspNet rows need convention = 'graspnet'");
        return raw_rows(out);
      }
      const py::tuple t = py::cast<py::tuple>(out);
      if (t.size() != 3) throw py::value_error("propose() returns (poses (N, 4, 4), widths (N,), scores (N,)) or GraspNet rows (N, 17)");
      if (from == grasp_convention::graspnet)
        throw py::value_error("a proposer in the GraspNet convention returns its (N, 17) rows (they carry the depth)");
      return raw_poses(t[0], t[1], t[2]);
    });
    if (!raw) return raw;
    if (camera_frame)
      for (grasp_candidate& c : *raw) {
        c.T_world_grasp = q.cam.T_world_camera * c.T_world_grasp;
        if (c.contact_world) c.contact_world = q.cam.T_world_camera * *c.contact_world;
      }
    if (auto e = graspnet_depth_mismatch(*raw, from)) return tl::unexpected(std::move(*e));
    canonical_candidates conv = canonicalise_candidates(*raw, from, reorthonormalise_max);
    std::vector<grasp_candidate> out(raw->size());
    for (std::size_t i = 0; i < conv.candidates.size(); ++i) out[conv.source_index[i]] = std::move(conv.candidates[i]);
    for (const auto& [i, e] : conv.unconvertible) {
      out[i] = (*raw)[i];
      out[i].T_world_grasp.matrix().setConstant(std::numeric_limits<double>::quiet_NaN());
    }
    return out;
  }

  /// @brief The query as the Python proposer's dict (see run_pipeline's doc).
  static py::dict query_out(const grasp_query& q) {
    py::dict d;
    d["object_cloud_world"] = points_out(std::vector<Eigen::Vector3f>(q.object_cloud_world.begin(), q.object_cloud_world.end()));
    d["scene_cloud_world"] = points_out(std::vector<Eigen::Vector3f>(q.scene_cloud_world.begin(), q.scene_cloud_world.end()));
    std::vector<double> op;
    for (const auto& p : q.object_points_world) op.insert(op.end(), {p.x(), p.y(), p.z()});
    const double* opd = op.empty() ? nullptr : op.data();
    d["object_points_world"] = owned<double>(std::move(op), opd, {static_cast<py::ssize_t>(q.object_points_world.size()), 3});
    d["object_centre_world"] = py::make_tuple(q.object_centre_world.x(), q.object_centre_world.y(), q.object_centre_world.z());
    d["camera"] = q.cam;
    d["target_label"] = std::string(q.target_label);
    d["target_mask"] = q.target_mask.empty() ? py::object(py::none()) : py::object(mask_out(q.target_mask));
    d["target_pixels"] = vector_out(std::vector<std::uint32_t>(q.target_pixels.begin(), q.target_pixels.end()));
    d["depth_m"] = std::visit(
        [](const auto& dv) -> py::object {
          if constexpr (std::is_same_v<std::decay_t<decltype(dv)>, std::monostate>) {
            return py::none();
          } else {
            py::array_t<float> a({static_cast<py::ssize_t>(dv.height()), static_cast<py::ssize_t>(dv.width())});
            float* p = a.mutable_data();
            for (int y = 0; y < dv.height(); ++y)
              for (int x = 0; x < dv.width(); ++x) {
                const float m = dv.metres(x, y);
                *p++ = std::isfinite(m) && m > 0.0f ? m : 0.0f;
              }
            return a;
          }
        },
        q.depth);
    return d;
  }

  /// @brief GraspNet rows (N, 17) float32/float64 as raw candidates in the GraspNet convention
  /// (pose [R t], width, depth, score; no conversion or check yet, so one bad row is one
  /// invalid candidate, not a failed batch).
  static std::vector<grasp_candidate> raw_rows(const py::handle& rows) {
    const py::array a = as_array(rows, "rows");
    const auto read = [&a](const auto* p) {
      std::vector<grasp_candidate> out(static_cast<std::size_t>(a.shape(0)));
      for (std::size_t i = 0; i < out.size(); ++i, p += graspnet_row_size) {
        grasp_candidate& c = out[i];
        c.score = static_cast<double>(p[0]);
        c.width_m = static_cast<double>(p[1]);
        c.depth_m = static_cast<double>(p[3]);
        for (int r = 0; r < 3; ++r) {
          for (int k = 0; k < 3; ++k) c.T_world_grasp.matrix()(r, k) = static_cast<double>(p[4 + 3 * r + k]);
          c.T_world_grasp.matrix()(r, 3) = static_cast<double>(p[13 + r]);
        }
      }
      return out;
    };
    if (has_dtype<float>(a)) return read(c_contiguous<float>(a, "rows", {-1, 17}, "float64 or float32", "(N, 17)"));
    return read(c_contiguous<double>(a, "rows", {-1, 17}, "float64 or float32", "(N, 17)"));
  }
};


/// @brief Scene objects from Python: dicts of label, role, points_world (K, 3) float64.
inline std::vector<scene_object> scene_objects_arg(const py::handle& objects) {
  std::vector<scene_object> out;
  std::size_t i = 0;
  for (const py::handle item : objects) {
    if (!py::isinstance<py::dict>(item))
      throw py::type_error("objects[" + std::to_string(i) + "] must be a dict(label, role, points_world)");
    const py::dict d = py::reinterpret_borrow<py::dict>(item);
    if (!d.contains("label") || !d.contains("points_world"))
      throw py::value_error("objects[" + std::to_string(i) + "] needs label and points_world");
    scene_object o;
    o.label = text_value(d["label"], "objects[" + std::to_string(i) + "] label");
    o.role = d.contains("role") ? role_arg(text_value(d["role"], "objects[" + std::to_string(i) + "] role")) : object_role::target;
    const py::array a = as_array(d["points_world"], "points_world");
    const double* p = c_contiguous<double>(a, "points_world", {-1, 3}, "float64", "(K, 3)");
    for (py::ssize_t k = 0; k < a.shape(0); ++k) o.points_world.emplace_back(p[3 * k], p[3 * k + 1], p[3 * k + 2]);
    out.push_back(std::move(o));
    ++i;
  }
  return out;
}

inline py::dict failure_dict(stage s, const stage_failure& f) {
  py::dict d = error_dict(f.error);
  d["stage"] = std::string(to_string(s));
  d["step"] = std::string(f.step);
  return d;
}

inline py::dict report_out(const pipeline_report& r) {
  py::dict d;
  d["ok"] = r.ok();
  d["instruction"] = r.instruction;
  d["failed_stage"] = r.failed_stage ? py::object(py::str(std::string(to_string(*r.failed_stage)))) : py::object(py::none());
  d["failure"] = r.failure ? py::object(failure_dict(*r.failed_stage, *r.failure)) : py::object(py::none());
  py::list others;
  for (const auto& [s, f] : r.other_failures) others.append(failure_dict(s, f));
  d["other_failures"] = others;
  d["warnings"] = r.warnings;
  py::dict timings;
  for (const auto& t : r.timings) {
    const std::string k(to_string(t.which));
    timings[py::str(k)] = (timings.contains(k) ? py::cast<double>(timings[py::str(k)]) : 0.0) + t.seconds;
  }
  d["timings"] = timings;
  py::list objects;
  for (const scene_object& o : r.objects()) {
    py::dict od;
    od["label"] = o.label;
    od["role"] = std::string(to_string(o.role));
    od["score"] = o.score;
    od["points_world"] = rows_out(o.points_world);
    objects.append(od);
  }
  d["objects"] = objects;
  d["target"] = r.target() ? py::object(py::str(r.target()->label)) : py::object(py::none());
  if (r.plan.path) {
    py::list steps;
    for (const world_step& s : r.plan.path->path_world) {
      py::dict sd;
      sd["kind"] = s.is_point() ? "point" : "action";
      sd["p_world"] = s.is_point() ? py::object(py::make_tuple(s.p_world.x(), s.p_world.y(), s.p_world.z())) : py::object(py::none());
      sd["action"] = s.is_point() ? py::object(py::none()) : py::object(py::str(action_name(s.action)));
      steps.append(sd);
    }
    d["path"] = steps;
    d["plan_attempts"] = r.plan.path->attempts;
  } else {
    d["path"] = py::none();
    d["plan_attempts"] = r.plan.attempts.size();
  }
  py::dict g;
  g["candidates"] = r.grasp.candidates.size();
  g["counts"] = counts_dict(r.grasp.filter.counts);
  if (const auto c = r.grasp.chosen()) {
    py::dict cd;
    cd["T_world_grasp"] = matrix4_out(c->T_world_grasp.matrix());
    cd["width_m"] = c->width_m;
    cd["score"] = c->score;
    cd["index"] = r.grasp.selection->index;
    g["chosen"] = cd;
  } else {
    g["chosen"] = py::none();
  }
  d["grasp"] = g;
  if (r.trajectory_world) {
    d["trajectory"] = waypoints_out(r.trajectory_world->waypoints);
  } else {
    d["trajectory"] = py::none();
  }
  py::dict per;
  py::list segs;
  for (const gvla::object_mask& m : r.perception.segments) segs.append(segment_out(m));
  per["segments"] = segs;
  py::list located;
  for (const located_points& l : r.perception.located) {
    py::dict ld;
    ld["label"] = l.label;
    ld["role"] = std::string(to_string(l.role));
    ld["points_px"] = rows_out(l.points_px);
    located.append(ld);
  }
  per["located"] = located;
  py::list refinement;
  for (const refine_outcome& o : r.perception.refinement) {
    py::dict od;
    od["iterations"] = o.iterations;
    od["resegmentations"] = o.resegmentations;
    od["stop"] = std::string(to_string(o.reason));
    od["clicks"] = clicks_out(o.clicks);
    od["stop_error"] = o.stop_error ? py::object(error_dict(*o.stop_error)) : py::object(py::none());
    refinement.append(od);
  }
  per["refinement"] = refinement;
  per["texts"] = r.perception.texts;
  py::list aw;
  for (const parse_warning& w : r.perception.answer_warnings) aw.append(py::cast(w));
  per["answer_warnings"] = aw;
  per["warnings"] = r.perception.warnings;
  d["perception"] = per;
  py::list known;
  for (const scored_item& s : r.knowledge.items) {
    py::dict id = item_out(s.item);
    id["score"] = s.score;
    known.append(id);
  }
  d["knowledge"] = known;
  if (r.learned) {
    py::dict ld;
    ld["status"] = std::string(to_string(r.learned->verdict.status));
    ld["thoughts"] = r.learned->verdict.thoughts;
    py::list items;
    for (const knowledge_item& it : r.learned->items) items.append(item_out(it));
    ld["items"] = items;
    py::list added;
    for (const add_report& a : r.learned->added) {
      py::dict ad;
      ad["id"] = a.id;
      ad["action"] = std::string(to_string(a.action));
      added.append(ad);
    }
    ld["added"] = added;
    d["learned"] = ld;
  } else {
    d["learned"] = py::none();
  }
  return d;
}

/// @brief The keyword arguments of run_pipeline (see its docstring).
struct run_args {
  py::object segmenter, llm, proposer, retriever, refiner, locator, predictor;
  std::optional<double> depth_scale;
  py::object workspace_lo, workspace_hi;
  bool concurrent_branches{false};
  py::object gripper;
  std::optional<std::size_t> knowledge_k;    ///< unset: retrieve_settings' default
  bool learn{false};
  std::optional<int> refine_iterations;      ///< unset: refine_options' default
  bool zoom{false};
  bool multimask{false};
  std::optional<std::string> occlusion;      ///< unset: the grasp stage's default (reject_above_fraction)
};

inline occlusion_policy occlusion_arg(const std::string& s) {
  if (s == "off") return occlusion_policy::off;
  if (s == "count_only") return occlusion_policy::count_only;
  if (s == "reject_above_fraction") return occlusion_policy::reject_above_fraction;
  throw py::value_error("occlusion must be 'off', 'count_only' or 'reject_above_fraction', got '" + s + "'");
}

/// @brief Whether a Python backend has `method`; a TypeError naming the argument if not.
inline void require_method(const py::object& o, const char* arg, const char* method, const char* params, const char* what) {
  if (!o.is_none() && !py::hasattr(o, method))
    throw py::type_error(std::string(arg) + " must have a " + method + params + " method" + what);
}

template <class Front>
py::dict run_with(pipeline<Front, py_llm, py_proposer, py_retriever, py_refiner>& p, const run_args& a,
                  const image_view<rgb8>& rgb, const py::object& depth, const camera& cam, const std::string& instruction) {
  p.llm.obj = a.llm.is_none() ? nullptr : a.llm.ptr();
  p.proposer.obj = a.proposer.is_none() ? nullptr : a.proposer.ptr();
  if (!a.proposer.is_none()) {
    p.proposer.from = convention_arg(py::hasattr(a.proposer, "convention") ? py::cast<std::string>(a.proposer.attr("convention"))
                                                                            : std::string("canonical"));
    const std::string frame = py::hasattr(a.proposer, "frame") ? py::cast<std::string>(a.proposer.attr("frame")) : "world";
    if (frame != "world" && frame != "camera")
      throw py::value_error("proposer.frame must be 'world' or 'camera', got '" + frame + "'");
    p.proposer.camera_frame = frame == "camera";
  }
  p.knowledge.obj = a.retriever.is_none() ? nullptr : a.retriever.ptr();
  p.refiner.obj = a.refiner.is_none() ? nullptr : a.refiner.ptr();
  p.settings.concurrent_branches = a.concurrent_branches;
  p.settings.grasp.gripper = gripper_arg(a.gripper);
  if (a.occlusion) p.settings.grasp.filter.occlusion.policy = occlusion_arg(*a.occlusion);
  p.proposer.reorthonormalise_max = p.settings.grasp.reorthonormalise_max;
  if (a.knowledge_k) p.settings.knowledge.k = *a.knowledge_k;
  if (a.refine_iterations) p.settings.refine.max_iterations = *a.refine_iterations;
  p.settings.locate.zoom = a.zoom;
  p.settings.locate.multimask = a.multimask;
  if (!a.workspace_lo.is_none() || !a.workspace_hi.is_none()) {
    if (a.workspace_lo.is_none() || a.workspace_hi.is_none()) throw py::value_error("give both workspace_lo and workspace_hi");
    p.settings.plan.workspace_world =
        unwrap(workspace::create(vector3_arg(a.workspace_lo, "workspace_lo"), vector3_arg(a.workspace_hi, "workspace_hi")));
  }
  return with_depth(depth, a.depth_scale, [&](const auto& dv) {
    using D = typename std::decay_t<decltype(dv)>::value_type;
    pipeline_report r;
    if constexpr (std::is_same_v<D, float>) {
      const rgbd_view<float> frame{rgb, dv, cam};
      py::gil_scoped_release nogil;
      r = a.learn ? p.run_and_learn(frame, instruction) : p.run(frame, instruction);
    } else {
      // uint16 depth runs as float metres (the same values the uint16 view reads), so the
      // module holds one instantiation of the pipeline per front end.
      py::gil_scoped_release nogil;
      image<float> metres(dv.width(), dv.height());
      for (int y = 0; y < dv.height(); ++y)
        for (int x = 0; x < dv.width(); ++x) metres(x, y) = dv.metres(x, y);
      const rgbd_view<float> frame{rgb, unwrap(depth_view<float>::create(metres.view(), 1.0f)), cam};
      r = a.learn ? p.run_and_learn(frame, instruction) : p.run(frame, instruction);
    }
    return report_out(r);
  });
}

inline py::dict run_pipeline(const py::object& rgb, const py::object& depth, const camera& cam, const std::string& instruction,
                             const run_args& a) {
  require_method(a.segmenter, "segmenter", "segment", "(rgb, query)", " (or be None: gvla's colour segmenter)");
  require_method(a.llm, "llm", "complete", "(messages, options)", " (or be None: gvla's template LLM)");
  require_method(a.proposer, "proposer", "propose", "(query)", " (or be None: gvla's antipodal proposer)");
  require_method(a.retriever, "retriever", "retrieve", "(query, k)", " (or be None: knowledge off)");
  require_method(a.retriever, "retriever", "add", "(item)", " (or be None: knowledge off)");
  require_method(a.refiner, "refiner", "refine", "(rgb, query, segment, history)", " (or be None: no refinement)");
  require_method(a.locator, "locator", "locate_objects", "(rgb, instruction)", " (or be None: the segmenter front end)");
  require_method(a.predictor, "predictor", "predict", "(frame, prompt)", " (or be None: gvla's region-growing predictor)");
  if (!a.locator.is_none() && !a.segmenter.is_none())
    throw py::value_error("pass a segmenter (text -> masks) or a locator (+ predictor: points -> masks), not both");
  if (a.locator.is_none() && !a.predictor.is_none()) throw py::value_error("a predictor needs a locator (the VLM that answers the points)");
  if (a.locator.is_none() && !a.refiner.is_none() && !py::hasattr(a.segmenter, "resegment"))
    throw py::type_error("a refiner needs a segmenter with a resegment(rgb, query, clicks, previous_mask) method");
  if (a.zoom && (a.locator.is_none() || !py::hasattr(a.locator, "locate")))
    throw py::type_error("zoom=True needs a locator with a locate(rgb, query) method (the zoom-in re-localisation)");
  if (a.learn && a.retriever.is_none()) throw py::value_error("learn=True needs a retriever (the bank the items are added to)");
  if (a.knowledge_k && *a.knowledge_k > 0 && a.retriever.is_none())
    throw py::value_error("knowledge_k needs a retriever (the bank the items are retrieved from)");
  const py::array ra = as_array(rgb, "rgb");
  const std::uint8_t* rp = c_contiguous<std::uint8_t>(ra, "rgb", {-1, -1, 3}, "uint8", "(H, W, 3)");
  if (ra.shape(0) > max_image_side || ra.shape(1) > max_image_side)
    throw raised_error{error{make_error_code(core_errc::too_large), "rgb is larger than 32768 pixels"}};
  const image_view<rgb8> rgb_view(reinterpret_cast<const rgb8*>(rp), static_cast<int>(ra.shape(1)), static_cast<int>(ra.shape(0)));
  if (a.locator.is_none()) {
    pipeline<py_segmenter, py_llm, py_proposer, py_retriever, py_refiner> p;
    p.segmenter.obj = a.segmenter.is_none() ? nullptr : a.segmenter.ptr();
    return run_with(p, a, rgb_view, depth, cam, instruction);
  }
  pipeline<point_front_end<py_locator, py_predictor>, py_llm, py_proposer, py_retriever, py_refiner> p;
  p.segmenter.locator.obj = a.locator.ptr();
  p.segmenter.predictor.obj = a.predictor.is_none() ? nullptr : a.predictor.ptr();
  return run_with(p, a, rgb_view, depth, cam, instruction);
}

}  // namespace gvla::python

PYBIND11_MODULE(gvla, m) {
  using namespace gvla;
  using namespace gvla::python;
  namespace gp = gvla::python;
  using namespace pybind11::literals;

  m.doc() =
      "gvla: depth back-projection, point-cloud kernels, grasp filtering and the VLA text protocols "
      "on NumPy arrays (see the README's Python section).";

  // Exceptions: gvla.Error and one subclass per error category.
  exception_types& ex = exceptions();
  ex.base = PyErr_NewExceptionWithDoc("gvla.Error",
                                      "A gvla error: attributes category, code, code_name, message, offset, index.",
                                      PyExc_Exception, nullptr);
  m.attr("Error") = py::handle(ex.base);
  const std::pair<const char*, const char*> categories[] = {
      {"CoreError", "gvla.core"},           {"ParseError", "gvla.parse"},     {"PlanningError", "gvla.planning"},
      {"PerceptionError", "gvla.perception"}, {"GraspError", "gvla.grasp"},     {"KnowledgeError", "gvla.knowledge"},
      {"BackendError", "gvla.backend"},     {"PipelineError", "gvla.pipeline"}, {"TrajectoryError", "gvla.trajectory"},
      {"CollisionError", "gvla.collision"}};
  for (const auto& [name, category] : categories) {
    const std::string qualified = std::string("gvla.") + name;
    PyObject* t = PyErr_NewExceptionWithDoc(qualified.c_str(), (std::string("Errors of category ") + category).c_str(),
                                            ex.base, nullptr);
    ex.by_category.emplace(category, t);
    m.attr(name) = py::handle(t);
  }
  m.def(
      "_error_code_names",
      [] {
        py::dict d;
        for (const auto& [key, name] : code_names()) {
          if (!d.contains(key.first)) d[py::str(key.first)] = py::dict();
          d[py::str(key.first)][py::int_(key.second)] = name;
        }
        return d;
      },
      "{category: {code: enumerator name}} of the error enums the module knows by name.");
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const raised_error& e) {
      gp::raise(e.e);
    } catch (const py::cast_error& e) {
      // A value of the wrong Python type inside a dict or tuple argument (pybind11 would say
      // RuntimeError): the same TypeError as a wrong argument type.
      PyErr_SetString(PyExc_TypeError, e.what());
    }
  });

  // ----- Camera --------------------------------------------------------------------------
  py::class_<camera>(m, "Camera",
                     "A pinhole camera: intrinsics in pixels (pixel-centre convention: pixel (x, y) covers "
                     "[x - 0.5, x + 0.5)) and T_world_camera (4x4, metres; camera optical frame x right, y down, "
                     "z forward).")
      .def(py::init(&make_camera), "fx"_a, "fy"_a, "cx"_a, "cy"_a, "width"_a, "height"_a,
           "T_world_camera"_a = py::none(),
           "Raises CoreError(invalid_argument / too_large) for intrinsics outside their domain or a "
           "T_world_camera that is not a rigid transform.")
      .def_property_readonly("fx", [](const camera& c) { return c.intrinsics.fx; })
      .def_property_readonly("fy", [](const camera& c) { return c.intrinsics.fy; })
      .def_property_readonly("cx", [](const camera& c) { return c.intrinsics.cx; })
      .def_property_readonly("cy", [](const camera& c) { return c.intrinsics.cy; })
      .def_property_readonly("width", [](const camera& c) { return c.intrinsics.width; })
      .def_property_readonly("height", [](const camera& c) { return c.intrinsics.height; })
      .def_property_readonly("K", [](const camera& c) {
        Eigen::Matrix4d m4 = Eigen::Matrix4d::Identity();
        m4.topLeftCorner<3, 3>() = c.intrinsics.K();
        py::array_t<double> a({3, 3});
        auto r = a.mutable_unchecked<2>();
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) r(i, j) = m4(i, j);
        return a;
      })
      .def_property_readonly("T_world_camera", [](const camera& c) { return matrix4_out(c.T_world_camera.matrix()); })
      .def("__repr__", [](const camera& c) {
        return "gvla.Camera(fx=" + std::to_string(c.intrinsics.fx) + ", fy=" + std::to_string(c.intrinsics.fy) +
               ", cx=" + std::to_string(c.intrinsics.cx) + ", cy=" + std::to_string(c.intrinsics.cy) +
               ", width=" + std::to_string(c.intrinsics.width) + ", height=" + std::to_string(c.intrinsics.height) + ")";
      });

  // ----- Back-projection -----------------------------------------------------------------
  m.def("backproject", &backproject_py, "depth"_a, "camera"_a, py::kw_only(), "depth_scale"_a = py::none(),
        "mask"_a = py::none(), "labels"_a = py::none(), "label"_a = py::none(), "frame"_a = "camera",
        "organized"_a = false, "min_depth"_a = 0.0, "max_depth"_a = std::numeric_limits<double>::infinity(),
        "stride"_a = 1, "roi"_a = py::none(), "return_pixels"_a = false,
        "Depth image to points (float32, metres).\n\n"
        "depth: (H, W) float32 metres (depth_scale optional, value / depth_scale) or uint16 (depth_scale "
        "required, e.g. 1000 for millimetres). A depth is valid when finite, > 0 and in [min_depth, max_depth].\n"
        "mask: (H, W) bool/uint8 (non-zero = keep), or labels (H, W) uint8/uint16 with label.\n"
        "frame: 'camera' (optical frame) or 'world' (camera.T_world_camera * p_camera).\n"
        "roi: (x, y, width, height) pixels; stride: every stride-th pixel from the roi corner.\n"
        "Returns (N, 3) float32 in row-major pixel order (with return_pixels, also (N,) uint32 pixel indices "
        "y * W + x); organized=True returns (ny, nx, 3) float32 with NaN where the depth is invalid.");

  // ----- Robust pixel lookup -------------------------------------------------------------
  m.def(
      "lookup_points",
      [](const py::object& depth, const camera& cam, const py::object& uv, std::optional<double> depth_scale,
         int_param<int, "radius"> radius, int_param<int, "min_valid"> min_valid, double min_depth, double max_depth) {
        lookup_options opt;
        opt.radius = radius;
        opt.min_valid = min_valid;
        opt.min_depth = finite_float(min_depth, "min_depth", true);
        opt.max_depth = finite_float(max_depth, "max_depth", true);
        const py::array ua = as_array(uv, "uv");
        const double* u = c_contiguous<double>(ua, "uv", {-1, 2}, "float64", "(M, 2)");
        const auto n = static_cast<std::size_t>(ua.shape(0));
        std::vector<Eigen::Vector2d> q(n);
        for (std::size_t i = 0; i < n; ++i) q[i] = Eigen::Vector2d(u[2 * i], u[2 * i + 1]);
        return with_depth(depth, depth_scale, [&](const auto& dv) {
          std::vector<Eigen::Vector3f> out(n);
          std::vector<std::uint8_t> status(n);
          {
            py::gil_scoped_release nogil;
            (void)unwrap(lookup_points(dv, cam.intrinsics, std::span<const Eigen::Vector2d>(q),
                                       std::span<Eigen::Vector3f>(out), opt, std::span<std::uint8_t>(status)));
          }
          return py::make_tuple(points_out(std::move(out)), vector_out(std::move(status)));
        });
      },
      "depth"_a, "camera"_a, "uv"_a, py::kw_only(), "depth_scale"_a = py::none(), "radius"_a = 2, "min_valid"_a = 3,
      "min_depth"_a = 0.0, "max_depth"_a = std::numeric_limits<double>::infinity(),
      "Robust (median of a (2r+1)^2 window) lift of continuous pixel positions uv (M, 2) float64 (pixel-centre "
      "convention) to camera-frame points. Returns ((M, 3) float32 with NaN rows for failed queries, (M,) uint8 "
      "status: 0 ok, else the core error code: 6 out_of_range, 4 no_valid_depth).");
  m.def(
      "lookup_point",
      [](const py::object& depth, const camera& cam, double u, double v, std::optional<double> depth_scale,
         int_param<int, "radius"> radius, int_param<int, "min_valid"> min_valid) {
        lookup_options opt;
        opt.radius = radius;
        opt.min_valid = min_valid;
        return with_depth(depth, depth_scale, [&](const auto& dv) {
          const Eigen::Vector3d p = unwrap(lookup_point(dv, cam.intrinsics, Eigen::Vector2d(u, v), opt));
          return py::make_tuple(p.x(), p.y(), p.z());
        });
      },
      "depth"_a, "camera"_a, "u"_a, "v"_a, py::kw_only(), "depth_scale"_a = py::none(), "radius"_a = 2,
      "min_valid"_a = 3,
      "One robust lookup; returns (x, y, z) metres in the camera frame or raises CoreError "
      "(out_of_range, no_valid_depth, invalid_settings, shape_mismatch).");

  // ----- Mask sampling -------------------------------------------------------------------
  m.def(
      "sample_mask_points",
      [](const py::object& depth, const py::object& mask, const camera& cam, size_param<"k"> k,
         std::optional<double> depth_scale, const py::object& labels, const py::object& label, bool prefer_interior,
         int_param<int, "interior_margin"> interior_margin, double min_depth, double max_depth, const std::string& spread) {
        mask_sampling_options opt;
        opt.k = k;
        opt.prefer_interior = prefer_interior;
        opt.interior_margin = interior_margin;
        opt.min_depth = finite_float(min_depth, "min_depth", true);
        opt.max_depth = finite_float(max_depth, "max_depth", true);
        if (spread == "camera")
          opt.spread = mask_sampling_options::space::camera;
        else if (spread == "pixel")
          opt.spread = mask_sampling_options::space::pixel;
        else
          throw py::value_error("spread must be 'camera' or 'pixel', got '" + spread + "'");
        if (mask.is_none() && labels.is_none()) throw py::type_error("sample_mask_points needs mask or labels");
        const mask_arg mk = make_mask(mask, labels, label);
        return with_depth(depth, depth_scale, [&](const auto& dv) {
          std::vector<pixel> px;
          {
            py::gil_scoped_release nogil;
            px = with_mask(mk, [&](const auto& mm) { return unwrap(sample_mask_points(dv, mm, cam.intrinsics, opt)); });
          }
          py::array_t<std::int32_t> out({static_cast<py::ssize_t>(px.size()), py::ssize_t{2}});
          auto r = out.mutable_unchecked<2>();
          for (std::size_t i = 0; i < px.size(); ++i) {
            r(static_cast<py::ssize_t>(i), 0) = px[i].x;
            r(static_cast<py::ssize_t>(i), 1) = px[i].y;
          }
          return out;
        });
      },
      "depth"_a, "mask"_a, "camera"_a, "k"_a = 3, py::kw_only(), "depth_scale"_a = py::none(), "labels"_a = py::none(),
      "label"_a = py::none(), "prefer_interior"_a = true, "interior_margin"_a = 2, "min_depth"_a = 0.0,
      "max_depth"_a = std::numeric_limits<double>::infinity(), "spread"_a = "camera",
      "k well-spread mask pixels with valid depth, (k, 2) int32 (x, y) in pick order. mask may be None when "
      "labels/label are given.");

  // ----- Crop ----------------------------------------------------------------------------
  m.def(
      "crop_aabb",
      [](const py::object& points, const py::object& lo, const py::object& hi) {
        const auto pts = points_arg(points, "points");
        const Eigen::Vector3d l = vector3_arg(lo, "lo"), h = vector3_arg(hi, "hi");
        if (!l.allFinite() || !h.allFinite())
          throw raised_error{error{make_error_code(core_errc::invalid_argument), "box corners must be finite"}};
        if ((l.array() > h.array()).any())
          throw raised_error{error{make_error_code(core_errc::invalid_argument), "box lo must be <= hi on every axis"}};
        const Eigen::AlignedBox3f box(l.cast<float>(), h.cast<float>());
        std::vector<std::uint32_t> idx;
        {
          py::gil_scoped_release nogil;
          idx = crop_indices(pts, box);
        }
        return vector_out(std::move(idx));
      },
      "points"_a, "lo"_a, "hi"_a,
      "Indices (uint32, ascending) of the points (N, 3) float32 inside the closed box [lo, hi] (any frame, "
      "metres). NaN points are never inside.");

  m.def(
      "object_range",
      [](const py::object& points, double margin) {
        const auto pts = points_arg(points, "points");
        const Eigen::AlignedBox3f b = unwrap(object_range(pts, finite_float(margin, "margin")));
        return py::make_tuple(vector_out(std::vector<double>{b.min().x(), b.min().y(), b.min().z()}),
                              vector_out(std::vector<double>{b.max().x(), b.max().y(), b.max().z()}));
      },
      "points"_a, "margin"_a = 0.0,
      "(lo, hi): the axis-aligned box of the finite points (N, 3) float32, grown by margin metres. CoreError "
      "empty_input (no finite point) or invalid_argument (a negative margin).");
  m.def(
      "object_oriented_range",
      [](const py::object& points, double margin, const py::object& up) {
        const auto pts = points_arg(points, "points");
        const float mg = finite_float(margin, "margin");
        std::optional<Eigen::Vector3f> upv;
        if (!up.is_none()) upv = vector3_arg(up, "up").cast<float>();
        oriented_box b;
        {
          py::gil_scoped_release nogil;
          b = upv ? unwrap(object_oriented_range(pts, mg, *upv)) : unwrap(object_oriented_range(pts, mg));
        }
        py::dict d;
        d["T_frame_box"] = matrix4_out(b.T_frame_box.matrix().cast<double>());
        d["half_extents"] = vector_out(std::vector<double>{b.half_extents.x(), b.half_extents.y(), b.half_extents.z()});
        return d;
      },
      "points"_a, "margin"_a = 0.0, "up"_a = py::none(),
      "The oriented box around the finite points (PCA axes, or z = up with the minimum-area rectangle about it), "
      "grown by margin: dict(T_frame_box (4, 4), half_extents (3,)) in the points' frame.");
  m.def(
      "crop_obb",
      [](const py::object& points, const py::object& T_frame_box, const py::object& half_extents) {
        const auto pts = points_arg(points, "points");
        const Eigen::Isometry3d T = unwrap(make_isometry(matrix4_arg(T_frame_box, "T_frame_box")));
        const Eigen::Vector3d h = vector3_arg(half_extents, "half_extents");
        if (!h.allFinite() || (h.array() < 0.0).any())
          throw raised_error{error{make_error_code(core_errc::invalid_argument), "half_extents must be finite and >= 0"}};
        oriented_box box;
        box.T_frame_box = T.cast<float>();
        // make_isometry accepts a rotation within 1e-3; re-orthonormalise so the float box is one.
        box.T_frame_box.linear() = Eigen::Quaternionf(T.linear().cast<float>()).normalized().toRotationMatrix();
        box.half_extents = h.cast<float>();
        std::vector<std::uint32_t> idx;
        {
          py::gil_scoped_release nogil;
          idx = crop_indices(pts, box);
        }
        return vector_out(std::move(idx));
      },
      "points"_a, "T_frame_box"_a, "half_extents"_a,
      "Indices (uint32, ascending) of the points inside the closed oriented box: |R^T (p - t)| <= half_extents "
      "per axis. CoreError invalid_argument for a T that is not a rigid transform or bad half_extents.");

  // ----- Farthest point sampling ---------------------------------------------------------
  m.def(
      "farthest_point_sampling",
      [](const py::object& points, size_param<"k"> k, size_param<"start"> start) {
        const auto pts = points_arg(points, "points");
        std::vector<std::uint32_t> idx;
        {
          py::gil_scoped_release nogil;
          idx = unwrap(farthest_point_sampling(pts, k, start));
        }
        return vector_out(std::move(idx));
      },
      "points"_a, "k"_a, "start"_a = 0,
      "k distinct indices (uint32) in pick order, starting at start. Raises CoreError too_few_points (k > N), "
      "out_of_range (start >= N), invalid_argument (a non-finite point; index names it).");

  // ----- Kd-tree -------------------------------------------------------------------------
  py::class_<py_kdtree>(m, "KDTree",
                        "A kd-tree over a copy of the finite points of an (N, 3) float32 array; results index the "
                        "original array, distances are Euclidean metres (float32).")
      .def(py::init(&make_kdtree), "points"_a, "leaf_size"_a = 10)
      .def_property_readonly("size", [](const py_kdtree& t) { return t.tree().size(); }, "finite points indexed")
      .def_property_readonly("skipped", [](const py_kdtree& t) { return t.tree().skipped(); }, "non-finite points left out")
      .def("__len__", [](const py_kdtree& t) { return t.tree().size(); })
      .def(
          "knn",
          [](const py_kdtree& t, const py::object& q, size_param<"k"> k) {
            const Eigen::Vector3f qf = query_arg(q);
            std::vector<neighbor> hits;
            {
              py::gil_scoped_release nogil;
              hits = t.tree().knn(qf, k);
            }
            std::vector<std::uint32_t> idx(hits.size());
            std::vector<float> dist(hits.size());
            for (std::size_t i = 0; i < hits.size(); ++i) {
              idx[i] = hits[i].index;
              dist[i] = hits[i].distance;
            }
            return py::make_tuple(vector_out(std::move(idx)), vector_out(std::move(dist)));
          },
          "query"_a, "k"_a,
          "The min(k, size) nearest points to query (3,), nearest first (ties by index): (indices uint32, distances "
          "float32). A non-finite query gives empty arrays.")
      .def(
          "knn_batch",
          [](const py_kdtree& t, const py::object& queries, size_param<"k"> k) {
            const auto q = points_arg(queries, "queries");
            const std::size_t kk = std::min<std::size_t>(k, t.tree().size());
            std::vector<std::uint32_t> idx(q.size() * kk, 0xFFFFFFFFu);
            std::vector<float> dist(q.size() * kk, std::numeric_limits<float>::infinity());
            {
              py::gil_scoped_release nogil;
              std::vector<neighbor> buf(kk);
              for (std::size_t i = 0; i < q.size(); ++i) {
                const std::size_t n = t.tree().knn(q[i], kk, std::span<neighbor>(buf));
                for (std::size_t j = 0; j < n; ++j) {
                  idx[i * kk + j] = buf[j].index;
                  dist[i * kk + j] = buf[j].distance;
                }
              }
            }
            const auto rows = static_cast<py::ssize_t>(q.size()), cols = static_cast<py::ssize_t>(kk);
            const std::uint32_t* ip = idx.empty() ? nullptr : idx.data();
            const float* dp = dist.empty() ? nullptr : dist.data();
            return py::make_tuple(owned<std::uint32_t>(std::move(idx), ip, {rows, cols}),
                                  owned<float>(std::move(dist), dp, {rows, cols}));
          },
          "queries"_a, "k"_a,
          "knn for each row of queries (M, 3) float32: (M, min(k, size)) uint32 indices and float32 distances; a "
          "non-finite query's row is 0xFFFFFFFF / inf.")
      .def(
          "radius",
          [](const py_kdtree& t, const py::object& q, double r, bool sorted) {
            const Eigen::Vector3f qf = query_arg(q);
            if (std::isnan(r)) throw py::value_error("r must not be NaN");
            std::vector<neighbor> hits;
            {
              py::gil_scoped_release nogil;
              (void)t.tree().radius(qf, static_cast<float>(r), hits, sorted);
            }
            std::vector<std::uint32_t> idx(hits.size());
            std::vector<float> dist(hits.size());
            for (std::size_t i = 0; i < hits.size(); ++i) {
              idx[i] = hits[i].index;
              dist[i] = hits[i].distance;
            }
            return py::make_tuple(vector_out(std::move(idx)), vector_out(std::move(dist)));
          },
          "query"_a, "r"_a, "sorted"_a = true,
          "Every point within distance r (closed ball) of query (3,): (indices uint32, distances float32), nearest "
          "first when sorted. A negative r or non-finite query gives empty arrays.");

  // ----- Grasps --------------------------------------------------------------------------
  py::class_<py_candidates>(m, "GraspCandidates",
                            "Grasp candidates in gvla's canonical convention (x closing, z approach, origin at the "
                            "TCP between the finger pads), world frame, metres.")
      .def("__len__", [](const py_candidates& c) { return c.items.size(); })
      .def_property_readonly("poses", [](const py_candidates& c) {
        py::array_t<double> a({static_cast<py::ssize_t>(c.items.size()), py::ssize_t{4}, py::ssize_t{4}});
        auto r = a.mutable_unchecked<3>();
        for (std::size_t i = 0; i < c.items.size(); ++i)
          for (int j = 0; j < 4; ++j)
            for (int k = 0; k < 4; ++k) r(static_cast<py::ssize_t>(i), j, k) = c.items[i].T_world_grasp.matrix()(j, k);
        return a;
      }, "(N, 4, 4) float64 T_world_grasp")
      .def_property_readonly("widths", [](const py_candidates& c) {
        std::vector<double> v;
        for (const auto& g : c.items) v.push_back(g.width_m);
        return vector_out(std::move(v));
      })
      .def_property_readonly("scores", [](const py_candidates& c) {
        std::vector<double> v;
        for (const auto& g : c.items) v.push_back(g.score);
        return vector_out(std::move(v));
      })
      .def(
          "to_graspnet",
          [](const py_candidates& c, double depth_m, double height_m) {
            if (!(std::isfinite(depth_m) && depth_m >= 0.0) || !(std::isfinite(height_m) && height_m >= 0.0))
              throw py::value_error("depth_m and height_m must be finite and >= 0 (metres), got " + std::to_string(depth_m) +
                                    ", " + std::to_string(height_m));
            std::vector<double> v;
            v.reserve(c.items.size() * graspnet_row_size);
            for (const auto& g : c.items) {
              const auto row = to_graspnet_row(g, depth_m, height_m);
              v.insert(v.end(), row.begin(), row.end());
            }
            const double* d = v.empty() ? nullptr : v.data();
            return owned<double>(std::move(v), d, {static_cast<py::ssize_t>(c.items.size()), 17});
          },
          "depth_m"_a = 0.02, "height_m"_a = 0.02, "(N, 17) float64 GraspNet rows (graspnetAPI layout)")
      .def(
          "to_contact_graspnet",
          [](const py_candidates& c, double tcp_offset_m) {
            if (!std::isfinite(tcp_offset_m)) throw py::value_error("tcp_offset_m must be finite, got " + std::to_string(tcp_offset_m));
            std::vector<double> v;
            v.reserve(c.items.size() * 16);
            for (const auto& g : c.items) {
              const Eigen::Matrix4d T = to_contact_graspnet(g, tcp_offset_m);
              for (int j = 0; j < 4; ++j)
                for (int k = 0; k < 4; ++k) v.push_back(T(j, k));
            }
            const double* d = v.empty() ? nullptr : v.data();
            return owned<double>(std::move(v), d, {static_cast<py::ssize_t>(c.items.size()), 4, 4});
          },
          "tcp_offset_m"_a = contact_graspnet_tcp_offset_m, "(N, 4, 4) float64 Contact-GraspNet / M2T2 hand poses");
  m.def("candidates_from_graspnet", &candidates_from_graspnet, "rows"_a, "T_world_frame"_a = py::none(),
        py::kw_only(), "reorthonormalise_max"_a = grasp_stage_settings{}.reorthonormalise_max,
        "GraspNet rows (N, 17) float64/float32 (score, width, height, depth, R row-major, t, object_id; frame F) "
        "to candidates in the world (T_world_frame maps F to the world; identity when None). A rotation "
        "orthonormal to within reorthonormalise_max (max |R^T R - I|, default 1e-3 as the grasp stage; 0 turns it "
        "off) is first projected onto the nearest rotation (rows written with a few digits). Raises GraspError "
        "(bad_row, not_orthonormal, non_finite_pose, negative_width, non_finite_score) with index = the row.");
  m.def("candidates_from_poses", &candidates_from_poses, "poses"_a, "widths"_a, "scores"_a = py::none(),
        py::kw_only(), "convention"_a = "contact_graspnet", "tcp_offset_m"_a = contact_graspnet_tcp_offset_m,
        "Poses (N, 4, 4) float64 in the world (Contact-GraspNet / M2T2 hand poses, or gvla canonical TCP poses) "
        "with widths (N,) and scores (N,) float64. Raises GraspError with index = the pose.");

  py::class_<filter_result>(m, "FilterResult", "What the collision filter decided, per candidate.")
      .def_property_readonly("reasons", [](const filter_result& f) {
        py::list l;
        for (const rejection_reason r : f.reasons) l.append(std::string(to_string(r)));
        return l;
      }, "one of 'none' (accepted), 'invalid', 'finger', 'palm', 'corridor', 'empty', 'occluded', 'obstacle'")
      .def_property_readonly("accepted", [](const filter_result& f) {
        return vector_out(std::vector<std::uint32_t>(f.accepted));
      })
      .def_property_readonly("counts", [](const filter_result& f) { return counts_dict(f.counts); })
      .def_property_readonly("occlusion", [](const filter_result& f) {
        std::vector<std::uint64_t> v;
        v.reserve(f.occlusion.size() * 4);
        for (const occlusion_count& o : f.occlusion) v.insert(v.end(), {o.samples, o.occluded, o.unobserved, o.outside});
        const std::uint64_t* d = v.empty() ? nullptr : v.data();
        return owned<std::uint64_t>(std::move(v), d, {static_cast<py::ssize_t>(f.occlusion.size()), 4});
      }, "(N, 4) uint64 per candidate when the occlusion test ran (else (0, 4)): samples, occluded, unobserved, "
         "outside; zero for candidates rejected before the test")
      .def_property_readonly("occluded_fraction", [](const filter_result& f) {
        std::vector<double> v;
        for (const occlusion_count& o : f.occlusion) v.push_back(o.fraction());
        return vector_out(std::move(v));
      }, "(N,) float64: occluded / samples per candidate when the occlusion test ran")
      .def_readonly("non_finite_scene_points", &filter_result::non_finite_scene_points)
      .def_readonly("non_finite_object_points", &filter_result::non_finite_object_points);
  m.def(
      "filter_grasps",
      [](const py_candidates& c, const py::object& scene, const py::object& object, size_param<"min_points"> min_points,
         size_param<"min_object_points"> min_object_points, const std::string& on_invalid, double cell_m, const py::object& gripper,
         const py::object& depth, const py::object& cam, std::optional<double> depth_scale, const std::string& occlusion,
         double occlusion_margin_m, double occlusion_max_fraction, double occlusion_spacing_m) {
        grasp_filter<> f;
        f.gripper = gripper_arg(gripper);
        f.settings.min_points = min_points;
        f.settings.min_object_points = min_object_points;
        f.settings.on_invalid = policy_arg(on_invalid);
        f.settings.cell_m = cell_m;
        f.settings.occlusion.policy = occlusion_arg(occlusion);
        f.settings.occlusion.margin_m = occlusion_margin_m;
        f.settings.occlusion.max_fraction = occlusion_max_fraction;
        f.settings.occlusion.sample_spacing_m = occlusion_spacing_m;
        const auto sc = points_arg(scene, "scene");
        const auto ob = points_arg(object, "object");
        const std::span<const grasp_candidate> cs(c.items);
        if (depth.is_none() != cam.is_none()) throw py::value_error("the occlusion test takes both depth and camera");
        if (depth.is_none()) {
          py::gil_scoped_release nogil;
          return unwrap(f.filter(cs, sc, ob));
        }
        const camera k = py::cast<camera>(cam);
        return with_depth(depth, depth_scale, [&](const auto& dv) {
          py::gil_scoped_release nogil;
          return unwrap(f.filter(cs, sc, ob, dv, k));
        });
      },
      "candidates"_a, "scene"_a, "object"_a, py::kw_only(), "min_points"_a = 1, "min_object_points"_a = 1,
      "on_invalid"_a = "reject", "cell_m"_a = 0.0, "gripper"_a = py::none(), "depth"_a = py::none(),
      "camera"_a = py::none(), "depth_scale"_a = py::none(), "occlusion"_a = "off",
      "occlusion_margin_m"_a = occlusion_settings{}.margin_m, "occlusion_max_fraction"_a = occlusion_settings{}.max_fraction,
      "occlusion_spacing_m"_a = occlusion_settings{}.sample_spacing_m,
      "The collision filter: scene and object (N, 3) float32, world frame, metres; gripper a dict of "
      "parallel_jaw_gripper fields (metres; unset fields and None = the Franka Panda hand, see panda_gripper()). "
      "on_invalid='reject' (the default, as the pipeline's grasp stage and gvla filter-grasps) marks an invalid "
      "candidate (a bad rotation, wider than the gripper opens, NaN) 'invalid'; 'fail' raises GraspError for it "
      "(index = it). "
      "With depth and camera, the occluded-space test: occlusion 'count_only' counts the gripper-volume samples "
      "more than occlusion_margin_m behind the observed surface (FilterResult.occlusion), "
      "'reject_above_fraction' also rejects ('occluded') a candidate above occlusion_max_fraction of them; "
      "'off' (the default of this call; the pipeline's grasp stage rejects by default) needs neither.");
  m.def("panda_gripper", [] { return gripper_out(parallel_jaw_gripper::panda()); },
        "The Franka Panda hand's dimensions (metres), the default gripper, as a dict.");
  m.def(
      "object_centre",
      [](const py::object& points) {
        const py::array a = as_array(points, "points");
        const double* p = c_contiguous<double>(a, "points", {-1, 3}, "float64", "(N, 3)");
        const auto* v = reinterpret_cast<const Eigen::Vector3d*>(p);
        const Eigen::Vector3d c = unwrap(object_centre(std::span<const Eigen::Vector3d>(v, static_cast<std::size_t>(a.shape(0)))));
        return py::make_tuple(c.x(), c.y(), c.z());
      },
      "points"_a, "Mean of the finite rows of (N, 3) float64; GraspError empty_object when none is finite.");
  m.def(
      "select_nearest_centre",
      [](const py_candidates& c, const filter_result& f, const py::object& centre, double score_weight_m,
         const py::object& cone_axis, double cone_half_angle_rad) {
        selection_settings s;
        s.score_weight_m = score_weight_m;
        if (!cone_axis.is_none()) s.cone = approach_cone{vector3_arg(cone_axis, "cone_axis"), cone_half_angle_rad};
        const grasp_selection g =
            unwrap(select_nearest_centre(std::span<const grasp_candidate>(c.items), f, vector3_arg(centre, "centre"), s));
        py::dict d;
        d["index"] = g.index;
        d["distance_m"] = g.distance_m;
        d["cost"] = g.cost;
        d["considered"] = g.considered;
        d["outside_cone"] = g.outside_cone;
        return d;
      },
      "candidates"_a, "filtered"_a, "centre"_a, py::kw_only(), "score_weight_m"_a = 0.0, "cone_axis"_a = py::none(),
      "cone_half_angle_rad"_a = std::numbers::pi / 6.0,
      "The accepted candidate whose TCP is nearest the object centre (minus score_weight_m per unit of score), "
      "optionally within an approach cone: dict(index, distance_m, cost, considered, outside_cone). Raises "
      "GraspError (no_candidates, size_mismatch, invalid_settings, no_feasible_grasp).");

  // ----- The built-in scene -------------------------------------------------------------
  m.def("synthetic_scene", &render_scene, "kind"_a = "tabletop", py::kw_only(), "width"_a = 640, "height"_a = 480,
        "seed"_a = 42,
        "The built-in synthetic RGB-D scene (gvla::sim::render; deterministic for a seed): dict with rgb "
        "(H, W, 3) uint8, depth (H, W) float32 metres (noisy, 0 = invalid), depth_mm uint16 (scale 1000), labels "
        "uint8 (0 = table, i + 1 = objects[i]), camera (Camera), objects (label, label_id, centre_world, "
        "T_world_object). kind 'tabletop' (four objects on a table) or 'benchmark'.");

  // ----- The pipeline --------------------------------------------------------------------
  m.def(
      "run_pipeline",
      [](const py::object& rgb, const py::object& depth, const camera& cam, const text_param<"instruction">& instruction,
         py::object segmenter, py::object llm, py::object proposer, py::object retriever, py::object refiner,
         py::object locator, py::object predictor, std::optional<double> depth_scale, py::object workspace_lo,
         py::object workspace_hi, bool concurrent_branches, py::object gripper,
         std::optional<size_param<"knowledge_k">> knowledge_k, bool learn,
         std::optional<int_param<int, "refine_iterations">> refine_iterations, bool zoom, bool multimask,
         std::optional<std::string> occlusion) {
        gp::pending_interrupt().reset();
        py::dict report = gp::run_pipeline(rgb, depth, cam, instruction.value,
                                run_args{std::move(segmenter), std::move(llm), std::move(proposer), std::move(retriever),
                                         std::move(refiner), std::move(locator), std::move(predictor), depth_scale,
                                         std::move(workspace_lo), std::move(workspace_hi), concurrent_branches,
                                         std::move(gripper), knowledge_k, learn, refine_iterations, zoom, multimask,
                                         std::move(occlusion)});
        if (auto& stop = gp::pending_interrupt()) {  // Ctrl-C (or sys.exit) in a backend: raised here
          py::error_already_set e = std::move(*stop);
          stop.reset();
          throw e;
        }
        return report;
      },
      "rgb"_a, "depth"_a, "camera"_a, "instruction"_a, py::kw_only(), "segmenter"_a = py::none(), "llm"_a = py::none(),
      "proposer"_a = py::none(), "retriever"_a = py::none(), "refiner"_a = py::none(), "locator"_a = py::none(),
      "predictor"_a = py::none(), "depth_scale"_a = py::none(), "workspace_lo"_a = py::none(),
      "workspace_hi"_a = py::none(), "concurrent_branches"_a = false, "gripper"_a = py::none(),
      "knowledge_k"_a = py::none(), "learn"_a = false, "refine_iterations"_a = py::none(), "zoom"_a = false,
      "multimask"_a = false, "occlusion"_a = py::none(),
      "Runs gvla's pipeline (perceive, lift, retrieve, plan, grasp, assemble [, learn]) on one RGB-D frame with "
      "Python backends, the GIL released in the C++ stages and re-acquired for each backend call. Any backend left "
      "None is gvla's embedded default.\n"
      "Front end, either a segmenter (text -> masks):\n"
      "  segmenter.segment(rgb (H, W, 3) uint8, query str) -> iterable of dict(label, mask (H, W) bool/uint8, "
      "role='target'|'obstacle'|'other', score) or (label, mask[, role[, score]]); None = gvla's colour segmenter;\n"
      "  with a refiner, also segmenter.resegment(rgb, query, clicks [(u, v, positive)], previous_mask (H, W) "
      "uint8 or None) -> one segment;\n"
      "or the paper's point front end (a VLM answering points, a mask predictor such as SAM):\n"
      "  locator.locate_objects(rgb, instruction) -> an ASM answer text (parsed as parse_asm_answer; the first "
      "object is the target) or a list of dict(label, points_n (K, 2) normalised [0, 1] origin bottom-left, "
      "role, negatives_n); with zoom=True also locator.locate(rgb, query) -> (K, 2) normalised points;\n"
      "  predictor.predict(frame dict(rgb, depth_m (H, W) float32 or None, camera or None), prompt "
      "dict(point_coords (K, 2) float64 pixels, point_labels (K,) int32 1/0, box (4,) or None, mask_input (H, W) "
      "uint8 or None, multimask_output bool)) -> (masks (M, H, W) or (H, W), scores (M,)[, ...]), SamPredictor's "
      "names and answer; None = gvla's region-growing predictor (a weight-free baseline);\n"
      "refiner.refine(rgb, query, segment dict(label, role, score, mask), history [(u, v, positive)]) -> "
      "dict(clicks, done) or clicks or None (accept); refine_iterations caps the calls.\n"
      "llm.complete(messages [{'role', 'content'}], options dict) -> str or dict(text, reasoning); None = gvla's "
      "template LLM; learn=True then also judges the run and extracts items (needs a retriever).\n"
      "retriever.retrieve(query, k) -> [item dict with 'score'] and retriever.add(item dict) -> dict(id, action) "
      "or None (e.g. a gvla.KnowledgeBank); None = knowledge off; knowledge_k items are retrieved.\n"
      "proposer.propose(query dict: object_cloud_world, scene_cloud_world, object_points_world, "
      "object_centre_world, camera, target_label, target_mask, target_pixels, depth_m) -> (poses (N, 4, 4) "
      "float64, widths (N,), scores (N,)) or GraspNet rows (N, 17), in proposer.convention ('canonical' default, "
      "'graspnet', 'contact_graspnet') and proposer.frame ('world' default, 'camera'); a candidate that does not "
      "convert is counted invalid. None = gvla's antipodal proposer. occlusion: 'reject_above_fraction' (the "
      "default), 'count_only' or 'off'.\n"
      "concurrent_branches: run the grasp branch on a second thread (the backends then run on two threads, their "
      "Python code serialised by the GIL).\n"
      "An exception raised by a backend becomes that stage's failure in the report (category gvla.backend, code "
      "internal), never a crash. Returns the report as a dict (ok, failed_stage, failure, objects, target, "
      "perception, knowledge, path, grasp, trajectory, learned, timings, warnings).");

  // ----- Text protocols ------------------------------------------------------------------
  py::class_<parse_warning>(m, "ParseWarning", "A tolerated deviation: kind, byte offset, message.")
      .def_property_readonly("kind", [](const parse_warning& w) { return std::string(to_string(w.kind)); })
      .def_readonly("offset", &parse_warning::offset)
      .def_readonly("message", &parse_warning::message)
      .def("__repr__", [](const parse_warning& w) {
        return "ParseWarning(" + std::string(to_string(w.kind)) + " at " + std::to_string(w.offset) + ": " + w.message + ")";
      });
  py::class_<path_step>(m, "PathStep", "A path step: kind 'point' (p_unit in [0, 1]^3) or 'action'.")
      .def_property_readonly("kind", [](const path_step& s) { return s.is_point() ? "point" : "action"; })
      .def_property_readonly("p_unit", [](const path_step& s) { return py::make_tuple(s.p_unit.x(), s.p_unit.y(), s.p_unit.z()); })
      .def_property_readonly("action", [](const path_step& s) -> py::object {
        if (s.is_point()) return py::none();
        return py::str(action_name(s.action));
      })
      .def_readonly("offset", &path_step::offset);
  py::class_<parsed_path>(m, "ParsedPath")
      .def_readonly("steps", &parsed_path::steps)
      .def_readonly("warnings", &parsed_path::warnings)
      .def_property_readonly("block", [](const parsed_path& p) { return py::make_tuple(p.block.begin, p.block.end); })
      .def_property_readonly("points", [](const parsed_path& p) {
        std::vector<double> v;
        for (const auto& s : p.steps)
          if (s.is_point()) v.insert(v.end(), {s.p_unit.x(), s.p_unit.y(), s.p_unit.z()});
        const auto n = static_cast<py::ssize_t>(v.size() / 3);
        const double* d = v.empty() ? nullptr : v.data();
        return owned<double>(std::move(v), d, {n, 3});
      }, "(P, 3) float64: the points only, unit cube");
  const auto path_settings = [](bool strict, std::size_t max_points, std::size_t max_action_run, bool reasoning,
                                std::size_t max_input_bytes, std::size_t max_items) {
    path_parse_settings s;
    s.strict = strict;
    s.form = path_form_arg(max_points, max_action_run, reasoning);
    s.limits.max_input_bytes = max_input_bytes;
    s.limits.max_items = max_items;
    return s;
  };
  m.def(
      "parse_path",
      [path_settings](const text_param<"text">& text, bool strict, size_param<"max_points"> max_points,
                      size_param<"max_action_run"> max_action_run, bool reasoning,
                      size_param<"max_input_bytes"> max_input_bytes, size_param<"max_items"> max_items) {
        return unwrap(parse_path(text.value, path_settings(strict, max_points, max_action_run, reasoning, max_input_bytes, max_items)));
      },
      "text"_a, py::kw_only(), "strict"_a = false, "max_points"_a = 20, "max_action_run"_a = 3, "reasoning"_a = false,
      "max_input_bytes"_a = std::size_t{1} << 20, "max_items"_a = 4096,
      "Parses the planner's <ans>[(x, y, z), <action>Close Gripper</action>, ...]</ans> answer. Lenient by "
      "default (every tolerated deviation is a ParseWarning); strict=True requires the canonical form. Raises "
      "ParseError / PlanningError with the byte offset.");
  m.def(
      "parse_path_json",
      [path_settings](const text_param<"text">& text, bool strict, size_param<"max_points"> max_points,
                      size_param<"max_action_run"> max_action_run) {
        return unwrap(parse_path_json(text.value, path_settings(strict, max_points, max_action_run, false, std::size_t{1} << 20, 4096)));
      },
      "text"_a, py::kw_only(), "strict"_a = false, "max_points"_a = 20, "max_action_run"_a = 3,
      "The JSON twin of parse_path (the answer of path_json_schema).");
  py::class_<asm_object>(m, "AsmObject", "A labelled object: points_n normalised [0, 1], origin bottom-left.")
      .def_readonly("label", &asm_object::label)
      .def_readonly("offset", &asm_object::offset)
      .def_property_readonly("points_n", [](const asm_object& o) {
        py::array_t<double> a({static_cast<py::ssize_t>(o.points_n.size()), py::ssize_t{2}});
        auto r = a.mutable_unchecked<2>();
        for (std::size_t i = 0; i < o.points_n.size(); ++i) {
          r(static_cast<py::ssize_t>(i), 0) = o.points_n[i].x();
          r(static_cast<py::ssize_t>(i), 1) = o.points_n[i].y();
        }
        return a;
      })
      .def(
          "pixels",
          [](const asm_object& o, int_param<int, "width"> width, int_param<int, "height"> height) {
            if (width <= 0 || height <= 0) throw py::value_error("width and height must be positive");
            const auto px = to_pixels(o, width, height);
            py::array_t<double> a({static_cast<py::ssize_t>(px.size()), py::ssize_t{2}});
            auto r = a.mutable_unchecked<2>();
            for (std::size_t i = 0; i < px.size(); ++i) {
              r(static_cast<py::ssize_t>(i), 0) = px[i].x();
              r(static_cast<py::ssize_t>(i), 1) = px[i].y();
            }
            return a;
          },
          "width"_a, "height"_a, "(K, 2) float64 continuous pixel positions (pixel-centre convention)");
  py::class_<asm_answer>(m, "AsmAnswer")
      .def_readonly("objects", &asm_answer::objects)
      .def_readonly("warnings", &asm_answer::warnings)
      .def_property_readonly("block", [](const asm_answer& a) { return py::make_tuple(a.block.begin, a.block.end); });
  m.def(
      "parse_asm_answer",
      [](const text_param<"text">& text, const std::string& coordinates, size_param<"min_points"> min_points, bool strict,
         size_param<"max_input_bytes"> max_input_bytes, size_param<"max_items"> max_items) {
        return unwrap(parse_asm_answer(text.value, asm_options_arg(coordinates, min_points, strict, max_input_bytes, max_items)));
      },
      "text"_a, py::kw_only(), "coordinates"_a = "unit", "min_points"_a = 1, "strict"_a = false,
      "max_input_bytes"_a = std::size_t{1} << 20, "max_items"_a = 4096,
      "Parses the VLM's <ans>[[label, (x, y), ...], ...]</ans> object answer (coordinates 'unit' or "
      "'grid_1000'). Raises ParseError / PerceptionError with the byte offset.");
  m.def(
      "parse_asm_json",
      [](const text_param<"text">& text, const std::string& coordinates, size_param<"min_points"> min_points, bool strict) {
        return unwrap(parse_asm_json(text.value, asm_options_arg(coordinates, min_points, strict, std::size_t{1} << 20, 4096)));
      },
      "text"_a, py::kw_only(), "coordinates"_a = "unit", "min_points"_a = 1, "strict"_a = false,
      "The JSON twin of parse_asm_answer (the answer of asm_json_schema).");
  py::class_<judge_parse>(m, "JudgeParse")
      .def_property_readonly("status", [](const judge_parse& j) { return std::string(to_string(j.verdict.status)); })
      .def_property_readonly("thoughts", [](const judge_parse& j) { return j.verdict.thoughts; })
      .def_readonly("warnings", &judge_parse::warnings);
  m.def(
      "parse_judge",
      [](const text_param<"text">& text, size_param<"max_input_bytes"> max_input_bytes,
         size_param<"max_warnings"> max_warnings) {
        return unwrap(parse_judge(text.value, limits_arg(max_input_bytes, 4096, max_warnings)));
      },
      "text"_a, py::kw_only(), "max_input_bytes"_a = std::size_t{1} << 20, "max_warnings"_a = 256,
      "Parses 'Thoughts: ...' / 'Status: success|failure' (or its JSON twin). Raises ParseError (too_large, "
      "unclosed_block, empty_answer, missing_field, bad_value) with the byte offset.");
  py::class_<extracted_item>(m, "ExtractedItem")
      .def_readonly("title", &extracted_item::title)
      .def_readonly("description", &extracted_item::description)
      .def_readonly("content", &extracted_item::content)
      .def_readonly("offset", &extracted_item::offset);
  py::class_<extraction_parse>(m, "ExtractionParse")
      .def_readonly("items", &extraction_parse::items)
      .def_readonly("warnings", &extraction_parse::warnings);
  m.def(
      "parse_extraction",
      [](const text_param<"text">& text, size_param<"max_items"> max_items, size_param<"max_input_bytes"> max_input_bytes) {
        return unwrap(parse_extraction(text.value, max_items, limits_arg(max_input_bytes, 4096, 256)));
      },
      "text"_a, "max_items"_a = 3, py::kw_only(), "max_input_bytes"_a = std::size_t{1} << 20,
      "Parses '# Memory Item N / ## Title / ## Description / ## Content' blocks. Raises ParseError.");

  // Prompts
  m.def(
      "build_asm_prompt",
      [](const text_param<"quest">& quest, std::optional<std::string> tpl) {
        return unwrap(tpl ? build_asm_prompt(quest.value, *tpl) : build_asm_prompt(quest.value));
      },
      "quest"_a, "template"_a = py::none(),
      "The paper's object-query prompt for the VLM with the task inserted ({quest} in the template). Raises "
      "PerceptionError (empty_query, unknown_placeholder, bad_template, missing_placeholder).");
  m.attr("default_asm_template") = std::string(default_asm_template);
  m.def(
      "build_agent_prompt",
      [](const py::object& objects, const py::object& workspace_lo, const py::object& workspace_hi,
         const text_param<"task">& task, const text_param<"knowledge">& knowledge, size_param<"decimals"> decimals,
         size_param<"max_points_per_object"> max_points_per_object, size_param<"max_points"> max_points,
         const std::string& turn) {
        const std::vector<scene_object> objs = scene_objects_arg(objects);
        const workspace ws =
            unwrap(workspace::create(vector3_arg(workspace_lo, "workspace_lo"), vector3_arg(workspace_hi, "workspace_hi")));
        agent_prompt_settings st;
        st.decimals = decimals;
        st.max_points_per_object = max_points_per_object;
        st.max_points = max_points;
        if (turn == "system")
          st.turn = instruction_turn::system;
        else if (turn == "user")
          st.turn = instruction_turn::user;
        else
          throw py::value_error("turn must be 'system' or 'user', got '" + turn + "'");
        return messages_out(
            unwrap(build_agent_prompt(std::span<const scene_object>(objs), ws, task.value, knowledge.value, st)));
      },
      "objects"_a, "workspace_lo"_a, "workspace_hi"_a, "task"_a, "knowledge"_a = "", py::kw_only(), "decimals"_a = 3,
      "max_points_per_object"_a = 8, "max_points"_a = 20, "turn"_a = "system",
      "The planner's (3DAgent) chat: objects as dicts (label, role='target'|'obstacle'|'other', points_world "
      "(K, 3) float64 metres), normalised to [0, 1]^3 by the workspace box [workspace_lo, workspace_hi] (world, "
      "metres). Raises PlanningError (empty_task, too_few_object_points / non_finite_input with index = the "
      "object, invalid_settings) or CoreError (a bad workspace).");
  m.def(
      "judge_messages",
      [](const text_param<"task">& task, const text_param<"scene_summary">& scene_summary,
         const text_param<"trajectory">& trajectory) {
        return messages_out(judge_messages(episode_arg(task.value, scene_summary.value, trajectory.value)));
      },
      "task"_a, "scene_summary"_a, "trajectory"_a, "The judge's chat: a list of {'role', 'content'} dicts.");
  m.def(
      "extraction_messages",
      [](const text_param<"task">& task, const text_param<"scene_summary">& scene_summary,
         const text_param<"trajectory">& trajectory, const std::string& status, const text_param<"thoughts">& thoughts,
         size_param<"max_items"> max_items) {
        judge_verdict v;
        if (status == "success")
          v.status = outcome::success;
        else if (status == "failure")
          v.status = outcome::failure;
        else
          throw py::value_error("status must be 'success' or 'failure', got '" + status + "'");
        v.thoughts = thoughts.value;
        return messages_out(extraction_messages(episode_arg(task.value, scene_summary.value, trajectory.value), v, max_items));
      },
      "task"_a, "scene_summary"_a, "trajectory"_a, "status"_a, "thoughts"_a, "max_items"_a = 3,
      "The extractor's chat for a judged episode: a list of {'role', 'content'} dicts.");

  // Grammars
  m.def("path_gbnf", [](size_param<"max_points"> max_points, size_param<"max_action_run"> max_action_run, bool reasoning) {
    return path_gbnf(path_form_arg(max_points, max_action_run, reasoning));
  }, py::kw_only(), "max_points"_a = 20, "max_action_run"_a = 3, "reasoning"_a = false,
        "GBNF (llama.cpp) grammar of the canonical path answer.");
  m.def("path_json_gbnf", [](size_param<"max_points"> max_points, size_param<"max_action_run"> max_action_run) {
    return path_json_gbnf(path_form_arg(max_points, max_action_run, false));
  }, py::kw_only(), "max_points"_a = 20, "max_action_run"_a = 3, "GBNF of the JSON path answer.");
  m.def("path_json_schema", [](size_param<"max_points"> max_points, size_param<"max_action_run"> max_action_run) {
    return path_json_schema(path_form_arg(max_points, max_action_run, false)).dump();
  }, py::kw_only(), "max_points"_a = 20, "max_action_run"_a = 3, "JSON Schema (a JSON string) of the JSON path answer.");
  m.def("asm_gbnf", [](size_param<"max_objects"> max_objects, size_param<"min_points"> min_points,
                       size_param<"max_points"> max_points, bool reasoning) {
    return asm_gbnf(asm_form_arg(max_objects, min_points, max_points, reasoning));
  }, py::kw_only(), "max_objects"_a = 64, "min_points"_a = 3, "max_points"_a = 63, "reasoning"_a = false,
        "GBNF grammar of the canonical object answer.");
  m.def("asm_json_gbnf", [](size_param<"max_objects"> max_objects, size_param<"min_points"> min_points,
                            size_param<"max_points"> max_points) {
    return asm_json_gbnf(asm_form_arg(max_objects, min_points, max_points, false));
  }, py::kw_only(), "max_objects"_a = 64, "min_points"_a = 3, "max_points"_a = 63, "GBNF of the JSON object answer.");
  m.def("asm_json_schema", [](size_param<"max_objects"> max_objects, size_param<"min_points"> min_points,
                              size_param<"max_points"> max_points) {
    return asm_json_schema(asm_form_arg(max_objects, min_points, max_points, false)).dump();
  }, py::kw_only(), "max_objects"_a = 64, "min_points"_a = 3, "max_points"_a = 63,
        "JSON Schema (a JSON string) of the JSON object answer.");

  // The parts in their own translation units (after the classes above, which they use).
  gp::bind_io(m);
  gp::bind_services(m);
}
