// SPDX-License-Identifier: Apache-2.0
#include "gvla/grasp/occlusion.hpp"
#include "gvla/grasp/collision_filter.hpp"

#include "grasp/grasp_test_util.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <cstdint>
#include <limits>
#include <random>
#include <vector>

using namespace gvla;

namespace {

// Camera at the world origin looking along +z (T_world_camera = identity), a flat wall at 1 m.
struct wall {
  camera cam;
  image<float> depth;
  wall(float d = 1.0f) : depth(64, 48, d) {
    cam.intrinsics = pinhole::create(57.6, 57.6, 31.5, 23.5, 64, 48).value();
  }
};

// Approach +z (away from the camera), closing +x; TCP at z = tcp_z on the optical axis.
grasp_candidate into_wall(double tcp_z, double width = 0.04) {
  return test::make_candidate(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, tcp_z), width);
}

}  // namespace

TEST_CASE("occluded samples: hand-computed counts for a gripper pushed 5 cm into a wall") {
  const wall w;
  const parallel_jaw_gripper g;  // spacing 5 mm: finger 2 x 4 x 12, palm 12 x 4 x 2, corridor 12 x 4 x 6 cells
  const occlusion_settings s;    // margin 1 cm
  const occlusion_count n = count_occluded(into_wall(1.05), g, depth_view<float>(w.depth.view()), w.cam, s);
  // Finger sample z = 0.9925 + 0.005 k (k = 0..11); occluded when z > 1.01: k = 4..11, 8 of 12 layers.
  CHECK(n.samples == 2 * 96 + 96 + 288);
  CHECK(n.occluded == 2 * 2 * 4 * 8);
  CHECK(n.unobserved == 0);
  CHECK(n.outside == 0);
  CHECK(n.fraction() == doctest::Approx(128.0 / 576.0));

  // In front of the wall: nothing occluded.
  CHECK(count_occluded(into_wall(0.99), g, depth_view<float>(w.depth.view()), w.cam, s).occluded == 0);

  // uint16 millimetres give the same counts.
  image<std::uint16_t> mm(64, 48, 1000);
  const occlusion_count n16 = count_occluded(into_wall(1.05), g, depth_view<std::uint16_t>(mm.view(), 1000.0f), w.cam, s);
  CHECK(n16.occluded == n.occluded);
  CHECK(n16.samples == n.samples);
}

TEST_CASE("unobserved and outside samples are counted apart") {
  wall w(0.0f);  // no valid depth anywhere
  const parallel_jaw_gripper g;
  const occlusion_settings s;
  const occlusion_count n = count_occluded(into_wall(1.05), g, depth_view<float>(w.depth.view()), w.cam, s);
  CHECK(n.unobserved == n.samples);
  CHECK(n.occluded == 0);
  // Behind the camera.
  const wall w2;
  const occlusion_count b = count_occluded(into_wall(-0.5), g, depth_view<float>(w2.depth.view()), w2.cam, s);
  CHECK(b.outside == b.samples);
  // Far off to the side: off the image.
  grasp_candidate side = into_wall(1.05);
  side.T_world_grasp.translation().x() = 5.0;
  CHECK(count_occluded(side, g, depth_view<float>(w2.depth.view()), w2.cam, s).outside == b.samples);
}

TEST_CASE("filter policies: off, count_only, reject_above_fraction") {
  const wall w;
  const std::vector<grasp_candidate> cs{into_wall(1.05), into_wall(0.99)};
  const std::vector<Eigen::Vector3f> scene{Eigen::Vector3f(1.0f, 1.0f, 0.3f)};  // touches nothing
  const std::vector<Eigen::Vector3f> object{Eigen::Vector3f(0, 0, 1.02f), Eigen::Vector3f(0, 0, 0.96f)};
  const depth_view<float> d(w.depth.view());
  grasp_filter<> f;
  f.settings.occlusion.policy = occlusion_policy::count_only;
  auto r = f.filter(std::span<const grasp_candidate>(cs), scene, object, d, w.cam);
  REQUIRE(r);
  CHECK(r->counts.accepted == 2);
  REQUIRE(r->occlusion.size() == 2);
  CHECK(r->occlusion[0].occluded == 128);
  CHECK(r->occlusion[1].occluded == 0);

  f.settings.occlusion.policy = occlusion_policy::reject_above_fraction;
  f.settings.occlusion.max_fraction = 0.2;
  r = f.filter(std::span<const grasp_candidate>(cs), scene, object, d, w.cam);
  REQUIRE(r);
  CHECK(r->reasons[0] == rejection_reason::occluded);
  CHECK(r->reasons[1] == rejection_reason::none);
  CHECK(r->counts.occluded == 1);

  f.settings.occlusion.max_fraction = 0.25;
  r = f.filter(std::span<const grasp_candidate>(cs), scene, object, d, w.cam);
  REQUIRE(r);
  CHECK(r->counts.accepted == 2);

  f.settings.occlusion.policy = occlusion_policy::off;
  r = f.filter(std::span<const grasp_candidate>(cs), scene, object, d, w.cam);
  REQUIRE(r);
  CHECK(r->occlusion.empty());

  // Depth of another size than the intrinsics.
  image<float> small(32, 24, 1.0f);
  CHECK(f.filter(std::span<const grasp_candidate>(cs), scene, object, depth_view<float>(small.view()), w.cam)
            .error()
            .code == grasp_errc::size_mismatch);
}

TEST_CASE("fingers sunk below the visible top face of the rendered box are occluded; a grasp above it is not") {
  // A box seen from above-front: a top-down grasp whose fingers reach down the far side
  // passes behind the visible top face; the same grasp lifted above the box does not.
  const sim::scene s = sim::render(sim::scene_config::benchmark(320, 240, 5));
  const Eigen::Vector3d top = s.object_centre(0) + Eigen::Vector3d(0, 0, s.config.objects[0].size.z() / 2.0);
  Eigen::Matrix3d R;  // approach -z, closing along the box yaw
  const Eigen::Vector3d closing = s.T_world_object(0).linear().col(1);
  R.col(0) = closing;
  R.col(2) = Eigen::Vector3d(0, 0, -1);
  R.col(1) = R.col(2).cross(R.col(0));
  const occlusion_settings os;
  const parallel_jaw_gripper g;
  const auto inside = test::make_candidate(R, top - Eigen::Vector3d(0, 0, 0.06), 0.05);
  const auto above = test::make_candidate(R, top + Eigen::Vector3d(0, 0, 0.02), 0.05);
  const occlusion_count a = count_occluded(inside, g, s.depth_view_m(), s.cam, os);
  const occlusion_count b = count_occluded(above, g, s.depth_view_m(), s.cam, os);
  CHECK(a.occluded > 100);  // most of the 2 x 96 finger samples (all but the top centimetre, the margin)
  CHECK(a.occluded <= 192);
  CHECK(b.occluded == 0);
}

TEST_CASE("occlusion settings validation") {
  auto code = [](occlusion_settings s) { return s.validate().error().code; };
  occlusion_settings s;
  CHECK(s.validate());
  s.margin_m = -0.001;
  CHECK(code(s) == grasp_errc::invalid_settings);
  s = {};
  s.max_fraction = 1.5;
  CHECK(code(s) == grasp_errc::invalid_settings);
  s = {};
  s.max_fraction = std::nan("");
  CHECK(code(s) == grasp_errc::invalid_settings);
  s = {};
  s.sample_spacing_m = 0.0;
  CHECK(code(s) == grasp_errc::invalid_settings);
  s = {};
  s.max_samples_per_axis = 0;
  CHECK(code(s) == grasp_errc::invalid_settings);
}

TEST_CASE("occlusion_settings::validate: every field names itself") {
  using gvla::test::check_setting_error;
  constexpr auto bad = grasp_errc::invalid_settings;
  for (auto p : {occlusion_policy::off, occlusion_policy::count_only, occlusion_policy::reject_above_fraction})
    CHECK(occlusion_settings{.policy = p}.validate());
  occlusion_settings s;
  std::string field;
  SUBCASE("policy") {
    field = "occlusion_settings::policy";
    s.policy = static_cast<occlusion_policy>(3);
  }
  SUBCASE("margin_m") {
    field = "occlusion_settings::margin_m";
    s.margin_m = std::numeric_limits<double>::infinity();
  }
  SUBCASE("max_fraction") {
    field = "occlusion_settings::max_fraction";
    s.max_fraction = -0.1;
  }
  SUBCASE("sample_spacing_m") {
    field = "occlusion_settings::sample_spacing_m";
    s.sample_spacing_m = std::nan("");
  }
  SUBCASE("max_samples_per_axis") {
    field = "occlusion_settings::max_samples_per_axis";
    s.max_samples_per_axis = 0;
  }
  check_setting_error(s.validate(), bad, field);
  // The filter is the function that takes them (count_occluded has validate() as a precondition).
  filter_settings f;
  f.occlusion = s;
  check_setting_error(f.validate(), bad, "filter_settings::occlusion: " + field);
}

TEST_CASE("count_occluded: every vector row kernel gives the portable kernel's counts, sample for sample") {
  // Random candidates about a random depth image (float metres at scale 1 and at another
  // scale, the same metres in a view with padded rows, uint16 with zeros), samples off the
  // image, behind the camera, on invalid pixels (0, NaN, infinity, negative) and at exact
  // pixel and margin boundaries.
  std::mt19937 rng{23};
  std::uniform_real_distribution<float> dz(0.3f, 1.5f);
  std::uniform_int_distribution<int> kind(0, 19);
  const int W = 97, H = 61;
  camera cam;
  cam.intrinsics = pinhole::create(80.0, 82.0, 48.0, 30.0, W, H).value();
  image<float> metres(W, H, 0.0f);
  image<std::uint16_t> mm(W, H, 0);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const int k = kind(rng);
      const float d = k == 0 ? 0.0f : k == 1 ? nan : k == 2 ? inf : k == 3 ? -0.5f : dz(rng);
      metres(x, y) = d;
      mm(x, y) = (d > 0.0f && d < inf) ? static_cast<std::uint16_t>(d * 1000.0f) : std::uint16_t{0};
    }
  // A block of whole millimetres: samples 1 cm behind fall on the margin exactly.
  for (int y = 20; y < 40; ++y)
    for (int x = 30; x < 60; ++x) {
      metres(x, y) = 0.5f;
      mm(x, y) = 500;
    }
  // The same metres in rows of W + 5 pixels; the padding holds a depth a wrong stride would see.
  image<float> padded(W + 5, H, 0.2f);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) padded(x, y) = metres(x, y);
  const image_view<float> padded_view(padded.data(), W, H, std::ptrdiff_t{W + 5} * std::ptrdiff_t{sizeof(float)});
  const parallel_jaw_gripper g;
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::size_t any_occluded = 0, any_outside = 0, any_unobserved = 0;
  for (int t = 0; t < 300; ++t) {
    CAPTURE(t);
    const Eigen::Vector3d tcp(0.4 * u(rng), 0.3 * u(rng), t % 7 == 0 ? 0.02 * u(rng) : 0.55 + 0.5 * u(rng));
    const grasp_candidate c = test::make_candidate(test::random_rotation(rng), tcp, 0.04 + 0.03 * u(rng));
    occlusion_settings s;
    s.sample_spacing_m = t % 3 == 0 ? 0.004 : 0.005;
    if (t % 5 == 0) s.margin_m = 0.0;
    for (int which = 0; which < 4; ++which) {
      CAPTURE(which);
      // Every vector kernel the CPU has (AVX2, and AVX-512 as `best` where present) against
      // the portable one.
      for (const auto kernel : {detail::occlusion_kernel::avx2, detail::occlusion_kernel::best}) {
        CAPTURE(static_cast<int>(kernel));
        occlusion_count a, b;
        if (which == 0) {
          const depth_view<float> d(metres.view());
          a = detail::count_occluded_with(c, g, d, cam, s, detail::occlusion_kernel::portable);
          b = detail::count_occluded_with(c, g, d, cam, s, kernel);
        } else if (which == 1) {
          const depth_view<float> d(metres.view(), 2.0f);
          a = detail::count_occluded_with(c, g, d, cam, s, detail::occlusion_kernel::portable);
          b = detail::count_occluded_with(c, g, d, cam, s, kernel);
        } else if (which == 2) {
          const depth_view<float> d(padded_view);
          a = detail::count_occluded_with(c, g, d, cam, s, detail::occlusion_kernel::portable);
          b = detail::count_occluded_with(c, g, d, cam, s, kernel);
        } else {
          const depth_view<std::uint16_t> d(mm.view(), 1000.0f);
          a = detail::count_occluded_with(c, g, d, cam, s, detail::occlusion_kernel::portable);
          b = detail::count_occluded_with(c, g, d, cam, s, kernel);
        }
        CHECK(a.samples == b.samples);
        CHECK(a.outside == b.outside);
        CHECK(a.unobserved == b.unobserved);
        CHECK(a.occluded == b.occluded);
        any_occluded += a.occluded;
        any_outside += a.outside;
        any_unobserved += a.unobserved;
      }
    }
  }
  CHECK(any_occluded > 0);
  CHECK(any_outside > 0);
  CHECK(any_unobserved > 0);
}
