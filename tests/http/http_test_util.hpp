// SPDX-License-Identifier: Apache-2.0
#pragma once
// The loopback servers of the http area's tests (one translation unit per area, so the
// files share them here): `loopback_server`, cpp-httplib with a scripted handler, and
// `hostile_server`, raw sockets for what httplib cannot do (drips, resets, bad heads).
// Both listen on 127.0.0.1 only and stop in their destructors.

#include "gvla/backends/http_llm.hpp"

// Eigen before cpp-httplib: httplib.h includes <resolv.h>, whose `_res` macro breaks
// Eigen's product kernels when they are parsed after it (the area is one unity unit).
#include <Eigen/Core>
#include <httplib.h>

#include <doctest/doctest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

namespace gvla::test {

/// A loopback server on 127.0.0.1 with a scripted handler; stops in the destructor.
class loopback_server {
 public:
  using handler = std::function<void(const httplib::Request&, httplib::Response&, int call)>;
  explicit loopback_server(handler h) : handler_(std::move(h)) {
    auto route = [this](const httplib::Request& req, httplib::Response& res) {
      const int call = ++calls;
      {
        std::lock_guard lock(mutex_);
        last_body = req.body;
        last_auth = req.get_header_value("Authorization");
      }
      handler_(req, res, call);
    };
    server_.Post("/v1/chat/completions", route);
    server_.Post("/v1/embeddings", route);
    port = server_.bind_to_any_port("127.0.0.1");
    REQUIRE(port > 0);
    thread_ = std::thread([this] { server_.listen_after_bind(); });
    for (int i = 0; i < 500 && !server_.is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ~loopback_server() {
    server_.stop();
    thread_.join();
  }
  loopback_server(const loopback_server&) = delete;
  loopback_server& operator=(const loopback_server&) = delete;

  [[nodiscard]] http_client_settings settings() const {
    http_client_settings s;
    s.base_url = "http://127.0.0.1:" + std::to_string(port);
    s.model = "test-model";
    s.api_key_env = "GVLA_TEST_API_KEY";
    s.connect_timeout_s = 2.0;
    s.read_timeout_s = 5.0;
    s.max_attempts = 3;
    s.sleep = [](double) {};  // no real waiting in tests
    return s;
  }
  [[nodiscard]] std::string body() {
    std::lock_guard lock(mutex_);
    return last_body;
  }
  [[nodiscard]] std::string auth() {
    std::lock_guard lock(mutex_);
    return last_auth;
  }

  std::atomic<int> calls{0};
  int port{0};

 private:
  handler handler_;
  httplib::Server server_;
  std::thread thread_;
  std::mutex mutex_;
  std::string last_body, last_auth;
};

/// Reads a request's head and Content-Length body through `read_some(buf, cap)` (bytes
/// read; 0 = nothing yet; < 0 = the client is gone), within 2 s and 1 MiB; returns it.
template <class ReadSome>
std::string read_request_with(ReadSome read_some) {
  std::string req;
  char buf[4096];
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  while (std::chrono::steady_clock::now() < until && req.size() < (1u << 20)) {
    const auto head_end = req.find("\r\n\r\n");
    if (head_end != std::string::npos) {
      const auto cl = req.find("Content-Length: ");
      const std::size_t n = cl == std::string::npos ? 0 : std::stoul(req.substr(cl + 16));
      if (req.size() >= head_end + 4 + n) break;
    }
    const long n = read_some(buf, sizeof buf);
    if (n < 0) break;
    req.append(buf, static_cast<std::size_t>(n));
  }
  return req;
}

/// A listening TCP socket on 127.0.0.1 (never any other address) at an ephemeral port,
/// which is written to `port`.
inline int listen_on_loopback(int& port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  REQUIRE(fd >= 0);
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  REQUIRE(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0);
  REQUIRE(::listen(fd, 8) == 0);
  socklen_t len = sizeof addr;
  REQUIRE(::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0);
  port = ntohs(addr.sin_port);
  return fd;
}

/// Accepts connections on `listen_fd` one at a time until `stop`, counting them: each is
/// given to `serve(fd)`, then closed.
template <class Serve>
void accept_until(int listen_fd, const std::atomic<bool>& stop, std::atomic<int>& connections, Serve serve) {
  while (!stop) {
    pollfd p{listen_fd, POLLIN, 0};
    if (::poll(&p, 1, 20) <= 0) continue;
    const int fd = ::accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC);
    if (fd < 0) continue;
    ++connections;
    serve(fd);
    ::close(fd);
  }
}

/// The hostile-server tests' client settings for `base_url`: short time-outs, three
/// attempts, small limits (1 MiB body, 16 KiB headers), no API key.
inline http_client_settings short_settings(std::string base_url, double call_s) {
  http_client_settings s;
  s.base_url = std::move(base_url);
  s.api_key_env.clear();
  s.connect_timeout_s = 1.0;
  s.read_timeout_s = 0.8;
  s.call_timeout_s = call_s;
  s.max_attempts = 3;
  s.backoff_initial_s = 0.05;
  s.max_response_body_bytes = 1u << 20;
  s.max_response_header_bytes = 16u << 10;
  return s;
}

/// A raw TCP server on 127.0.0.1 (never any other address): reads each request's head and
/// body, then runs `behave(fd, stop)`; every loop ends when the test stops the server.
class hostile_server {
 public:
  using behaviour = std::function<void(int fd, const std::atomic<bool>& stop)>;
  explicit hostile_server(behaviour b) : behave_(std::move(b)), listen_fd_(listen_on_loopback(port)) {
    thread_ = std::thread([this] { run(); });
  }
  ~hostile_server() {
    stop_ = true;
    thread_.join();
    ::close(listen_fd_);
  }
  hostile_server(const hostile_server&) = delete;
  hostile_server& operator=(const hostile_server&) = delete;

  [[nodiscard]] http_client_settings settings(double call_s) const {
    return short_settings("http://127.0.0.1:" + std::to_string(port), call_s);
  }

  int port{0};
  std::atomic<int> connections{0};

 private:
  void run() {
    accept_until(listen_fd_, stop_, connections, [this](int fd) {
      read_request(fd);
      behave_(fd, stop_);
    });
  }
  // Reads the head and a Content-Length body (bounded by time and size).
  static void read_request(int fd) {
    read_request_with([fd](char* buf, std::size_t cap) -> long {
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 50) <= 0) return 0;
      const ssize_t n = ::recv(fd, buf, cap, 0);
      return n > 0 ? static_cast<long>(n) : -1;
    });
  }

  behaviour behave_;
  int listen_fd_{-1};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

inline bool send_all(int fd, const std::string& s) {
  std::size_t done = 0;
  while (done < s.size()) {
    const ssize_t n = ::send(fd, s.data() + done, s.size() - done, MSG_NOSIGNAL);
    if (n <= 0) return false;
    done += static_cast<std::size_t>(n);
  }
  return true;
}

/// A chat completion body with `content` (and a reasoning field when `reasoning_key` is set).
inline std::string chat_body(const std::string& content, const std::string& finish = "stop",
                             const std::string& reasoning_key = "", const std::string& reasoning = "") {
  nlohmann::json msg{{"role", "assistant"}, {"content", content}};
  if (!reasoning_key.empty()) msg[reasoning_key] = reasoning;
  nlohmann::json j{{"choices", {{{"index", 0}, {"message", msg}, {"finish_reason", finish}}}},
                   {"usage", {{"prompt_tokens", 11}, {"completion_tokens", 7}}}};
  return j.dump();
}

}  // namespace gvla::test
