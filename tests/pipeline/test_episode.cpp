// SPDX-License-Identifier: Apache-2.0
#include "gvla/pipeline/episode.hpp"

#include <doctest/doctest.h>

#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <thread>

#include <sys/wait.h>
#include <unistd.h>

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

TEST_CASE("dataset: parallel writer processes and SIGKILLs leave an index of exactly the complete episodes") {
  const auto dir = temp_dir("procs");
  constexpr int writers = 4, per = 6, rounds = 4;
  std::mt19937 rng{42};
  std::uniform_int_distribution<int> delay_us(2000, 40000);
  std::set<std::string> acknowledged;
  int killed = 0;
  for (int round = 0; round < rounds; ++round) {
    int fds[2];
    REQUIRE(::pipe(fds) == 0);
    std::vector<pid_t> pids;
    for (int c = 0; c < writers; ++c) {
      const pid_t pid = ::fork();
      REQUIRE(pid >= 0);
      if (pid == 0) {
        ::close(fds[0]);
        auto w = dataset_writer::open(dir);
        if (!w) ::_exit(3);
        for (int i = 0; i < per; ++i) {
          demonstration d = sample(i);
          char id[48];
          std::snprintf(id, sizeof id, "r%d-w%d-%02d", round, c, i);
          if (c % 2 == 0) d.id = id;  // half the writers let the writer name the episode
          auto name = (*w)->add(std::move(d));
          if (!name) ::_exit(4);
          char rec[48] = {};
          std::snprintf(rec, sizeof rec, "%s", c % 2 == 0 ? id : name->substr(0, 14).c_str());
          if (::write(fds[1], rec, sizeof rec) != static_cast<ssize_t>(sizeof rec)) ::_exit(5);
        }
        ::_exit(0);
      }
      pids.push_back(pid);
    }
    ::close(fds[1]);
    // Kill two of the writers at random moments; the others finish.
    ::usleep(static_cast<useconds_t>(delay_us(rng)));
    ::kill(pids[static_cast<std::size_t>(round % writers)], SIGKILL);
    ::usleep(static_cast<useconds_t>(delay_us(rng)));
    ::kill(pids[static_cast<std::size_t>((round + 1) % writers)], SIGKILL);
    for (pid_t pid : pids) {
      int status = 0;
      ::waitpid(pid, &status, 0);
      if (WIFSIGNALED(status)) ++killed;
      else CHECK((WIFEXITED(status) && WEXITSTATUS(status) == 0));
    }
    char rec[48];
    while (::read(fds[0], rec, sizeof rec) == static_cast<ssize_t>(sizeof rec)) acknowledged.insert(std::string(rec, strnlen(rec, 48)));
    ::close(fds[0]);
  }
  MESSAGE("episodes acknowledged: " << acknowledged.size() << ", writers killed: " << killed);
  CHECK(acknowledged.size() >= static_cast<std::size_t>(rounds * (writers - 2) * per));
  auto all = load_dataset(dir);  // every entry loads: complete files only
  REQUIRE(all.has_value());
  std::ifstream in(dir / "index.json");
  const auto index = nlohmann::json::parse(in);
  REQUIRE(index["episodes"].size() == all->size());
  std::set<std::string> files, ids;
  for (std::size_t i = 0; i < all->size(); ++i) {
    const auto& e = index["episodes"][i];
    CHECK(files.insert(e["file"].get<std::string>()).second);  // each entry its own file
    CHECK(ids.insert((*all)[i].id).second);                    // no episode twice
    CHECK(e["id"].get<std::string>() == (*all)[i].id);         // the entry points at its own episode
  }
  std::size_t missing = 0;
  for (const auto& id : acknowledged) missing += ids.count(id) ? 0 : 1;
  CHECK(missing == 0);  // every completed add is listed
  // Temporary files of the killed writers are removed by the next open.
  REQUIRE(dataset_writer::open(dir).has_value());
  for (const auto& f : std::filesystem::directory_iterator(dir))
    CHECK(f.path().extension() != ".tmp");
  std::filesystem::remove_all(dir);
}

TEST_CASE("dataset: hostile index and episode files are coded errors, not crashes") {
  const auto dir = temp_dir("hostile");
  std::filesystem::create_directories(dir);
  const std::string deep = std::string(200000, '[') + std::string(200000, ']');
  std::ofstream(dir / "index.json") << R"({"format":"gvla.dataset","version":1,"episodes":)" << deep << "}";
  CHECK(dataset_writer::open(dir).error().code == core_errc::too_large);
  CHECK(load_dataset(dir).error().code == core_errc::too_large);
  std::ofstream(dir / "index.json", std::ios::trunc) << R"({"format":"gvla.dataset","version":1,"episodes":[{"file":"e.json"}]})";
  std::ofstream(dir / "e.json") << deep;
  const auto e = load_dataset(dir);
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().code == core_errc::too_large);
  CHECK(e.error().index == std::optional<std::size_t>(0));
  std::ofstream(dir / "e.json", std::ios::trunc) << R"({"format": "gvla.episode", "version": 1, "id": "x" )";
  CHECK(load_demonstration(dir / "e.json").error().code == core_errc::bad_format);
  CHECK(load_demonstration(dir / "e.json").error().offset.has_value());
  CHECK(load_demonstration(dir).error().code == core_errc::io_error);  // a directory is not an episode
  std::filesystem::remove_all(dir);
}

TEST_CASE("dataset index: a format field that is not a string is bad_format, not an exception") {
  for (const char* text : {R"({"format":1,"episodes":[]})", R"({"format":["gvla.dataset"],"episodes":[]})",
                           R"({"format":null,"episodes":[{"outcome":"success","waypoints":2}]})", R"([1,2])", R"("x")"}) {
    INFO(text);
    auto e = detail::index_entries(text, "index");
    REQUIRE_FALSE(e.has_value());
    CHECK(e.error().code == core_errc::bad_format);
  }
  auto ok = detail::index_entries(R"({"format":"gvla.dataset","episodes":[]})", "index");
  REQUIRE(ok.has_value());
  CHECK(ok->is_array());
}
