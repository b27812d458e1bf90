// SPDX-License-Identifier: Apache-2.0
// openai_vision_locator against a loopback server that decodes the image it receives
// (JSON -> data URL -> base64 -> PNG) and checks it against the frame, then answers canned
// ASM texts, malformed texts, slow and failing responses.
#include "gvla/backends/http_vision.hpp"

#include "gvla/backends/template_llm.hpp"
#include "gvla/pipeline/pipeline.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include "http/http_test_util.hpp"
#include "pipeline/front_end_test_util.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <sys/socket.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

using namespace gvla;
using gvla::test::chat_body;
using gvla::test::hostile_server;
using gvla::test::loopback_server;

namespace {

/// The test's own base64 decoder (RFC 4648, padding required): the oracle of the encoder.
std::optional<std::vector<std::uint8_t>> vision_base64_decode(std::string_view s) {
  if (s.size() % 4 != 0) return std::nullopt;
  const auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  std::vector<std::uint8_t> out;
  for (std::size_t i = 0; i < s.size(); i += 4) {
    const bool last = i + 4 == s.size();
    const int pad = last ? (s[i + 3] == '=') + (s[i + 2] == '=') : 0;
    std::uint32_t v = 0;
    for (std::size_t k = 0; k < 4; ++k) {
      const int d = k >= 4 - static_cast<std::size_t>(pad) ? 0 : value(s[i + k]);
      if (d < 0) return std::nullopt;
      v = (v << 6) | static_cast<std::uint32_t>(d);
    }
    out.push_back(static_cast<std::uint8_t>(v >> 16));
    if (pad < 2) out.push_back(static_cast<std::uint8_t>(v >> 8));
    if (pad < 1) out.push_back(static_cast<std::uint8_t>(v));
  }
  return out;
}

std::vector<std::uint8_t> vision_bytes(std::string_view s) { return {s.begin(), s.end()}; }

/// A deterministic frame with every channel varying.
image<rgb8> vision_frame(int w, int h) {
  std::mt19937 rng{42};
  std::uniform_int_distribution<int> d(0, 255);
  image<rgb8> img(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      img(x, y) = rgb8{static_cast<std::uint8_t>(d(rng)), static_cast<std::uint8_t>(d(rng)), static_cast<std::uint8_t>(d(rng))};
  return img;
}

bool vision_same_pixels(const image_view<rgb8>& a, const image_view<rgb8>& b) {
  if (a.width() != b.width() || a.height() != b.height()) return false;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x)
      if (!(a(x, y) == b(x, y))) return false;
  return true;
}

/// What the server saw of one request.
struct vision_request {
  nlohmann::json body;
  std::optional<image<rgb8>> png;  ///< the decoded image, when the request held a valid one
  std::string problem;             ///< what was wrong with the request's shape, empty when fine
};

/// A loopback VLM: records and decodes every request, answers `answer(call)` (a chat body).
class vision_server {
 public:
  using answer_fn = std::function<void(httplib::Response&, int call)>;
  explicit vision_server(answer_fn a)
      : answer_(std::move(a)), server_([this](const httplib::Request& req, httplib::Response& res, int call) {
          record(req.body);
          answer_(res, call);
        }) {}
  /// Answers the texts in turn (the last one again when they run out).
  explicit vision_server(std::vector<std::string> texts)
      : vision_server([texts](httplib::Response& res, int call) {
          const auto i = std::min<std::size_t>(static_cast<std::size_t>(call - 1), texts.size() - 1);
          res.set_content(chat_body(texts[i]), "application/json");
        }) {}

  [[nodiscard]] vision_locator_settings settings() const {
    vision_locator_settings s;
    s.http = server_.settings();
    return s;
  }
  [[nodiscard]] std::vector<vision_request> requests() {
    std::lock_guard lock(mutex_);
    return requests_;
  }
  [[nodiscard]] int calls() const { return server_.calls; }

 private:
  void record(const std::string& raw) {
    vision_request r;
    r.body = nlohmann::json::parse(raw, nullptr, false);
    const auto& b = r.body;
    const nlohmann::json* user = nullptr;
    if (b.is_object() && b.contains("messages") && b["messages"].is_array())
      for (const auto& m : b["messages"])
        if (m.is_object() && m.value("role", "") == "user" && m["content"].is_array()) {
          user = &m;
          break;
        }
    if (user == nullptr) {
      r.problem = "no user message with a content array";
    } else {
      const auto& c = (*user)["content"];
      if (c.size() != 2 || c[0].value("type", "") != "text" || !c[0]["text"].is_string() ||
          c[1].value("type", "") != "image_url" || !c[1]["image_url"]["url"].is_string()) {
        r.problem = "content is not [text, image_url]";
      } else {
        const std::string url = c[1]["image_url"]["url"].get<std::string>();
        const std::string prefix = "data:image/png;base64,";
        if (url.rfind(prefix, 0) != 0) {
          r.problem = "not a PNG data URL";
        } else if (auto bytes = vision_base64_decode(std::string_view(url).substr(prefix.size())); !bytes) {
          r.problem = "bad base64";
        } else if (auto img = io::decode_png_rgb8(*bytes); !img) {
          r.problem = "bad PNG: " + img.error().what();
        } else {
          r.png = std::move(*img);
        }
      }
    }
    std::lock_guard lock(mutex_);
    requests_.push_back(std::move(r));
  }

  answer_fn answer_;
  loopback_server server_;
  std::mutex mutex_;
  std::vector<vision_request> requests_;
};

const std::string vision_clean = "<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)],[mat,(0.7, 0.5),(0.72, 0.52),(0.75, 0.55)]]</ans>";

}  // namespace

TEST_CASE("base64_encode: RFC 4648 test vectors, every byte value, every length against a decoder") {
  const std::pair<const char*, const char*> vectors[] = {{"", ""},          {"f", "Zg=="},         {"fo", "Zm8="},
                                                         {"foo", "Zm9v"},   {"foob", "Zm9vYg=="}, {"fooba", "Zm9vYmE="},
                                                         {"foobar", "Zm9vYmFy"}};
  for (const auto& v : vectors) CHECK(base64_encode(vision_bytes(v.first)) == v.second);
  CHECK(base64_encode(std::vector<std::uint8_t>{0xFB, 0xFF, 0xBF}) == "+/+/");
  CHECK(base64_encode(std::vector<std::uint8_t>{0x00, 0x00, 0x00, 0xFF}) == "AAAA/w==");
  std::vector<std::uint8_t> all(256);
  for (int i = 0; i < 256; ++i) all[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(i);
  std::mt19937 rng{42};
  for (std::size_t n = 0; n <= 256; ++n) {
    std::vector<std::uint8_t> b(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(n));
    std::shuffle(b.begin(), b.end(), rng);
    const std::string e = base64_encode(b);
    CHECK(e.size() == (n + 2) / 3 * 4);
    const auto d = vision_base64_decode(e);
    REQUIRE(d.has_value());
    CHECK(*d == b);
  }
}

TEST_CASE("vision: the server decodes exactly the frame; a clean answer; the request's shape") {
  vision_server server({vision_clean});
  auto s = server.settings();
  s.system_prompt = "You are a robot's eyes.";
  s.max_tokens = 256;
  s.seed = 3;
  const openai_vision_locator vlm(s);
  const image<rgb8> frame = vision_frame(40, 30);
  auto a = vlm.locate_objects(frame.view(), "put the cube on the mat");
  REQUIRE(a.has_value());
  REQUIRE(a->objects.size() == 2);
  CHECK(a->objects[0].label == "cube");
  CHECK(a->objects[0].role == object_role::target);
  CHECK(a->objects[1].label == "mat");
  CHECK(a->objects[1].role == object_role::other);
  REQUIRE(a->objects[0].points_n.size() == 3);
  CHECK(a->objects[0].points_n[0].x() == doctest::Approx(0.25));
  CHECK(a->objects[0].points_n[0].y() == doctest::Approx(0.21));
  CHECK(a->warnings.empty());
  REQUIRE(a->texts.size() == 1);
  CHECK(a->texts[0] == vision_clean);

  const auto reqs = server.requests();
  REQUIRE(reqs.size() == 1);
  CAPTURE(reqs[0].problem);
  REQUIRE(reqs[0].png.has_value());
  CHECK(vision_same_pixels(reqs[0].png->view(), frame.view()));
  const auto& b = reqs[0].body;
  CHECK(b["model"] == "test-model");
  CHECK(b["temperature"] == 0.0);
  CHECK(b["max_tokens"] == 256);
  CHECK(b["seed"] == 3);
  CHECK(b["stream"] == false);
  REQUIRE(b["messages"].size() == 2);
  CHECK(b["messages"][0]["role"] == "system");
  CHECK(b["messages"][0]["content"] == "You are a robot's eyes.");
  CHECK(b["messages"][1]["content"][0]["text"] == *build_asm_prompt("put the cube on the mat"));
  CHECK_FALSE(b["messages"][1]["content"][1]["image_url"].contains("detail"));
  CHECK_FALSE(b.contains("grammar"));
  CHECK_FALSE(b.contains("json_schema"));
  CHECK_FALSE(b.contains("response_format"));
}

TEST_CASE("vision: a strided sub-view is sent as its own pixels; locate picks the queried object") {
  vision_server server({"<ans>[[bowl,(0.9, 0.9),(0.91, 0.9),(0.9, 0.91)],[Cube,(0.4, 0.5),(0.45, 0.5),(0.4, 0.55)]]</ans>"});
  const openai_vision_locator vlm(server.settings());
  const image<rgb8> frame = vision_frame(40, 30);
  const image_view<rgb8> crop = frame.view().sub(5, 4, 17, 11);
  REQUIRE_FALSE(crop.is_packed());
  auto pts = vlm.locate(crop, " cube");
  REQUIRE(pts.has_value());
  REQUIRE(pts->size() == 3);  // only the cube's points (label case and spaces ignored)
  CHECK((*pts)[0].x() == doctest::Approx(0.4));
  const auto reqs = server.requests();
  REQUIRE(reqs.size() == 1);
  REQUIRE(reqs[0].png.has_value());
  CHECK(vision_same_pixels(reqs[0].png->view(), crop));
  CHECK(reqs[0].body["messages"][0]["content"][0]["text"] == *build_asm_prompt(" cube", default_point_template));
  // No label matches: the points of every object.
  auto other = vlm.locate(crop, "spoon");
  REQUIRE(other.has_value());
  CHECK(other->size() == 6);
}

TEST_CASE("vision: canned answers with reasoning, on a 0..1000 grid, with tolerated deviations") {
  const image<rgb8> frame = vision_frame(24, 16);
  SUBCASE("inline think block and prose around the answer") {
    vision_server server({"<think>The cube is at the left.</think>\nSure! Here it is: " + vision_clean + " Done."});
    auto a = openai_vision_locator(server.settings()).locate_objects(frame.view(), "pick up the cube");
    REQUIRE(a.has_value());
    CHECK(a->objects.size() == 2);
    REQUIRE(a->texts.size() == 1);
    CHECK(a->texts[0].find("<think>") == std::string::npos);  // the client split the reasoning off
  }
  SUBCASE("reasoning_content field") {
    vision_server server([](httplib::Response& res, int) {
      res.set_content(chat_body(vision_clean, "stop", "reasoning_content", "thinking (0.9, 0.9)"), "application/json");
    });
    auto a = openai_vision_locator(server.settings()).locate_objects(frame.view(), "pick up the cube");
    REQUIRE(a.has_value());
    CHECK(a->objects[0].points_n[0].x() == doctest::Approx(0.25));
  }
  SUBCASE("grid_1000") {
    vision_server server({"<ans>[[cube,(250, 210),(220, 230),(230, 240)]]</ans>"});
    auto s = server.settings();
    s.parse.coordinates = asm_coordinates::grid_1000;
    auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
    REQUIRE(a.has_value());
    REQUIRE(a->objects.size() == 1);
    CHECK(a->objects[0].points_n[0].x() == doctest::Approx(0.25));
    CHECK(a->objects[0].points_n[2].y() == doctest::Approx(0.24));
  }
  SUBCASE("tolerated deviations become warnings") {
    vision_server server({"<ans>[[\"cube\", [0.25, 0.21], [0.22, 0.23], [.23, 0.24],]]</ans>"});
    auto a = openai_vision_locator(server.settings()).locate_objects(frame.view(), "pick up the cube");
    REQUIRE(a.has_value());
    CHECK(a->objects.at(0).label == "cube");
    CHECK(gvla::test::has_warning(a->warnings, warning_kind::square_tuple));
    CHECK(gvla::test::has_warning(a->warnings, warning_kind::quoted_label));
    CHECK(gvla::test::has_warning(a->warnings, warning_kind::leading_dot));
    CHECK(gvla::test::has_warning(a->warnings, warning_kind::trailing_comma));
  }
}

TEST_CASE("vision: malformed answers are re-asked with feedback, every text kept") {
  const image<rgb8> frame = vision_frame(24, 16);
  SUBCASE("malformed, then a good answer") {
    vision_server server({"I see a cube.", vision_clean});
    auto a = openai_vision_locator(server.settings()).locate_objects(frame.view(), "pick up the cube");
    REQUIRE(a.has_value());
    REQUIRE(a->texts.size() == 2);
    CHECK(a->texts[0] == "I see a cube.");
    CHECK(a->texts[1] == vision_clean);
    const auto reqs = server.requests();
    REQUIRE(reqs.size() == 2);
    const auto& m = reqs[1].body["messages"];
    REQUIRE(m.size() == 3);  // the image, the bad answer, the feedback
    CHECK(reqs[1].png.has_value());
    CHECK(m[1]["role"] == "assistant");
    CHECK(m[1]["content"] == "I see a cube.");
    CHECK(m[2]["role"] == "user");
    CHECK(m[2]["content"].get<std::string>().find("could not be read") != std::string::npos);
  }
  SUBCASE("malformed every time: the last parse error, every text in the message and in ask()") {
    vision_server server({"no idea", "<ans>[[cube,(0.2, 0.3),(1.7, 0.2)]]</ans>", "<ans>[[cube,(0.2, 0.3, 0.4)]]</ans>"});
    const openai_vision_locator vlm(server.settings());
    auto a = vlm.locate_objects(frame.view(), "pick up the cube");
    REQUIRE_FALSE(a.has_value());
    CHECK(a.error().code == parse_errc::bad_tuple);
    CHECK(a.error().message.find("after 3 attempts") != std::string::npos);
    CHECK(a.error().message.find("[1] \"no idea\"") != std::string::npos);
    CHECK(a.error().message.find("[3] ") != std::string::npos);
    CHECK(server.calls() == 3);
    vision_server again({"no idea", "<ans>[[cube,(0.2, 0.3),(1.7, 0.2)]]</ans>", "<ans>[[cube,(0.2, 0.3, 0.4)]]</ans>"});
    const openai_vision_locator vlm2(again.settings());
    const vision_exchange ex = vlm2.ask(frame.view(), "pick up the cube", vlm2.settings.objects_template);
    CHECK(again.calls() == 3);
    REQUIRE(ex.texts.size() == 3);
    CHECK(ex.texts[2] == "<ans>[[cube,(0.2, 0.3, 0.4)]]</ans>");
    REQUIRE(ex.attempt_errors.size() == 3);
    CHECK(ex.attempt_errors[0].code == parse_errc::no_answer_block);
    CHECK(ex.attempt_errors[1].code == parse_errc::value_out_of_range);
    CHECK_FALSE(ex.answer.has_value());
  }
  SUBCASE("without feedback the same request is sent again") {
    vision_server server({"no idea"});
    auto s = server.settings();
    s.feedback_retry = false;
    s.max_answer_attempts = 2;
    auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
    REQUIRE_FALSE(a.has_value());
    CHECK(a.error().code == parse_errc::no_answer_block);
    const auto reqs = server.requests();
    REQUIRE(reqs.size() == 2);
    CHECK(reqs[1].body == reqs[0].body);
  }
  SUBCASE("an empty list or an empty text is no_points") {
    for (const std::string t : {"<ans>[]</ans>", "", "  \n"}) {
      vision_server server({t});
      auto s = server.settings();
      s.max_answer_attempts = 2;
      auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
      REQUIRE_FALSE(a.has_value());
      CHECK(a.error().code == perception_errc::no_points);
      CHECK(server.calls() == 2);
    }
  }
  SUBCASE("a truncated answer says so") {
    vision_server server([](httplib::Response& res, int) {
      res.set_content(chat_body("<ans>[[cube,(0.2, 0.3),(0.2", "length"), "application/json");
    });
    auto s = server.settings();
    s.max_answer_attempts = 2;
    auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
    REQUIRE_FALSE(a.has_value());
    CHECK(a.error().message.find("cut at the token limit") != std::string::npos);
    const auto reqs = server.requests();
    REQUIRE(reqs.size() == 2);
    CHECK(reqs[1].body["messages"][2]["content"].get<std::string>().find("cut off") != std::string::npos);
  }
}

TEST_CASE("vision: slow, failing and garbage responses are the transport's codes, never re-asked") {
  const image<rgb8> frame = vision_frame(24, 16);
  SUBCASE("slower than the read timeout") {
    vision_server server([](httplib::Response& res, int) {
      std::this_thread::sleep_for(std::chrono::milliseconds(500));
      res.set_content(chat_body(vision_clean), "application/json");
    });
    auto s = server.settings();
    s.http.read_timeout_s = 0.15;
    s.http.max_attempts = 2;
    auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
    REQUIRE_FALSE(a.has_value());
    CHECK(a.error().code == backend_errc::timeout);
    CHECK(server.calls() == 2);
  }
  SUBCASE("the call deadline covers every ask") {
    vision_server server([](httplib::Response& res, int) {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      res.set_content(chat_body("not an answer"), "application/json");
    });
    auto s = server.settings();
    s.http.call_timeout_s = 0.5;
    s.max_answer_attempts = 10;
    const auto t0 = std::chrono::steady_clock::now();
    auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    REQUIRE_FALSE(a.has_value());
    CHECK(a.error().code == backend_errc::timeout);
    CHECK(dt < 1.5);  // 10 asks of 0.2 s would take 2 s
    CHECK(server.calls() <= 3);
  }
  SUBCASE("500 forever") {
    vision_server server([](httplib::Response& res, int) {
      res.status = 500;
      res.set_content("internal", "text/plain");
    });
    auto a = openai_vision_locator(server.settings()).locate_objects(frame.view(), "pick up the cube");
    REQUIRE_FALSE(a.has_value());
    CHECK(a.error().code == backend_errc::server_error);
    CHECK(server.calls() == 3);  // the HTTP attempts, not multiplied by the answer attempts
  }
  SUBCASE("429 with Retry-After, then an answer") {
    std::vector<double> waits;
    vision_server server([](httplib::Response& res, int call) {
      if (call == 1) {
        res.status = 429;
        res.set_header("Retry-After", "2");
        res.set_content("{\"error\":\"slow down\"}", "application/json");
        return;
      }
      res.set_content(chat_body(vision_clean), "application/json");
    });
    auto s = server.settings();
    s.http.sleep = [&](double sec) { waits.push_back(sec); };
    auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
    REQUIRE(a.has_value());
    CHECK(a->texts.size() == 1);
    REQUIRE(waits.size() == 1);
    CHECK(waits[0] == 2.0);
  }
  SUBCASE("a reset connection") {
    hostile_server reset([](int fd, const std::atomic<bool>&) {
      linger l{1, 0};  // close with RST
      ::setsockopt(fd, SOL_SOCKET, SO_LINGER, &l, sizeof l);
    });
    vision_locator_settings s;
    s.http = reset.settings(5);
    auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
    REQUIRE_FALSE(a.has_value());
    CHECK(a.error().code == backend_errc::unavailable);
    CHECK(reset.connections == 3);
  }
  SUBCASE("garbage JSON and error bodies") {
    for (const std::string body : {"not json", "{\"choices\": []}", "{\"error\": {\"message\": \"no vision\"}}"}) {
      vision_server server([body](httplib::Response& res, int) { res.set_content(body, "application/json"); });
      auto a = openai_vision_locator(server.settings()).locate_objects(frame.view(), "pick up the cube");
      REQUIRE_FALSE(a.has_value());
      CHECK(a.error().code == backend_errc::bad_response);
      CHECK(server.calls() == 1);
    }
  }
  SUBCASE("400 is bad_request") {
    vision_server server([](httplib::Response& res, int) {
      res.status = 400;
      res.set_content("{\"error\":\"image input is not supported\"}", "application/json");
    });
    auto a = openai_vision_locator(server.settings()).locate_objects(frame.view(), "pick up the cube");
    REQUIRE_FALSE(a.has_value());
    CHECK(a.error().code == backend_errc::bad_request);
    CHECK(a.error().message.find("not supported") != std::string::npos);
  }
}

TEST_CASE("vision: the grammar and the JSON schema go into the dialect's field") {
  const image<rgb8> frame = vision_frame(24, 16);
  SUBCASE("GBNF to llama.cpp and vLLM") {
    vision_server server({vision_clean});
    auto s = server.settings();
    s.constraint = output_constraint::kind::gbnf;
    s.parse.form.reasoning = true;
    REQUIRE(openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube").has_value());
    s.http.dialect = constraint_dialect::vllm;
    REQUIRE(openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube").has_value());
    const auto reqs = server.requests();
    REQUIRE(reqs.size() == 2);
    CHECK(reqs[0].body["grammar"] == asm_gbnf(s.parse.form));
    CHECK(reqs[1].body["guided_grammar"] == asm_gbnf(s.parse.form));
    CHECK(reqs[0].png.has_value());
  }
  SUBCASE("JSON schema: the answer is JSON, the prompt says so") {
    vision_server server({R"({"objects": [{"label": "cube", "points": [[0.25, 0.21], [0.22, 0.23], [0.23, 0.24]]}]})"});
    auto s = server.settings();
    s.constraint = output_constraint::kind::json_schema;
    s.http.dialect = constraint_dialect::vllm;
    auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
    REQUIRE(a.has_value());
    REQUIRE(a->objects.size() == 1);
    CHECK(a->objects[0].points_n[1].y() == doctest::Approx(0.23));
    s.http.dialect = constraint_dialect::openai;
    REQUIRE(openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube").has_value());
    s.http.dialect = constraint_dialect::llama_cpp;
    REQUIRE(openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube").has_value());
    const auto reqs = server.requests();
    REQUIRE(reqs.size() == 3);
    CHECK(reqs[0].body["guided_json"] == asm_json_schema(s.parse.form));
    CHECK(reqs[1].body["response_format"]["json_schema"]["schema"] == asm_json_schema(s.parse.form));
    CHECK(reqs[2].body["grammar"] == asm_json_gbnf(s.parse.form));
    const std::string text = reqs[0].body["messages"][0]["content"][0]["text"].get<std::string>();
    CHECK(text.find(json_answer_note) != std::string::npos);
  }
}

TEST_CASE("vision: a large frame is downscaled by block means; points stay normalised") {
  vision_server server({vision_clean});
  auto s = server.settings();
  s.max_image_side = 16;
  s.image_detail = "high";
  const image<rgb8> frame = vision_frame(64, 32);
  auto a = openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube");
  REQUIRE(a.has_value());
  CHECK(a->objects[0].points_n[0].x() == doctest::Approx(0.25));
  const auto reqs = server.requests();
  REQUIRE(reqs.size() == 1);
  REQUIRE(reqs[0].png.has_value());
  const image<rgb8>& sent = *reqs[0].png;
  REQUIRE(sent.width() == 16);
  REQUIRE(sent.height() == 8);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 16; ++x) {
      int r = 0, g = 0, b = 0;
      for (int yy = 4 * y; yy < 4 * y + 4; ++yy)
        for (int xx = 4 * x; xx < 4 * x + 4; ++xx) {
          r += frame(xx, yy).r;
          g += frame(xx, yy).g;
          b += frame(xx, yy).b;
        }
      CHECK(sent(x, y) == rgb8{static_cast<std::uint8_t>((r + 8) / 16), static_cast<std::uint8_t>((g + 8) / 16),
                                static_cast<std::uint8_t>((b + 8) / 16)});
    }
  CHECK(reqs[0].body["messages"][0]["content"][1]["image_url"]["detail"] == "high");
  // A view within the bound is sent as it is.
  s.max_image_side = 64;
  REQUIRE(openai_vision_locator(s).locate_objects(frame.view(), "pick up the cube").has_value());
  const auto again = server.requests();
  REQUIRE(again.size() == 2);
  REQUIRE(again[1].png.has_value());
  CHECK(vision_same_pixels(again[1].png->view(), frame.view()));
  // A side above gvla::max_image_side: downscaled by default, too_large when sent as it is.
  const image<rgb8> strip = vision_frame(40000, 1);
  s.max_image_side = 1536;
  REQUIRE(openai_vision_locator(s).locate_objects(strip.view(), "pick up the cube").has_value());
  const auto third = server.requests();
  REQUIRE(third.size() == 3);
  REQUIRE(third[2].png.has_value());
  CHECK(third[2].png->width() == 1536);
  CHECK(third[2].png->height() == 1);
  s.max_image_side = 0;
  auto too_large = openai_vision_locator(s).locate_objects(strip.view(), "pick up the cube");
  REQUIRE_FALSE(too_large.has_value());
  CHECK(too_large.error().code == core_errc::too_large);
  CHECK(server.calls() == 3);
}

TEST_CASE("vision: bad input and bad settings fail without a request") {
  using gvla::test::check_setting_error;
  vision_server server({vision_clean});
  const image<rgb8> frame = vision_frame(8, 8);
  const openai_vision_locator ok(server.settings());
  auto empty_img = ok.locate_objects(image_view<rgb8>{}, "pick up the cube");
  REQUIRE_FALSE(empty_img.has_value());
  CHECK(empty_img.error().code == core_errc::empty_input);
  auto empty_task = ok.locate_objects(frame.view(), "  ");
  REQUIRE_FALSE(empty_task.has_value());
  CHECK(empty_task.error().code == perception_errc::empty_query);
  auto empty_query = ok.locate(frame.view(), "");
  REQUIRE_FALSE(empty_query.has_value());
  CHECK(empty_query.error().code == perception_errc::empty_query);

  constexpr auto bad = backend_errc::invalid_settings;
  CHECK(vision_locator_settings{}.validate());
  vision_locator_settings s = server.settings();
  std::string field;
  SUBCASE("http") {
    field = "vision_locator_settings::http: http_client_settings::max_attempts";
    s.http.max_attempts = 0;
  }
  SUBCASE("objects_template") {
    field = "vision_locator_settings::objects_template";
    s.objects_template = "no placeholder";
  }
  SUBCASE("point_template") {
    field = "vision_locator_settings::point_template";
    s.point_template = "{label}";
  }
  SUBCASE("parse") {
    field = "vision_locator_settings::parse: asm_parse_options::limits";
    s.parse.limits.max_items = 0;
  }
  SUBCASE("constraint") {
    field = "vision_locator_settings::constraint";
    s.constraint = static_cast<output_constraint::kind>(7);
    check_setting_error(s.validate(), bad, field);
    s.constraint = output_constraint::kind::gbnf;
    s.parse.coordinates = asm_coordinates::grid_1000;
  }
  SUBCASE("temperature") {
    field = "vision_locator_settings::temperature";
    s.temperature = -1.0;
  }
  SUBCASE("max_tokens") {
    field = "vision_locator_settings::max_tokens";
    s.max_tokens = 0;
  }
  SUBCASE("max_answer_attempts") {
    field = "vision_locator_settings::max_answer_attempts";
    s.max_answer_attempts = 0;
  }
  SUBCASE("max_image_side") {
    field = "vision_locator_settings::max_image_side";
    s.max_image_side = 8;
    check_setting_error(s.validate(), bad, field);
    s.max_image_side = -1;
  }
  SUBCASE("image_detail") {
    field = "vision_locator_settings::image_detail";
    s.image_detail = "ultra";
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    const openai_vision_locator vlm(s);
    check_setting_error(vlm.locate_objects(frame.view(), "pick up the cube"), bad, field);
    check_setting_error(vlm.locate(frame.view(), "cube"), bad, field);
  }
  CHECK(server.calls() == 0);
}

TEST_CASE("vision: the point front end of the pipeline, zoom-in crops sent as their own pixels") {
  const sim::scene scene = sim::render(sim::scene_config::tabletop(320, 240, 42));
  const rgbd_view<float> frame{scene.rgb.view(), scene.depth_view_m(), scene.cam};
  // The first ask is the instruction's (two objects, three points each); the others are the
  // crops, answered with the crop's centre.
  vision_server server({gvla_test::asm_text_for(scene, {0, 1}), "<ans>[[green block,(0.5, 0.5),(0.5, 0.5),(0.5, 0.5)]]</ans>"});
  using front = point_front_end<openai_vision_locator, gvla_test::gt_label_predictor>;
  pipeline<front, template_llm> p{front{openai_vision_locator(server.settings()), gvla_test::gt_label_predictor{&scene.labels}}};
  p.settings.plan.workspace_world = scene.suggested_workspace();
  p.settings.locate.zoom = true;
  p.settings.locate.zoom_settings.rounds = 2;
  const auto r = p.run(frame, "pick up the green block and put it on the red mat");
  INFO((r.failure ? r.failure->what() : std::string("ok")));
  REQUIRE(r.ok());
  REQUIRE(r.target() != nullptr);
  CHECK(r.target()->label == "green block");
  CHECK(r.perception.texts.size() == 1);
  REQUIRE(r.perception.located.size() == 2);

  const auto reqs = server.requests();
  REQUIRE(reqs.size() == 1 + 2 * 3);
  REQUIRE(reqs[0].png.has_value());
  CHECK(vision_same_pixels(reqs[0].png->view(), scene.rgb.view()));
  std::size_t k = 1;
  for (const auto& lp : r.perception.located)
    for (const auto& trace : lp.zoom)
      for (std::size_t step = 1; step < trace.steps.size(); ++step, ++k) {
        const crop_rect c = trace.steps[step].crop;
        CAPTURE(k);
        REQUIRE(k < reqs.size());
        REQUIRE(reqs[k].png.has_value());
        CHECK(vision_same_pixels(reqs[k].png->view(), scene.rgb.view().sub(c.x0, c.y0, c.width, c.height)));
        CHECK(reqs[k].body["messages"][0]["content"][0]["text"] == *build_asm_prompt(lp.label, default_point_template));
      }
  CHECK(k == reqs.size());
}
