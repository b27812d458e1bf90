// SPDX-License-Identifier: Apache-2.0
// The bounded HTTP client against hostile servers on 127.0.0.1 (raw sockets): each ends
// within its deadline with a coded error, and memory stays bounded.
#include "gvla/backends/http_llm.hpp"
#include "gvla/backends/http_wire.hpp"

#include "http/http_test_util.hpp"

#include <doctest/doctest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <string>
#include <thread>

using namespace gvla;
using gvla::test::hostile_server;
using gvla::test::send_all;

namespace {

std::string ok_head(const std::string& body) {
  return "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
}

long peak_rss_kib() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss;
}

const std::vector<chat_message> msgs{{chat_role::user, "plan"}};

struct outcome {
  result<completion> r;
  double seconds;
  long rss_growth_kib;
};

outcome call(const http_client_settings& s) {
  const long before = peak_rss_kib();
  const auto t0 = std::chrono::steady_clock::now();
  auto r = openai_chat_client(s).complete(msgs, {});
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return {std::move(r), dt, peak_rss_kib() - before};
}

}  // namespace

TEST_CASE("hostile server: a 1 byte per 50 ms drip ends at the call deadline, not per byte") {
  for (const bool in_headers : {false, true}) {
    CAPTURE(in_headers);
    hostile_server srv([in_headers](int fd, const std::atomic<bool>& stop) {
      const std::string text = in_headers ? std::string("HTTP/1.1 200 OK\r\nX-Slow: ") + std::string(100000, 'a')
                                          : "HTTP/1.1 200 OK\r\nContent-Length: 100000\r\n\r\n" + std::string(100000, ' ');
      for (std::size_t i = 0; i < text.size() && !stop; ++i) {
        if (!send_all(fd, text.substr(i, 1))) return;
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    });
    const auto o = call(srv.settings(1.5));
    REQUIRE_FALSE(o.r.has_value());
    CHECK(o.r.error().code == backend_errc::timeout);
    CHECK(o.seconds < 1.5 + 0.5);
    MESSAGE("drip: " << o.seconds << " s, " << o.r.error().message);
  }
}

TEST_CASE("hostile server: an endless chunked body and a huge body are refused at the body limit") {
  hostile_server chunked([](int fd, const std::atomic<bool>& stop) {
    if (!send_all(fd, "HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n")) return;
    const std::string chunk = "10000\r\n" + std::string(0x10000, 'x') + "\r\n";
    for (int i = 0; i < 100000 && !stop; ++i)
      if (!send_all(fd, chunk)) return;
  });
  auto o = call(chunked.settings(10));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_response);
  CHECK(o.r.error().message.find("larger than") != std::string::npos);
  CHECK(chunked.connections == 1);  // not retried
  CHECK(o.rss_growth_kib < 64 * 1024);
  MESSAGE("endless chunked: " << o.seconds << " s, RSS growth " << o.rss_growth_kib << " KiB");

  hostile_server huge([](int fd, const std::atomic<bool>& stop) {
    if (!send_all(fd, "HTTP/1.1 200 OK\r\nContent-Length: 50000000\r\n\r\n")) return;
    const std::string block(1 << 16, 'y');
    for (int i = 0; i < 800 && !stop; ++i)
      if (!send_all(fd, block)) return;
  });
  o = call(huge.settings(10));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_response);
  CHECK(o.seconds < 2);
  CHECK(o.rss_growth_kib < 64 * 1024);
  // Without a length the body ends at the close; a large one is refused at the limit too.
  hostile_server no_length([](int fd, const std::atomic<bool>& stop) {
    if (!send_all(fd, "HTTP/1.1 200 OK\r\n\r\n")) return;
    const std::string block(1 << 16, 'z');
    for (int i = 0; i < 800 && !stop; ++i)
      if (!send_all(fd, block)) return;
  });
  o = call(no_length.settings(10));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_response);
}

TEST_CASE("hostile server: endless headers are refused at the header limit") {
  hostile_server srv([](int fd, const std::atomic<bool>& stop) {
    if (!send_all(fd, "HTTP/1.1 200 OK\r\n")) return;
    const std::string line = "X-Junk: " + std::string(1000, 'h') + "\r\n";
    for (int i = 0; i < 50000 && !stop; ++i)
      if (!send_all(fd, line)) return;
  });
  const auto o = call(srv.settings(10));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_response);
  CHECK(o.r.error().message.find("headers larger") != std::string::npos);
  CHECK(o.rss_growth_kib < 64 * 1024);
}

TEST_CASE("hostile server: deep JSON error, non-UTF-8, garbage status lines, redirects") {
  const std::string deep = "{\"error\":" + std::string(200000, '[') + std::string(200000, ']') + "}";
  hostile_server deep_srv([&](int fd, const std::atomic<bool>&) { send_all(fd, ok_head(deep)); });
  auto o = call(deep_srv.settings(5));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_response);
  CHECK(o.r.error().message.find("deeper") != std::string::npos);

  hostile_server bytes_srv([](int fd, const std::atomic<bool>&) {
    send_all(fd, ok_head("{\"choices\":[{\"message\":{\"content\":\"\xff\xfe\xc0\"}}]}"));
  });
  o = call(bytes_srv.settings(5));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_response);

  for (const char* garbage : {"FOO BAR\r\n\r\n", "HTTP/1.1 2000 OK\r\n\r\n", "HTTP/9.9 200 OK\r\n\r\n",
                              "HTTP/1.1 200 OK\r\n no-colon header\r\n\r\n", "\x16\x03\x01\x02\x00\r\n\r\n"}) {
    CAPTURE(garbage);
    hostile_server g([garbage](int fd, const std::atomic<bool>&) { send_all(fd, garbage); });
    o = call(g.settings(5));
    REQUIRE_FALSE(o.r.has_value());
    CHECK(o.r.error().code == backend_errc::bad_response);
    CHECK(g.connections == 1);
  }
  hostile_server redirect([](int fd, const std::atomic<bool>&) {
    send_all(fd, "HTTP/1.1 302 Found\r\nLocation: http://127.0.0.1:9/\r\nContent-Length: 0\r\n\r\n");
  });
  o = call(redirect.settings(5));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_request);  // not followed, not retried
  CHECK(redirect.connections == 1);
}

TEST_CASE("hostile server: a reset or closed connection is unavailable (retried), not a timeout") {
  hostile_server reset([](int fd, const std::atomic<bool>&) {
    linger l{1, 0};  // close with RST
    ::setsockopt(fd, SOL_SOCKET, SO_LINGER, &l, sizeof l);
  });
  auto o = call(reset.settings(5));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::unavailable);
  CHECK(o.r.error().message.find("reset") != std::string::npos);
  CHECK(reset.connections == 3);
  hostile_server closed([](int, const std::atomic<bool>&) {});
  o = call(closed.settings(5));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::unavailable);
  CHECK(o.r.error().message.find("closed") != std::string::npos);
  hostile_server cut([](int fd, const std::atomic<bool>&) { send_all(fd, "HTTP/1.1 200 OK\r\nContent-Length: 100\r\n\r\n{\"cho"); });
  o = call(cut.settings(5));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::unavailable);
  CHECK(o.seconds < 2);
}

TEST_CASE("the call deadline covers Retry-After: a long wait is not started") {
  hostile_server srv([](int fd, const std::atomic<bool>&) {
    send_all(fd, "HTTP/1.1 429 Too Many Requests\r\nRetry-After: 25\r\nContent-Length: 0\r\n\r\n");
  });
  auto s = srv.settings(3);
  s.max_attempts = 4;
  const auto o = call(s);
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::rate_limited);
  CHECK(o.seconds < 1.0);
  CHECK(srv.connections == 1);
  // Simulated waits count against the deadline too: 4 attempts x 1.5 s > 3 s.
  hostile_server busy([](int fd, const std::atomic<bool>&) {
    send_all(fd, "HTTP/1.1 503 Busy\r\nRetry-After: 1.5\r\nContent-Length: 0\r\n\r\n");
  });
  auto b = busy.settings(3);
  b.max_attempts = 4;
  std::vector<double> waits;
  b.sleep = [&](double w) { waits.push_back(w); };
  const auto o2 = call(b);
  REQUIRE_FALSE(o2.r.has_value());
  CHECK(o2.r.error().code == backend_errc::server_error);
  CHECK(waits.size() == 1);
}

TEST_CASE("http_wire: URLs and request headers are checked") {
  using detail::wire::parse_http_url;
  CHECK(parse_http_url("http://127.0.0.1:8080")->port == "8080");
  CHECK(parse_http_url("http://localhost/v1/")->prefix == "/v1");
  CHECK(parse_http_url("http://[::1]:9000")->host == "::1");
  for (const char* bad : {"https://x", "http://", "http://a:b", "http://u@h", "http://h:123456", "ftp://h"})
    CHECK_FALSE(parse_http_url(bad).has_value());
  hostile_server srv([](int fd, const std::atomic<bool>&) { send_all(fd, ok_head("{}")); });
  auto s = srv.settings(3);
  s.extra_headers["X-Evil"] = "a\r\nInjected: 1";
  const auto o = call(s);
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::invalid_settings);  // refused by http_client_settings::validate, before any connection
  CHECK(srv.connections == 0);
}
