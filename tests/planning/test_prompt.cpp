// SPDX-License-Identifier: Apache-2.0
#include "gvla/planning/prompt.hpp"

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <limits>

namespace {

gvla::scene_object make_object(std::string label, gvla::object_role role, std::vector<Eigen::Vector3d> pts) {
  gvla::scene_object o;
  o.label = std::move(label);
  o.role = role;
  o.points_world = std::move(pts);
  return o;
}

gvla::workspace unit_ws() { return *gvla::workspace::create({0, 0, 0}, {2, 2, 1}); }

std::vector<gvla::scene_object> demo_scene() {
  return {make_object("red cube", gvla::object_role::target, {{0.5, 0.42, 0.11}, {0.44, 0.46, 0.1}, {0.46, 0.48, 0.11}}),
          make_object("vase", gvla::object_role::obstacle, {{1.0, 1.0, 0.0}, {1.2, 1.0, 0.3}, {1.0, 1.4, 0.25}})};
}

}  // namespace

TEST_CASE("scene block: normalised points with fixed decimals, roles marked, input order") {
  const auto objs = demo_scene();
  auto s = gvla::render_scene_objects(objs, unit_ws());
  REQUIRE(s);
  CHECK(*s ==
        "[red cube (target), (0.250, 0.210, 0.110), (0.220, 0.230, 0.100), (0.230, 0.240, 0.110)], "
        "[vase (obstacle), (0.500, 0.500, 0.000), (0.600, 0.500, 0.300), (0.500, 0.700, 0.250)]");
  gvla::agent_prompt_settings two;
  two.decimals = 2;
  auto s2 = gvla::render_scene_objects(std::span(objs).first(1), unit_ws(), two);
  REQUIRE(s2);
  CHECK(*s2 == "[red cube (target), (0.25, 0.21, 0.11), (0.22, 0.23, 0.10), (0.23, 0.24, 0.11)]");
}

TEST_CASE("scene block: labels are sanitised, negative zero printed as zero, points subsampled evenly") {
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 10; ++i) pts.emplace_back(0.2 * i, 0.0, -1e-9);
  const std::vector<gvla::scene_object> objs{make_object(" [bad]\n(label)<x>, ", gvla::object_role::other, pts)};
  gvla::agent_prompt_settings st;
  st.max_points_per_object = 4;
  st.decimals = 1;
  auto s = gvla::render_scene_objects(objs, unit_ws(), st);
  REQUIRE(s);
  // indices 0, 3, 6, 9 -> x = 0, 0.6, 1.2, 1.8 metres -> 0.0, 0.3, 0.6, 0.9
  CHECK(*s == "[bad label x (other), (0.0, 0.0, 0.0), (0.3, 0.0, 0.0), (0.6, 0.0, 0.0), (0.9, 0.0, 0.0)]");
  const std::vector<gvla::scene_object> empty_label{make_object("  ", gvla::object_role::target, pts)};
  CHECK(gvla::render_scene_objects(empty_label, unit_ws(), st)->substr(0, 17) == "[object (target),");
}

TEST_CASE("prompt: system turn carries the instruction and the knowledge; text is deterministic") {
  const auto objs = demo_scene();
  auto a = gvla::build_agent_prompt(objs, unit_ws(), "Pick up the red cube.", "- lift slowly\n- approach from above");
  auto b = gvla::build_agent_prompt(objs, unit_ws(), "Pick up the red cube.", "- lift slowly\n- approach from above");
  REQUIRE(a);
  REQUIRE(b);
  CHECK(*a == *b);
  REQUIRE(a->size() == 2);
  CHECK((*a)[0].role == gvla::chat_role::system);
  CHECK((*a)[1].role == gvla::chat_role::user);
  const std::string& sys = (*a)[0].content;
  const std::string& user = (*a)[1].content;
  CHECK(sys.find("Knowledge from earlier tasks (use it when it applies):\n- lift slowly\n- approach from above") != std::string::npos);
  CHECK(user.find("Knowledge") == std::string::npos);
  CHECK(user.rfind("Please execute the command described in <quest>Pick up the red cube.</quest>.\n\n", 0) == 0);
  CHECK(user.find("<scene>[[red cube (target), (0.250, 0.210, 0.110)") != std::string::npos);
  CHECK(user.find("[vase (obstacle), ") != std::string::npos);
  CHECK(user.find("<action>Close Gripper</action>") != std::string::npos);
  CHECK(user.find("<action>Open Gripper</action>") != std::string::npos);
  CHECK(user.find("<action>Grasp</action>") != std::string::npos);
  CHECK(user.find("enclosed by <ans> and </ans> tags") != std::string::npos);
  CHECK(user.substr(user.size() - 50) == "The points on the trajectory should not exceed 20.");
}

TEST_CASE("prompt: user turn carries everything; empty knowledge drops the section; limit is configurable") {
  const auto objs = demo_scene();
  gvla::agent_prompt_settings st;
  st.turn = gvla::instruction_turn::user;
  st.max_points = 12;
  auto a = gvla::build_agent_prompt(objs, unit_ws(), "stack", "use the handle", st);
  REQUIRE(a);
  REQUIRE(a->size() == 1);
  CHECK((*a)[0].role == gvla::chat_role::user);
  const std::string& u = (*a)[0].content;
  CHECK(u.rfind("You are 3DAgent", 0) == 0);
  CHECK(u.find("Knowledge from earlier tasks (use it when it applies):\nuse the handle\n\nPlease execute") != std::string::npos);
  CHECK(u.find("should not exceed 12.") != std::string::npos);
  auto b = gvla::build_agent_prompt(objs, unit_ws(), "stack", " \n ");
  REQUIRE(b);
  CHECK((*b)[0].content.find("Knowledge") == std::string::npos);
  CHECK((*b)[0].content == gvla::agent_prompt_settings{}.instruction_template);
}

TEST_CASE("prompt: bad inputs are specific errors") {
  auto objs = demo_scene();
  objs[1].points_world.pop_back();
  auto a = gvla::build_agent_prompt(objs, unit_ws(), "t", "");
  REQUIRE_FALSE(a);
  CHECK(a.error().code == gvla::planning_errc::too_few_object_points);
  CHECK(a.error().index == 1u);
  objs = demo_scene();
  objs[0].points_world[2].y() = std::numeric_limits<double>::quiet_NaN();
  auto b = gvla::build_agent_prompt(objs, unit_ws(), "t", "");
  REQUIRE_FALSE(b);
  CHECK(b.error().code == gvla::planning_errc::non_finite_input);
  CHECK(b.error().index == 0u);
  auto c = gvla::build_agent_prompt(demo_scene(), unit_ws(), "  \t", "");
  REQUIRE_FALSE(c);
  CHECK(c.error().code == gvla::planning_errc::empty_task);
  gvla::agent_prompt_settings bad;
  bad.decimals = 0;
  auto d = gvla::render_scene_objects(demo_scene(), unit_ws(), bad);
  REQUIRE_FALSE(d);
  CHECK(d.error().code == gvla::planning_errc::invalid_settings);
}

TEST_CASE("fill_template: one pass, unknown placeholders kept") {
  const std::pair<std::string_view, std::string_view> v[] = {{"a", "{b}"}, {"b", "B"}};
  CHECK(gvla::detail::fill_template("x{a}y{b}{c}{", v) == "x{b}yB{c}{");
}

TEST_CASE("agent_prompt_settings::validate: every field, and the prompt builders return the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::planning_errc::invalid_settings;
  CHECK(gvla::agent_prompt_settings{}.validate());
  gvla::agent_prompt_settings s;
  std::string field;
  SUBCASE("decimals") {
    field = "agent_prompt_settings::decimals";
    s.decimals = 0;
    check_setting_error(s.validate(), bad, field);
    s.decimals = 10;
    check_setting_error(s.validate(), bad, field);
    s.decimals = 9;
    CHECK(s.validate());
    s.decimals = 0;
  }
  SUBCASE("min_points_per_object") {
    field = "agent_prompt_settings::min_points_per_object";
    s.min_points_per_object = 0;
    check_setting_error(s.validate(), bad, field);
    s.min_points_per_object = s.max_points_per_object + 1;
    check_setting_error(s.validate(), bad, field);
  }
  SUBCASE("max_points_per_object") {
    field = "agent_prompt_settings::max_points_per_object";
    s.max_points_per_object = 0;
  }
  SUBCASE("max_points") {
    field = "agent_prompt_settings::max_points";
    s.max_points = 0;
  }
  SUBCASE("turn") {
    field = "agent_prompt_settings::turn";
    s.turn = static_cast<gvla::instruction_turn>(7);
  }
  SUBCASE("knowledge_template") {
    field = "agent_prompt_settings::knowledge_template";
    s.knowledge_template = "Knowledge:";
    check_setting_error(s.validate(), bad, field);
    s.knowledge_template.clear();  // empty is allowed: no knowledge section
    CHECK(s.validate());
    s.knowledge_template = "Knowledge:";
  }
  SUBCASE("task_template") {
    field = "agent_prompt_settings::task_template";
    s.task_template = "do {task}";
    check_setting_error(s.validate(), bad, field);
    s.task_template = "{objects}";
  }
  SUBCASE("instruction_template: any text") {
    s.instruction_template.clear();
    CHECK(s.validate());
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    check_setting_error(gvla::render_scene_objects(demo_scene(), unit_ws(), s), bad, field);
    check_setting_error(gvla::build_agent_prompt(demo_scene(), unit_ws(), "t", "", s), bad, field);
  }
}

TEST_CASE("scene block: extreme coordinates (1e308, denormals) print completely, as printable ASCII") {
  using L = std::numeric_limits<double>;
  const std::vector<Eigen::Vector3d> pts{{1e308, -1e308, L::denorm_min()}, {L::max(), L::lowest(), -L::denorm_min()},
                                         {1e61, -1e61, 0.5}};
  for (const std::size_t decimals : {std::size_t{1}, std::size_t{3}, std::size_t{9}}) {
    gvla::agent_prompt_settings st;
    st.decimals = decimals;
    const std::vector<gvla::scene_object> objs{make_object("far", gvla::object_role::target, pts)};
    auto s = gvla::render_scene_objects(objs, unit_ws(), st);
    REQUIRE(s);
    for (char c : *s) CHECK((static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) <= 0x7E));
    // 1e308 / 2 (the workspace is 2 m wide) has 308 integer digits, all printed.
    std::size_t best = 0, run = 0;
    for (char c : *s) {
      if (c >= '0' && c <= '9') ++run;
      else {
        if (c == '.') best = std::max(best, run);
        run = 0;
      }
    }
    CHECK(best >= 308);
    CHECK(s->find("-0.") == std::string::npos);  // -denorm_min rounds to 0, printed without the sign
  }
}
