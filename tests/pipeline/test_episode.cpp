// SPDX-License-Identifier: Apache-2.0
#include "gvla/pipeline/episode.hpp"

#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <thread>

using namespace gvla;

namespace {

std::filesystem::path temp_dir(const char* name) {
  auto p = std::filesystem::temp_directory_path() / (std::string("gvla_episode_") + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  return p;
}

demonstration sample(int n) {
  demonstration d;
  d.instruction = "pick up the green block " + std::to_string(n);
  d.cam.intrinsics = pinhole::create(500, 501, 319.5, 239.5, 640, 480).value();
  d.cam.T_world_camera.translation() = Eigen::Vector3d(0.1, -0.2, 0.9);
  d.cam.T_world_camera.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()).toRotationMatrix();
  scene_object o;
  o.label = "green block";
  o.role = object_role::target;
  o.points_px = {{10.5, 20.25}, {11, 21}, {12, 22}};
  o.points_world = {{0.1, 0.2, 0.03}, {0.11, 0.2, 0.03}, {0.1, 0.21, 0.05}};
  d.objects.push_back(o);
  d.waypoints.push_back({{0.1, 0.2, 0.2}, Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d(1, 2, 3).normalized())), false,
                         waypoint_kind::pre_grasp, 0});
  d.waypoints.push_back({{0.1, 0.2, 0.05}, Eigen::Quaterniond::Identity(), true, waypoint_kind::close, 1});
  d.outcome = episode_outcome::success;
  d.outcome_reason = "placed";
  d.seed = 7;
  return d;
}

}  // namespace

TEST_CASE("episode: JSON round trip is exact") {
  const demonstration d = sample(1);
  auto back = demonstration_from_json(to_json(d));
  REQUIRE(back.has_value());
  CHECK(back->instruction == d.instruction);
  CHECK(back->cam.intrinsics.fy == 501);
  CHECK(back->cam.T_world_camera.matrix().isApprox(d.cam.T_world_camera.matrix(), 1e-15));
  REQUIRE(back->objects.size() == 1);
  CHECK(back->objects[0].points_world == d.objects[0].points_world);
  CHECK(back->objects[0].points_px == d.objects[0].points_px);
  CHECK(back->objects[0].role == object_role::target);
  REQUIRE(back->waypoints.size() == 2);
  CHECK(back->waypoints[0].p_world == d.waypoints[0].p_world);
  CHECK(back->waypoints[0].q_world_tcp.isApprox(d.waypoints[0].q_world_tcp, 1e-15));
  CHECK(back->waypoints[1].gripper_closed);
  CHECK(back->waypoints[1].kind == waypoint_kind::close);
  CHECK(back->outcome == episode_outcome::success);
  CHECK(back->seed == std::optional<std::uint64_t>(7));
}

TEST_CASE("episode: every malformed document is bad_format") {
  const nlohmann::json good = to_json(sample(1));
  auto mutate = [&](auto f) {
    nlohmann::json j = good;
    f(j);
    return demonstration_from_json(j);
  };
  const std::vector<std::function<void(nlohmann::json&)>> cases{
      [](nlohmann::json& j) { j["format"] = "other"; },
      [](nlohmann::json& j) { j["version"] = 2; },
      [](nlohmann::json& j) { j.erase("instruction"); },
      [](nlohmann::json& j) { j["camera"]["fx"] = -1; },
      [](nlohmann::json& j) { j["camera"].erase("cy"); },
      [](nlohmann::json& j) { j["camera"]["T_world_camera"][0][0] = 2.0; },
      [](nlohmann::json& j) { j["camera"]["T_world_camera"].erase(3); },
      [](nlohmann::json& j) { j["outcome"] = "maybe"; },
      [](nlohmann::json& j) { j["waypoints"][1]["q_world_tcp"] = {2, 0, 0, 0}; },
      [](nlohmann::json& j) { j["waypoints"][0]["p_world"] = {1, 2}; },
      [](nlohmann::json& j) { j["waypoints"][0]["gripper"] = "half"; },
      [](nlohmann::json& j) { j["waypoints"][0]["kind"] = "teleport"; },
      [](nlohmann::json& j) { j["objects"][0]["points_world"][0] = {1, "x", 3}; },
      [](nlohmann::json& j) { j["objects"][0].erase("label"); },
      [](nlohmann::json& j) { j.erase("waypoints"); },
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    auto r = mutate(cases[i]);
    CAPTURE(i);
    REQUIRE_FALSE(r.has_value());
    CHECK(r.error().code == core_errc::bad_format);
  }
  CHECK(mutate([](nlohmann::json& j) { j["waypoints"][1]["q_world_tcp"] = {2, 0, 0, 0}; }).error().index ==
        std::optional<std::size_t>(1));
}

TEST_CASE("episode: files, truncation, and a dataset directory written from threads") {
  const auto dir = temp_dir("ds");
  auto w = dataset_writer::open(dir);
  REQUIRE(w.has_value());
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      for (int k = 0; k < 5; ++k) REQUIRE((*w)->add(sample(t * 10 + k)).has_value());
    });
  for (auto& t : threads) t.join();
  CHECK((*w)->size() == 20);
  auto all = load_dataset(dir);
  REQUIRE(all.has_value());
  CHECK(all->size() == 20);
  // Reopening extends the index.
  auto w2 = dataset_writer::open(dir);
  REQUIRE(w2.has_value());
  REQUIRE((*w2)->add(sample(99)).has_value());
  CHECK(load_dataset(dir)->size() == 21);

  // A truncated episode file is bad_format, and the dataset load names the entry.
  const auto f = dir / "episode_000003.json";
  const auto size = std::filesystem::file_size(f);
  std::filesystem::resize_file(f, size / 2);
  CHECK(load_demonstration(f).error().code == core_errc::bad_format);
  auto broken = load_dataset(dir);
  REQUIRE_FALSE(broken.has_value());
  CHECK(broken.error().index == std::optional<std::size_t>(3));
  CHECK(load_demonstration(dir / "missing.json").error().code == core_errc::io_error);
  {
    std::ofstream(dir / "index.json") << "{not json";
  }
  CHECK(dataset_writer::open(dir).error().code == core_errc::bad_format);
  CHECK(load_dataset(dir).error().code == core_errc::bad_format);
  std::filesystem::remove_all(dir);
}
