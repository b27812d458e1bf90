// SPDX-License-Identifier: Apache-2.0
// The OpenAI-compatible client against a loopback HTTP server started by the test.
#include "gvla/backends/http_llm.hpp"

#include "http/http_test_util.hpp"
#include "test_util.hpp"

#include <doctest/doctest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <mutex>
#include <thread>

using namespace gvla;
using gvla::test::chat_body;
using gvla::test::loopback_server;

namespace {

const std::vector<chat_message> messages{{chat_role::system, "be brief"}, {chat_role::user, "plan"}};

}  // namespace

TEST_CASE("http chat: success, request body, usage, API key from the environment") {
  loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
    res.set_content(chat_body("<ans>[(0.1, 0.2, 0.3)]</ans>"), "application/json");
  });
  ::setenv("GVLA_TEST_API_KEY", "sk-test", 1);
  openai_chat_client llm(server.settings());
  completion_options opt;
  opt.temperature = 0.0;
  opt.max_tokens = 64;
  opt.seed = 7;
  opt.stop = {"</ans>"};
  auto c = llm.complete(messages, opt);
  ::unsetenv("GVLA_TEST_API_KEY");
  REQUIRE(c.has_value());
  CHECK(c->text == "<ans>[(0.1, 0.2, 0.3)]</ans>");
  CHECK(c->finish == finish_reason::stop);
  CHECK(c->usage.prompt_tokens == 11);
  CHECK(c->usage.completion_tokens == 7);
  CHECK(server.calls == 1);
  CHECK(server.auth() == "Bearer sk-test");
  const auto sent = nlohmann::json::parse(server.body());
  CHECK(sent["model"] == "test-model");
  CHECK(sent["messages"].size() == 2);
  CHECK(sent["messages"][0]["role"] == "system");
  CHECK(sent["messages"][1]["content"] == "plan");
  CHECK(sent["temperature"] == 0.0);
  CHECK(sent["max_tokens"] == 64);
  CHECK(sent["seed"] == 7);
  CHECK(sent["stop"][0] == "</ans>");
}

TEST_CASE("http chat: no key in the environment sends no Authorization header") {
  loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
    res.set_content(chat_body("ok"), "application/json");
  });
  ::unsetenv("GVLA_TEST_API_KEY");
  openai_chat_client llm(server.settings());
  REQUIRE(llm.complete(messages, {}).has_value());
  CHECK(server.auth().empty());
}

TEST_CASE("http chat: 429 then success honours Retry-After") {
  std::vector<double> waits;
  loopback_server server([](const httplib::Request&, httplib::Response& res, int call) {
    if (call == 1) {
      res.status = 429;
      res.set_header("Retry-After", "2");
      res.set_content("{\"error\":\"slow down\"}", "application/json");
      return;
    }
    res.set_content(chat_body("fine"), "application/json");
  });
  auto s = server.settings();
  s.sleep = [&](double sec) { waits.push_back(sec); };
  openai_chat_client llm(s);
  auto c = llm.complete(messages, {});
  REQUIRE(c.has_value());
  CHECK(c->text == "fine");
  CHECK(server.calls == 2);
  REQUIRE(waits.size() == 1);
  CHECK(waits[0] == 2.0);
}

TEST_CASE("http chat: 500 forever ends after max_attempts with server_error and doubling backoff") {
  std::vector<double> waits;
  loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
    res.status = 500;
    res.set_content("internal", "text/plain");
  });
  auto s = server.settings();
  s.max_attempts = 4;
  s.backoff_initial_s = 0.25;
  s.backoff_max_s = 0.6;
  s.sleep = [&](double sec) { waits.push_back(sec); };
  openai_chat_client llm(s);
  auto c = llm.complete(messages, {});
  REQUIRE_FALSE(c.has_value());
  CHECK(c.error().code == backend_errc::server_error);
  CHECK(c.error().message.find("HTTP 500") != std::string::npos);
  CHECK(server.calls == 4);
  REQUIRE(waits.size() == 3);
  CHECK(waits[0] == 0.25);
  CHECK(waits[1] == 0.5);
  CHECK(waits[2] == 0.6);
}

TEST_CASE("http chat: 4xx are never retried") {
  for (const int status : {400, 401, 403, 404, 422}) {
    loopback_server server([status](const httplib::Request&, httplib::Response& res, int) {
      res.status = status;
      res.set_content("{\"error\":\"no\"}", "application/json");
    });
    openai_chat_client llm(server.settings());
    auto c = llm.complete(messages, {});
    REQUIRE_FALSE(c.has_value());
    CHECK(c.error().code == (status == 401 || status == 403 ? backend_errc::unauthorized : backend_errc::bad_request));
    CHECK(server.calls == 1);
  }
}

TEST_CASE("http chat: malformed JSON answers are bad_response, not retried") {
  for (const std::string body : {"not json", "{\"choices\": []}", "{\"choices\": [{\"text\": 1}]}", "[1,2]",
                                 "{\"error\": {\"message\": \"model not loaded\"}}", ""}) {
    loopback_server server([&body](const httplib::Request&, httplib::Response& res, int) {
      res.set_content(body, "application/json");
    });
    openai_chat_client llm(server.settings());
    auto c = llm.complete(messages, {});
    REQUIRE_FALSE(c.has_value());
    CHECK(c.error().code == backend_errc::bad_response);
    CHECK(server.calls == 1);
  }
}

TEST_CASE("http chat: a slow server past the read timeout is a timeout") {
  loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1200));
    res.set_content(chat_body("late"), "application/json");
  });
  auto s = server.settings();
  s.read_timeout_s = 0.3;
  s.max_attempts = 2;
  openai_chat_client llm(s);
  auto c = llm.complete(messages, {});
  REQUIRE_FALSE(c.has_value());
  CHECK(c.error().code == backend_errc::timeout);
  CHECK(server.calls == 2);
}

TEST_CASE("http chat: truncated answer reports finish_reason length") {
  loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
    res.set_content(chat_body("<ans>[(0.1, 0.2", "length"), "application/json");
  });
  openai_chat_client llm(server.settings());
  auto c = llm.complete(messages, {});
  REQUIRE(c.has_value());
  CHECK(c->finish == finish_reason::length);
  CHECK(c->text == "<ans>[(0.1, 0.2");
}

TEST_CASE("http chat: reasoning from reasoning_content, reasoning, or inline think") {
  SUBCASE("reasoning_content field") {
    loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
      res.set_content(chat_body("<ans>[]</ans>", "stop", "reasoning_content", "I think (0.9, 0.9, 0.9)"), "application/json");
    });
    auto c = openai_chat_client(server.settings()).complete(messages, {});
    REQUIRE(c.has_value());
    CHECK(c->reasoning == "I think (0.9, 0.9, 0.9)");
    CHECK(c->text == "<ans>[]</ans>");
  }
  SUBCASE("reasoning field") {
    loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
      res.set_content(chat_body("A", "stop", "reasoning", "R"), "application/json");
    });
    auto c = openai_chat_client(server.settings()).complete(messages, {});
    REQUIRE(c.has_value());
    CHECK(c->reasoning == "R");
    CHECK(c->text == "A");
  }
  SUBCASE("inline think, opened and unopened") {
    for (const std::string content : {"<think>close the gripper at 0.5</think>\n\nanswer", "close the gripper at 0.5</think>answer"}) {
      loopback_server server([&content](const httplib::Request&, httplib::Response& res, int) {
        res.set_content(chat_body(content), "application/json");
      });
      auto c = openai_chat_client(server.settings()).complete(messages, {});
      REQUIRE(c.has_value());
      CHECK(c->reasoning == "close the gripper at 0.5");
      CHECK(c->text == "answer");
    }
  }
}

TEST_CASE("http chat: content filter with no text is refused") {
  loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
    res.set_content(chat_body("", "content_filter"), "application/json");
  });
  auto c = openai_chat_client(server.settings()).complete(messages, {});
  REQUIRE_FALSE(c.has_value());
  CHECK(c.error().code == backend_errc::refused);
}

TEST_CASE("http chat: constraints go into the dialect's field") {
  loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
    res.set_content(chat_body("x"), "application/json");
  });
  completion_options gbnf;
  gbnf.constraint = {output_constraint::kind::gbnf, "root ::= \"x\""};
  completion_options schema;
  schema.constraint = {output_constraint::kind::json_schema, R"({"type":"object"})"};
  auto s = server.settings();
  s.dialect = constraint_dialect::llama_cpp;
  REQUIRE(openai_chat_client(s).complete(messages, gbnf).has_value());
  CHECK(nlohmann::json::parse(server.body())["grammar"] == "root ::= \"x\"");
  REQUIRE(openai_chat_client(s).complete(messages, schema).has_value());
  CHECK(nlohmann::json::parse(server.body())["json_schema"]["type"] == "object");
  s.dialect = constraint_dialect::vllm;
  REQUIRE(openai_chat_client(s).complete(messages, gbnf).has_value());
  CHECK(nlohmann::json::parse(server.body())["guided_grammar"] == "root ::= \"x\"");
  REQUIRE(openai_chat_client(s).complete(messages, schema).has_value());
  CHECK(nlohmann::json::parse(server.body())["guided_json"]["type"] == "object");
  s.dialect = constraint_dialect::openai;
  REQUIRE(openai_chat_client(s).complete(messages, schema).has_value());
  CHECK(nlohmann::json::parse(server.body())["response_format"]["json_schema"]["schema"]["type"] == "object");
}

TEST_CASE("http chat: a JSON schema with a GBNF twin goes to llama.cpp as the grammar") {
  completion_options opt;
  opt.constraint = {output_constraint::kind::json_schema, R"({"type":"object"})", "root ::= \"{}\""};
  http_client_settings s;
  s.dialect = constraint_dialect::llama_cpp;
  auto body = make_chat_request(s, messages, opt);
  CHECK(body["grammar"] == "root ::= \"{}\"");
  CHECK_FALSE(body.contains("json_schema"));
  s.dialect = constraint_dialect::vllm;
  body = make_chat_request(s, messages, opt);
  CHECK(body["guided_json"]["type"] == "object");
  CHECK_FALSE(body.contains("guided_grammar"));
}

TEST_CASE("http chat: connection refused is unavailable after the retries") {
  // A port that was free a moment ago and has no listener: bind a socket, read its port, close it.
  int port = 0;
  {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    REQUIRE(fd >= 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = 0;
    REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
    socklen_t len = sizeof addr;
    REQUIRE(::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0);
    port = ntohs(addr.sin_port);
    ::close(fd);
  }
  http_client_settings s;
  s.base_url = "http://127.0.0.1:" + std::to_string(port);
  s.max_attempts = 2;
  s.connect_timeout_s = 1.0;
  s.read_timeout_s = 1.0;
  int waits = 0;
  s.sleep = [&](double) { ++waits; };
  auto c = openai_chat_client(s).complete(messages, {});
  REQUIRE_FALSE(c.has_value());
  CHECK(c.error().code == backend_errc::unavailable);
  CHECK(waits == 1);
}

TEST_CASE("http embeddings: normalised vector, fixed dimension, errors") {
  loopback_server server([](const httplib::Request& req, httplib::Response& res, int) {
    const auto in = nlohmann::json::parse(req.body);
    if (in["input"] == "bad") {
      res.set_content(R"({"data":[{"embedding":[1, "x"]}]})", "application/json");
    } else if (in["input"] == "short") {
      res.set_content(R"({"data":[{"embedding":[1.0]}]})", "application/json");
    } else {
      res.set_content(R"({"data":[{"embedding":[3.0, 4.0]}]})", "application/json");
    }
  });
  openai_embedder e(server.settings());
  auto v = e.embed("hello");
  REQUIRE(v.has_value());
  REQUIRE(v->size() == 2);
  CHECK((*v)[0] == doctest::Approx(0.6));
  CHECK((*v)[1] == doctest::Approx(0.8));
  CHECK(e.dimension() == 2);
  auto bad = e.embed("bad");
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().code == backend_errc::bad_response);
  auto shorter = e.embed("short");
  REQUIRE_FALSE(shorter.has_value());
  CHECK(shorter.error().code == backend_errc::bad_response);
}

TEST_CASE("http_client_settings::validate: every field, and both clients return the error without a request") {
  using gvla::test::check_setting_error;
  constexpr auto bad = backend_errc::invalid_settings;
  CHECK(http_client_settings{}.validate());
  loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
    res.set_content(R"({"choices":[{"message":{"content":"hi"},"finish_reason":"stop"}]})", "application/json");
  });
  http_client_settings s = server.settings();
  REQUIRE(s.validate());
  std::string field;
  const double nan = std::nan("");
  SUBCASE("base_url") {
    field = "http_client_settings::base_url";
    for (const char* u : {"", "127.0.0.1:8080", "ftp://host", "http://host/", "http://ho st"}) {
      s.base_url = u;
      check_setting_error(s.validate(), bad, field);
    }
  }
  SUBCASE("chat_path") {
    field = "http_client_settings::chat_path";
    s.chat_path = "v1/chat/completions";
  }
  SUBCASE("embeddings_path") {
    field = "http_client_settings::embeddings_path";
    s.embeddings_path.clear();
  }
  SUBCASE("dialect") {
    field = "http_client_settings::dialect";
    s.dialect = static_cast<constraint_dialect>(3);
  }
  SUBCASE("connect_timeout_s") {
    field = "http_client_settings::connect_timeout_s";
    s.connect_timeout_s = 0.0;
  }
  SUBCASE("read_timeout_s") {
    field = "http_client_settings::read_timeout_s";
    s.read_timeout_s = nan;
  }
  SUBCASE("write_timeout_s") {
    field = "http_client_settings::write_timeout_s";
    s.write_timeout_s = -1.0;
  }
  SUBCASE("max_attempts") {
    field = "http_client_settings::max_attempts";
    s.max_attempts = 0;
  }
  SUBCASE("backoff_initial_s") {
    field = "http_client_settings::backoff_initial_s";
    s.backoff_initial_s = -0.5;
  }
  SUBCASE("backoff_max_s") {
    field = "http_client_settings::backoff_max_s";
    s.backoff_max_s = s.backoff_initial_s / 2.0;
  }
  SUBCASE("retry_after_max_s") {
    field = "http_client_settings::retry_after_max_s";
    s.retry_after_max_s = std::numeric_limits<double>::infinity();
  }
  SUBCASE("extra_headers") {
    field = "http_client_settings::extra_headers";
    s.extra_headers = {{"X-Trace", "a\r\nInjected: yes"}};
    check_setting_error(s.validate(), bad, field);
    s.extra_headers = {{"", "v"}};
  }
  SUBCASE("model, api_key_env and sleep: any value") {
    s.model.clear();
    s.api_key_env.clear();
    s.sleep = nullptr;
    CHECK(s.validate());
  }
  if (!field.empty()) {
    check_setting_error(s.validate(), bad, field);
    const openai_chat_client llm(s);
    const std::vector<chat_message> msgs{{chat_role::user, "hello"}};
    check_setting_error(llm.complete(msgs, {}), bad, field);
    const openai_embedder emb(s, 2);
    check_setting_error(emb.embed("cube"), bad, field);
    CHECK(server.calls == 0);
  }
}

TEST_CASE("http chat: bad completion options are invalid_settings, without a request") {
  loopback_server server([](const httplib::Request&, httplib::Response& res, int) {
    res.set_content(R"({"choices":[{"message":{"content":"hi"},"finish_reason":"stop"}]})", "application/json");
  });
  const openai_chat_client llm(server.settings());
  const std::vector<chat_message> msgs{{chat_role::user, "hello"}};
  completion_options o;
  o.max_tokens = 0;
  gvla::test::check_setting_error(llm.complete(msgs, o), backend_errc::invalid_settings, "completion_options::max_tokens");
  CHECK(server.calls == 0);
}
