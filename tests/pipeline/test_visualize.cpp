// SPDX-License-Identifier: Apache-2.0
#include "gvla/pipeline/visualize.hpp"

#include "gvla/backends/color_segmenter.hpp"
#include "gvla/backends/template_llm.hpp"
#include "gvla/geometry/backproject.hpp"
#include "gvla/grasp/antipodal.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

#include <limits>
#include <random>

using namespace gvla;

namespace {

constexpr double nan_v = std::numeric_limits<double>::quiet_NaN();
constexpr double inf_v = std::numeric_limits<double>::infinity();

/// A camera at the world origin looking along world +z (camera frame = world frame).
camera test_camera(int w, int h, double f = 100.0) {
  camera c;
  c.intrinsics = pinhole::create(f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h).value();
  return c;
}

ee_waypoint wp(const Eigen::Vector3d& p, waypoint_kind k = waypoint_kind::path, bool closed = false) {
  ee_waypoint w;
  w.p_world = p;
  w.kind = k;
  w.gripper_closed = closed;
  return w;
}

/// A grasp approaching along world +z (away from the camera), closing along x.
grasp_candidate grasp_at(const Eigen::Vector3d& tcp, double width = 0.04) {
  grasp_candidate g;
  g.T_world_grasp.translation() = tcp;
  g.width_m = width;
  return g;
}

void choose(pipeline_report& r, const grasp_candidate& g) {
  r.grasp.candidates = {g};
  r.grasp.selection = grasp_selection{0, 0.0, 0.0, 1, 0};
}

/// A report full of hostile values: off-image, behind the camera, NaN, inf, huge.
pipeline_report hostile_report() {
  pipeline_report r;
  scene_object o;
  o.role = object_role::target;
  o.points_px = {{-5.0, -5.0}, {1e300, 3.0}, {nan_v, 1.0}, {0.0, inf_v}, {-1e300, -1e300}, {0.2, 0.4}, {1e9, 1e9}};
  r.lifted.objects.push_back(o);
  object_mask s;
  s.mask = image<std::uint8_t>(7, 3, 1);  // not the image size: ignored
  r.perception.segments.push_back(std::move(s));
  trajectory t;
  t.waypoints = {wp({0, 0, -1}), wp({0, 0, 1}, waypoint_kind::close, true), wp({1e300, -1e300, 1}),
                 wp({nan_v, 0, 1}), wp({0, 0, 0}), wp({5, 5, 0.0005}, waypoint_kind::open), wp({-1, 2, -3}),
                 wp({0.01, 0.0, 1e-12}), wp({inf_v, 0, 1})};
  r.trajectory_world = t;
  choose(r, grasp_at({0.0, 0.0, 0.05}));  // the gripper boxes straddle the camera plane
  return r;
}

}  // namespace

TEST_CASE("draw_overlay: output size, copy of the input, empty view gives a grey canvas") {
  image<rgb8> img(5, 4, rgb8{1, 2, 3});
  img(2, 1) = rgb8{9, 8, 7};
  const pipeline_report empty;
  const auto out = draw_overlay(img.view(), test_camera(5, 4), empty);
  REQUIRE(out.width() == 5);
  REQUIRE(out.height() == 4);
  CHECK(out.storage() == img.storage());

  const auto grey = draw_overlay(image_view<rgb8>{}, test_camera(6, 2), empty);
  CHECK(grey.width() == 6);
  CHECK(grey.height() == 2);
  CHECK(grey(5, 1) == rgb8{96, 96, 96});

  // A strided sub-view is copied row by row.
  image<rgb8> big(8, 8, rgb8{0, 0, 0});
  big(3, 2) = rgb8{50, 60, 70};
  const auto sub = draw_overlay(big.view().sub(2, 2, 4, 3), test_camera(4, 3), empty);
  CHECK(sub.width() == 4);
  CHECK(sub(1, 0) == rgb8{50, 60, 70});
}

TEST_CASE("draw_overlay: never writes out of bounds (tiny images, hostile reports)") {
  const pipeline_report r = hostile_report();
  for (const auto& size : std::vector<std::pair<int, int>>{{1, 1}, {2, 1}, {1, 3}, {3, 2}, {16, 9}}) {
    const int w = size.first, h = size.second;  // not a structured binding: CAPTURE is a lambda
    CAPTURE(w);
    CAPTURE(h);
    image<rgb8> img(w, h, rgb8{10, 10, 10});
    overlay_stats st;
    overlay_style style;
    style.point_radius_px = 3.0;
    style.mark_half_px = 50;
    const auto out = draw_overlay(img.view(), test_camera(w, h), r, style, &st);
    CHECK(out.width() == w);
    CHECK(out.height() == h);
    CHECK(st.path_points == 9);
    // behind the camera, on its plane, or non-finite: (0,0,-1), (nan), (0,0,0), (5,5,5e-4), (-1,2,-3), (.01,0,1e-12), (inf)
    CHECK(st.path_points_behind == 7);
    CHECK(st.points_skipped + st.points_drawn == 7);
    CHECK(st.grasp_drawn);
  }
  // A zero-sized canvas (empty view and intrinsics that were never set).
  const auto none = draw_overlay(image_view<rgb8>{}, camera{}, r);
  CHECK(none.empty());
  // Absurd style values are clamped, not trusted.
  image<rgb8> img(4, 4);
  overlay_style s;
  s.point_radius_px = 1e300;
  s.mark_half_px = -7;
  s.mask_alpha = nan_v;
  s.near_plane_m = -1.0;
  const auto out = draw_overlay(img.view(), test_camera(4, 4), r, s);
  CHECK(out.width() == 4);
}

TEST_CASE("draw_overlay: an object point lands on its pixel, with a dark rim and nothing beyond") {
  image<rgb8> img(21, 15, rgb8{0, 0, 0});
  pipeline_report r;
  scene_object o;
  o.role = object_role::obstacle;
  o.points_px = {{10.0, 7.0}};
  r.lifted.objects.push_back(o);
  overlay_style style;
  style.point_radius_px = 0.0;
  overlay_stats st;
  const auto out = draw_overlay(img.view(), test_camera(21, 15), r, style, &st);
  CHECK(out(10, 7) == style.obstacle_colour);
  CHECK(out(11, 7) == rgb8{20, 20, 20});
  CHECK(out(10, 6) == rgb8{20, 20, 20});
  CHECK(out(11, 8) == rgb8{0, 0, 0});  // sqrt(2) > the rim radius 1
  CHECK(out(12, 7) == rgb8{0, 0, 0});
  CHECK(st.points_drawn == 1);

  // Radius 2: the disc is the pixel centres within 2 of the point, 13 pixels.
  style.point_radius_px = 2.0;
  const auto out2 = draw_overlay(img.view(), test_camera(21, 15), r, style);
  int coloured = 0;
  for (int y = 0; y < 15; ++y)
    for (int x = 0; x < 21; ++x) coloured += out2(x, y) == style.obstacle_colour ? 1 : 0;
  CHECK(coloured == 13);
  // A point half off the image is drawn where it overlaps.
  r.lifted.objects[0].points_px = {{-1.0, 0.0}};
  const auto out3 = draw_overlay(img.view(), test_camera(21, 15), r, style, &st);
  CHECK(out3(0, 0) == style.obstacle_colour);
  CHECK(out3(1, 0) == style.obstacle_colour);
  CHECK(out3(2, 0) == rgb8{20, 20, 20});
  CHECK(st.points_drawn == 1);
}

TEST_CASE("draw_overlay: a projected path point lands on the expected pixel") {
  const camera cam = test_camera(41, 31);  // cx = 20, cy = 15, f = 100
  // (0.1, -0.05, 1) projects to u = 100 * 0.1 + 20 = 30, v = 100 * -0.05 + 15 = 10.
  pipeline_report r;
  trajectory t;
  t.waypoints = {wp({0.1, -0.05, 1.0}, waypoint_kind::close, true)};
  r.trajectory_world = t;
  overlay_style style;
  style.mark_half_px = 0;
  image<rgb8> img(41, 31, rgb8{0, 0, 0});
  const auto out = draw_overlay(img.view(), cam, r, style);
  CHECK(out(30, 10) == style.close_colour);
  CHECK(out(31, 10) == rgb8{0, 0, 0});
  CHECK(out(30, 11) == rgb8{0, 0, 0});

  // The same with a camera pose: T_world_camera translated by (1, 2, 3) and the point moved with it.
  camera moved = cam;
  moved.T_world_camera.translation() = Eigen::Vector3d(1, 2, 3);
  r.trajectory_world->waypoints[0].p_world = Eigen::Vector3d(1.1, 1.95, 4.0);
  const auto out2 = draw_overlay(img.view(), moved, r, style);
  CHECK(out2(30, 10) == style.close_colour);

  // An open mark is a hollow square of half side 2.
  style.mark_half_px = 2;
  r.trajectory_world->waypoints[0].kind = waypoint_kind::open;
  const auto out3 = draw_overlay(img.view(), moved, r, style);
  CHECK(out3(28, 8) == style.open_colour);
  CHECK(out3(32, 12) == style.open_colour);
  CHECK(out3(30, 8) == style.open_colour);
  CHECK(out3(30, 10) == rgb8{0, 0, 0});  // hollow
  CHECK(out3(33, 10) == rgb8{0, 0, 0});
}

TEST_CASE("draw_overlay: lines join consecutive points; a line into the camera plane is clipped at the near plane") {
  const camera cam = test_camera(41, 31);
  pipeline_report r;
  trajectory t;
  // From u = 10 to u = 30 on row v = 15 (y = 0).
  t.waypoints = {wp({-0.1, 0.0, 1.0}), wp({0.1, 0.0, 1.0})};
  r.trajectory_world = t;
  overlay_style style;
  image<rgb8> img(41, 31, rgb8{0, 0, 0});
  overlay_stats st;
  const auto out = draw_overlay(img.view(), cam, r, style, &st);
  for (int u = 10; u <= 30; ++u) CHECK(out(u, 15) == style.path_colour);
  CHECK(out(9 - 2, 15) == rgb8{0, 0, 0});
  CHECK(out(20, 14) == rgb8{0, 0, 0});
  CHECK(st.segments_drawn == 1);

  // The second point behind the camera: the segment is clipped at z = near (where it is at
  // x = 0.0998, far right of the image), so the drawn part runs from u = 10 off the right edge.
  r.trajectory_world->waypoints[1].p_world = Eigen::Vector3d(0.3, 0.0, -1.0);
  const auto out2 = draw_overlay(img.view(), cam, r, style, &st);
  CHECK(st.path_points_behind == 1);
  CHECK(st.segments_drawn == 1);
  CHECK(out2(12, 15) == style.path_colour);
  CHECK(out2(40, 15) == style.path_colour);
  // Both points behind: nothing drawn.
  r.trajectory_world->waypoints[0].p_world.z() = -2.0;
  const auto out3 = draw_overlay(img.view(), cam, r, style, &st);
  CHECK(st.segments_drawn == 0);
  CHECK(out3.storage() == img.storage());
}

TEST_CASE("draw_overlay: the planned path is drawn when there is no trajectory, with action marks") {
  const camera cam = test_camera(41, 31);
  pipeline_report r;
  planned_path pp;
  pp.path_world = {world_step{path_step::kind::point, {0.0, 0.0, 1.0}, gripper_action::open_gripper},
                   world_step{path_step::kind::action, {}, gripper_action::grasp},
                   world_step{path_step::kind::point, {0.1, 0.1, 1.0}, gripper_action::open_gripper},
                   world_step{path_step::kind::action, {}, gripper_action::open_gripper}};
  r.plan.path = pp;
  overlay_style style;
  style.mark_half_px = 1;
  image<rgb8> img(41, 31, rgb8{0, 0, 0});
  overlay_stats st;
  const auto out = draw_overlay(img.view(), cam, r, style, &st);
  CHECK(st.path_points == 4);
  CHECK(out(20, 15) == style.close_colour);  // Grasp at the first point: filled
  CHECK(out(29, 24) == style.open_colour);   // Open at (30, 25): hollow ring
  CHECK(out(30, 25) != style.open_colour);
  CHECK(out(25, 20) == style.path_colour);   // on the line between them
}

TEST_CASE("draw_overlay: the chosen grasp's gripper outline is projected; a bad selection is ignored") {
  const camera cam = test_camera(201, 201, 400.0);  // cx = cy = 100
  pipeline_report r;
  const grasp_candidate g = grasp_at({0.0, 0.0, 1.0}, 0.04);
  choose(r, g);
  overlay_style style;
  image<rgb8> img(201, 201, rgb8{0, 0, 0});
  overlay_stats st;
  const auto out = draw_overlay(img.view(), cam, r, style, &st);
  CHECK(st.grasp_drawn);
  // The +x finger's outer fingertip corner: x = 0.02 + 0.01, y = +-0.01, z = 1 (the tip face).
  // u = 400 * 0.03 + 100 = 112, v = 100 -+ 4.
  CHECK(out(112, 96) == style.grasp_colour);
  CHECK(out(112, 104) == style.grasp_colour);
  CHECK(out(112, 100) == style.grasp_colour);  // the vertical edge between them
  CHECK(out(88, 100) == style.grasp_colour);   // the -x finger
  CHECK(out(100, 100) == style.grasp_colour);  // the TCP cross
  CHECK(out(100, 104) == style.grasp_colour);
  CHECK(out(150, 150) == rgb8{0, 0, 0});

  // A selection index past the candidates, or a non-finite pose: nothing drawn, no crash.
  pipeline_report bad = r;
  bad.grasp.selection->index = 7;
  const auto o1 = draw_overlay(img.view(), cam, bad, style, &st);
  CHECK_FALSE(st.grasp_drawn);
  CHECK(o1.storage() == img.storage());
  bad.grasp.selection->index = 0;
  bad.grasp.candidates[0].T_world_grasp.translation().x() = nan_v;
  const auto o2 = draw_overlay(img.view(), cam, bad, style, &st);
  CHECK_FALSE(st.grasp_drawn);
  CHECK(o2.storage() == img.storage());
}

TEST_CASE("draw_overlay: masks are tinted with their role colour") {
  image<rgb8> img(4, 3, rgb8{0, 0, 0});
  pipeline_report r;
  object_mask s;
  s.role = object_role::target;
  s.mask = image<std::uint8_t>(4, 3, 0);
  s.mask(1, 2) = 255;
  r.perception.segments.push_back(std::move(s));
  overlay_style style;
  style.mask_alpha = 0.5;
  style.target_colour = rgb8{200, 100, 50};
  const auto out = draw_overlay(img.view(), test_camera(4, 3), r, style);
  CHECK(out(1, 2) == rgb8{100, 50, 25});
  CHECK(out(0, 2) == rgb8{0, 0, 0});
  style.draw_masks = false;
  CHECK(draw_overlay(img.view(), test_camera(4, 3), r, style).storage() == img.storage());
}

TEST_CASE("scene_cloud_with_overlay: scene colours, path samples on the path, gripper samples on box faces") {
  point_cloud scene;
  scene.xyz = {{0, 0, 0}, {1, 2, 3}, {float(nan_v), 0, 0}, {0.5f, 0.5f, 0.5f}};
  scene.rgb = {{1, 2, 3}, {4, 5, 6}, {7, 8, 9}, {10, 11, 12}};
  scene.pixel_index = {3, 4, 5, 6};

  pipeline_report r;
  trajectory t;
  t.waypoints = {wp({0, 0, 0.3}), wp({0.1, 0, 0.3}), wp({0.1, 0.05, 0.3}, waypoint_kind::close, true)};
  r.trajectory_world = t;
  // A rotated grasp: approach along world -z, closing along world +y.
  grasp_candidate g;
  Eigen::Matrix3d R;
  R.col(2) = Eigen::Vector3d(0, 0, -1);
  R.col(0) = Eigen::Vector3d(0, 1, 0);
  R.col(1) = R.col(2).cross(R.col(0));
  g.T_world_grasp.linear() = R;
  g.T_world_grasp.translation() = Eigen::Vector3d(0.2, -0.1, 0.05);
  g.width_m = 0.05;
  choose(r, g);
  const parallel_jaw_gripper gripper;
  cloud_overlay_style style;
  const auto out = scene_cloud_with_overlay(scene, r, gripper, style);
  REQUIRE(out.consistent());
  REQUIRE(out.has_rgb());
  REQUIRE(out.has_pixel_index());
  // Scene: the NaN point dropped, colours and pixel indices kept.
  CHECK(out.xyz[0] == scene.xyz[0]);
  CHECK(out.rgb[1] == rgb8{4, 5, 6});
  CHECK(out.xyz[2] == scene.xyz[3]);
  CHECK(out.pixel_index[2] == 6u);

  // Path: 0.1 m / 3 mm -> 34 samples, 0.05 m -> 17, then the last waypoint itself.
  std::size_t path_n = 0, grip_n = 0;
  for (std::size_t i = 3; i < out.size(); ++i) {
    CHECK(out.pixel_index[i] == no_pixel);
    if (out.rgb[i] == style.path_colour) {
      ++path_n;
      const Eigen::Vector3f p = out.xyz[i];
      const bool on_first = std::abs(p.y()) < 1e-6f && p.x() >= -1e-6f && p.x() <= 0.1f + 1e-6f;
      const bool on_second = std::abs(p.x() - 0.1f) < 1e-6f && p.y() >= -1e-6f && p.y() <= 0.05f + 1e-6f;
      CHECK((on_first || on_second));
      CHECK(std::abs(p.z() - 0.3f) < 1e-6f);
    } else {
      CHECK(out.rgb[i] == style.gripper_colour);
      ++grip_n;
    }
  }
  CHECK(path_n == 34 + 17 + 1);

  // Brute force: every gripper sample, back in the grasp frame, lies on a face of a box
  // (inside the closed box and on at least one face plane), and each box face is covered.
  const auto boxes = gripper.boxes(g.width_m);
  const Eigen::Isometry3d T_grasp_world = g.T_world_grasp.inverse();
  std::size_t expected = 0;
  for (const auto& b : boxes) {
    auto n = [&](double side) { return static_cast<std::size_t>(std::llround(side / style.gripper_step_m)) + 1; };
    const Eigen::Vector3d s = 2.0 * b.half_extents_m;
    expected += 2 * (n(s.y()) * n(s.z()) + n(s.z()) * n(s.x()) + n(s.x()) * n(s.y()));
  }
  CHECK(grip_n == expected);
  std::vector<std::size_t> per_box(boxes.size(), 0);
  for (std::size_t i = 3; i < out.size(); ++i) {
    if (out.rgb[i] != style.gripper_colour) continue;
    const Eigen::Vector3d q = T_grasp_world * out.xyz[i].cast<double>();
    bool on_some = false;
    for (std::size_t k = 0; k < boxes.size(); ++k) {
      const Eigen::Vector3d d = (q - boxes[k].centre_grasp).cwiseAbs() - boxes[k].half_extents_m;
      if (d.maxCoeff() <= 1e-6 && d.maxCoeff() >= -1e-6) {
        on_some = true;
        ++per_box[k];
        break;
      }
    }
    CHECK(on_some);
  }
  for (const auto c : per_box) CHECK(c > 0);
  // The gripper sits at the grasp: the +x finger's outer tip corner (w/2 + wf, hf/2, 0) in the
  // grasp frame is a sample (face grids include their corners).
  const Eigen::Vector3d tip = g.T_world_grasp * Eigen::Vector3d(0.025 + 0.01, 0.01, 0.0);
  double nearest = inf_v;
  for (std::size_t i = 3; i < out.size(); ++i)
    if (out.rgb[i] == style.gripper_colour) nearest = std::min(nearest, (out.xyz[i].cast<double>() - tip).norm());
  CHECK(nearest < 1e-6);
}

TEST_CASE("scene_cloud_with_overlay: grey scene without RGB, no grasp, hostile path and styles") {
  point_cloud scene;
  scene.xyz = {{0, 0, 1}, {0, 1, 1}};
  pipeline_report r = hostile_report();
  r.grasp.selection->index = 3;  // out of range: no gripper
  cloud_overlay_style style;
  style.path_step_m = -1.0;  // falls back to 3 mm
  style.max_samples_per_segment = 1000;
  const auto out = scene_cloud_with_overlay(scene, r, parallel_jaw_gripper{}, style);
  REQUIRE(out.consistent());
  CHECK_FALSE(out.has_pixel_index());
  CHECK(out.rgb[0] == style.scene_grey);
  CHECK(out.rgb[1] == style.scene_grey);
  for (const auto& p : out.xyz) CHECK(p.allFinite());
  for (std::size_t i = 2; i < out.size(); ++i) CHECK(out.rgb[i] == style.path_colour);
  // The 1e300 segments are capped at 1000 samples each; non-finite waypoints are skipped.
  CHECK(out.size() < 2 + 9 * 1000);

  // A width beyond the gripper's opening, or an invalid gripper: no gripper points.
  pipeline_report wide;
  choose(wide, grasp_at({0, 0, 1}, 0.5));
  CHECK(scene_cloud_with_overlay(scene, wide, parallel_jaw_gripper{}).size() == 2);
  pipeline_report ok;
  choose(ok, grasp_at({0, 0, 1}, 0.04));
  parallel_jaw_gripper broken;
  broken.finger_length_m = nan_v;
  CHECK(scene_cloud_with_overlay(scene, ok, broken).size() == 2);
  CHECK(scene_cloud_with_overlay(scene, ok, parallel_jaw_gripper{}).size() > 2);
}

TEST_CASE("visualize: the default pipeline's run on the built-in scene") {
  const sim::scene s = sim::render(sim::scene_config::tabletop(320, 240, 42));
  const rgbd_view<float> frame{s.rgb.view(), s.depth_view_m(), s.cam};
  pipeline<color_segmenter, template_llm> p;
  p.settings.plan.workspace_world = s.suggested_workspace();
  const auto r = p.run(frame, "pick up the green block and put it on the red mat");
  INFO((r.failure ? r.failure->what() : std::string("ok")));
  REQUIRE(r.ok());
  overlay_style style;
  style.gripper = p.settings.grasp.gripper;
  style.mask_alpha = 0.0;
  overlay_stats st;
  const auto img = draw_overlay(frame.rgb, frame.cam, r, style, &st);
  CHECK(st.grasp_drawn);
  CHECK(st.points_drawn > 0);
  CHECK(st.path_points_behind == 0);
  CHECK(st.segments_drawn + 1 >= r.trajectory_world->waypoints.size() - 3);
  // The mat's points are drawn in the "other" colour where no later layer covers them:
  // at least one of its pixels keeps it.
  bool mat_seen = false;
  for (const auto& o : r.lifted.objects)
    if (o.role == object_role::other)
      for (const auto& px : o.points_px) {
        const int x = static_cast<int>(std::floor(px.x() + 0.5)), y = static_cast<int>(std::floor(px.y() + 0.5));
        mat_seen = mat_seen || img(x, y) == style.other_colour;
      }
  CHECK(mat_seen);

  auto cloud = backproject(frame.depth, frame.rgb, frame.cam, {.frame = cloud_frame::world});
  REQUIRE(cloud);
  const auto c = scene_cloud_with_overlay(*cloud, r, p.settings.grasp.gripper);
  const auto chosen = r.grasp.chosen();
  REQUIRE(chosen);
  std::size_t near_tcp = 0;
  for (std::size_t i = cloud->size(); i < c.size(); ++i)
    if (c.rgb[i] == cloud_overlay_style{}.gripper_colour && (c.xyz[i].cast<double>() - chosen->tcp_world()).norm() < 0.12)
      ++near_tcp;
  CHECK(near_tcp > 100);
}
