// SPDX-License-Identifier: Apache-2.0
// The bounded HTTP client against hostile servers on 127.0.0.1 (raw sockets): each ends
// within its deadline with a coded error, and memory stays bounded.
#include "gvla/backends/http_llm.hpp"
#include "gvla/backends/http_wire.hpp"

#include "http/http_test_util.hpp"

#include <doctest/doctest.h>

#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/ssl.h>
#include <openssl/x509v3.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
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
  CHECK(parse_http_url("https://api.example.com/v1")->port == "443");
  CHECK(parse_http_url("https://api.example.com/v1")->tls);
  CHECK_FALSE(parse_http_url("http://h")->tls);
  for (const char* bad : {"https://", "http://", "http://a:b", "http://u@h", "https://u@h", "http://h:123456", "ftp://h"})
    CHECK_FALSE(parse_http_url(bad).has_value());
  hostile_server srv([](int fd, const std::atomic<bool>&) { send_all(fd, ok_head("{}")); });
  auto s = srv.settings(3);
  s.extra_headers["X-Evil"] = "a\r\nInjected: 1";
  const auto o = call(s);
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::invalid_settings);  // refused by http_client_settings::validate, before any connection
  CHECK(srv.connections == 0);
}

// ---------------------------------------------------------------------------------------
// https://: the same transport under TLS, against a loopback TLS server whose self-signed
// certificate (for IP 127.0.0.1) is made in-process.

namespace {

/// A self-signed P-256 certificate for IP 127.0.0.1 and its key, made once; the
/// certificate is also written as a PEM file (the client's `tls_ca_file`).
struct test_identity {
  EVP_PKEY* key{nullptr};
  X509* cert{nullptr};
  std::string pem_path;
  test_identity() {
    key = EVP_EC_gen("P-256");
    REQUIRE(key != nullptr);
    cert = X509_new();
    REQUIRE(cert != nullptr);
    X509_set_version(cert, 2);
    ASN1_INTEGER_set(X509_get_serialNumber(cert), 1);
    X509_gmtime_adj(X509_getm_notBefore(cert), -3600);
    X509_gmtime_adj(X509_getm_notAfter(cert), 86400);
    X509_set_pubkey(cert, key);
    X509_NAME* name = X509_get_subject_name(cert);
    X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC, reinterpret_cast<const unsigned char*>("gvla loopback"), -1, -1, 0);
    X509_set_issuer_name(cert, name);
    X509V3_CTX ctx;
    X509V3_set_ctx_nodb(&ctx);
    X509V3_set_ctx(&ctx, cert, cert, nullptr, nullptr, 0);
    for (const auto& [nid, value] : {std::pair{NID_subject_alt_name, "IP:127.0.0.1"}, std::pair{NID_basic_constraints, "critical,CA:TRUE"}}) {
      X509_EXTENSION* ext = X509V3_EXT_conf_nid(nullptr, &ctx, nid, value);
      REQUIRE(ext != nullptr);
      X509_add_ext(cert, ext, -1);
      X509_EXTENSION_free(ext);
    }
    REQUIRE(X509_sign(cert, key, EVP_sha256()) > 0);
    pem_path = std::string(GVLA_TEST_BINARY_DIR) + "/http_loopback_cert_" + std::to_string(::getpid()) + ".pem";
    std::FILE* f = std::fopen(pem_path.c_str(), "wb");
    REQUIRE(f != nullptr);
    PEM_write_X509(f, cert);
    std::fclose(f);
  }
  ~test_identity() {
    std::remove(pem_path.c_str());
    X509_free(cert);
    EVP_PKEY_free(key);
  }
  test_identity(const test_identity&) = delete;
  test_identity& operator=(const test_identity&) = delete;
};

const test_identity& identity() {
  static const test_identity id;
  return id;
}

/// A TLS server on 127.0.0.1: per connection, the handshake, the request read, then
/// `behave(send, stop)`; `send` writes through TLS and is false once the client is gone.
class tls_server {
 public:
  using sender = std::function<bool(const std::string&)>;
  using behaviour = std::function<void(const sender& send, const std::atomic<bool>& stop)>;
  explicit tls_server(behaviour b) : behave_(std::move(b)) {
    std::signal(SIGPIPE, SIG_IGN);  // SSL_write to a client that left (this test program only)
    ctx_ = SSL_CTX_new(TLS_server_method());
    REQUIRE(ctx_ != nullptr);
    REQUIRE(SSL_CTX_use_certificate(ctx_, identity().cert) == 1);
    REQUIRE(SSL_CTX_use_PrivateKey(ctx_, identity().key) == 1);
    listen_fd_ = gvla::test::listen_on_loopback(port);
    thread_ = std::thread([this] { run(); });
  }
  ~tls_server() {
    stop_ = true;
    thread_.join();
    ::close(listen_fd_);
    SSL_CTX_free(ctx_);
  }
  tls_server(const tls_server&) = delete;
  tls_server& operator=(const tls_server&) = delete;

  [[nodiscard]] http_client_settings settings(double call_s, const std::string& host = "127.0.0.1") const {
    auto s = gvla::test::short_settings("https://" + host + ":" + std::to_string(port), call_s);
    s.tls_ca_file = identity().pem_path;
    return s;
  }

  int port{0};
  std::atomic<int> connections{0}, handshakes{0};
  std::string last_request;  // read after the client call returned

 private:
  void run() {
    gvla::test::accept_until(listen_fd_, stop_, connections, [this](int fd) {
      timeval tv{0, 300000};  // blocking, each read or write at most 0.3 s
      ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
      ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
      SSL* ssl = SSL_new(ctx_);
      SSL_set_fd(ssl, fd);
      if (SSL_accept(ssl) == 1) {
        ++handshakes;
        read_request(ssl);
        const sender send = [&](const std::string& s) {
          std::size_t done = 0;
          while (done < s.size()) {
            const int n = SSL_write(ssl, s.data() + done, static_cast<int>(std::min<std::size_t>(s.size() - done, 1 << 16)));
            if (n <= 0) return false;
            done += static_cast<std::size_t>(n);
          }
          return true;
        };
        behave_(send, stop_);
        SSL_shutdown(ssl);
      }
      ERR_clear_error();
      SSL_free(ssl);
    });
  }
  void read_request(SSL* ssl) {
    last_request = gvla::test::read_request_with([ssl](char* buf, std::size_t cap) -> long {
      const int n = SSL_read(ssl, buf, static_cast<int>(cap));
      return n > 0 ? n : -1;
    });
  }

  behaviour behave_;
  SSL_CTX* ctx_{nullptr};
  int listen_fd_{-1};
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace

TEST_CASE("https: a verified answer; an unknown certificate, a wrong host name and a plain server are refused, not retried") {
  const std::string answer = gvla::test::chat_body("over TLS");
  tls_server srv([&](const tls_server::sender& send, const std::atomic<bool>&) { send(ok_head(answer)); });

  auto o = call(srv.settings(5));
  REQUIRE_MESSAGE(o.r.has_value(), o.r.error().message);
  CHECK(o.r->text == "over TLS");
  CHECK(srv.last_request.find("POST /v1/chat/completions HTTP/1.1") == 0);
  CHECK(srv.last_request.find("\"content\":\"plan\"") != std::string::npos);

  auto untrusted = srv.settings(5);
  untrusted.tls_ca_file.clear();  // the system's store does not know the loopback certificate
  const int before = srv.connections;
  o = call(untrusted);
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::unavailable);
  CHECK(o.r.error().message.find("certificate verification failed") != std::string::npos);
  CHECK(srv.connections == before + 1);  // not retried
  MESSAGE("untrusted: " << o.r.error().message);

  auto unverified = untrusted;
  unverified.tls_verify_peer = false;
  o = call(unverified);
  REQUIRE_MESSAGE(o.r.has_value(), o.r.error().message);
  CHECK(o.r->text == "over TLS");

  o = call(srv.settings(5, "localhost"));  // the certificate names IP 127.0.0.1, not this host name
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::unavailable);
  CHECK(o.r.error().message.find("certificate verification failed") != std::string::npos);
  MESSAGE("wrong host: " << o.r.error().message);

  hostile_server plain([&](int fd, const std::atomic<bool>&) { send_all(fd, ok_head(answer)); });
  auto at_plain = srv.settings(5);
  at_plain.base_url = "https://127.0.0.1:" + std::to_string(plain.port);
  at_plain.read_timeout_s = 3;  // the raw server answers once its 2 s wait for a request head ends
  o = call(at_plain);
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::unavailable);
  CHECK(o.r.error().message.find("TLS handshake") != std::string::npos);
  CHECK(plain.connections == 1);
  MESSAGE("plain server: " << o.r.error().message);
}

TEST_CASE("https: the header and body limits and the call deadline hold under TLS") {
  tls_server headers([](const tls_server::sender& send, const std::atomic<bool>& stop) {
    if (!send("HTTP/1.1 200 OK\r\n")) return;
    const std::string line = "X-Junk: " + std::string(1000, 'h') + "\r\n";
    for (int i = 0; i < 50000 && !stop; ++i)
      if (!send(line)) return;
  });
  auto o = call(headers.settings(10));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_response);
  CHECK(o.r.error().message.find("headers larger") != std::string::npos);
  CHECK(headers.connections == 1);
  CHECK(o.rss_growth_kib < 64 * 1024);
  MESSAGE("endless headers: " << o.seconds << " s, " << o.r.error().message);

  tls_server chunked([](const tls_server::sender& send, const std::atomic<bool>& stop) {
    if (!send("HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n")) return;
    const std::string chunk = "10000\r\n" + std::string(0x10000, 'x') + "\r\n";
    for (int i = 0; i < 100000 && !stop; ++i)
      if (!send(chunk)) return;
  });
  o = call(chunked.settings(10));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_response);
  CHECK(o.r.error().message.find("body larger") != std::string::npos);
  CHECK(o.rss_growth_kib < 64 * 1024);

  tls_server huge([](const tls_server::sender& send, const std::atomic<bool>&) {
    send("HTTP/1.1 200 OK\r\nContent-Length: 50000000\r\n\r\n" + std::string(1000, 'y'));
  });
  o = call(huge.settings(10));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::bad_response);
  CHECK(o.seconds < 2);

  tls_server drip([](const tls_server::sender& send, const std::atomic<bool>& stop) {
    const std::string text = "HTTP/1.1 200 OK\r\nContent-Length: 100000\r\n\r\n" + std::string(100000, ' ');
    for (std::size_t i = 0; i < text.size() && !stop; ++i) {
      if (!send(text.substr(i, 1))) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  });
  o = call(drip.settings(1.5));
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::timeout);
  CHECK(o.seconds < 1.5 + 0.5);
  MESSAGE("TLS drip: " << o.seconds << " s, " << o.r.error().message);

  // A server that accepts and never starts the handshake: the deadline, not a hang.
  hostile_server silent([](int, const std::atomic<bool>& stop) {
    for (int i = 0; i < 200 && !stop; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  });
  auto s = drip.settings(1.0);
  s.base_url = "https://127.0.0.1:" + std::to_string(silent.port);
  o = call(s);
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::timeout);
  CHECK(o.seconds < 1.0 + 0.5);
}

TEST_CASE("https: the CA file is checked before any connection, and a file that is not PEM is refused") {
  tls_server srv([](const tls_server::sender& send, const std::atomic<bool>&) { send(ok_head("{}")); });
  auto s = srv.settings(3);
  s.tls_ca_file = std::string(GVLA_TEST_BINARY_DIR) + "/no_such_ca.pem";
  auto o = call(s);
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::invalid_settings);
  CHECK(o.r.error().message.find("tls_ca_file") != std::string::npos);
  CHECK(srv.connections == 0);

  const std::string junk = std::string(GVLA_TEST_BINARY_DIR) + "/not_a_ca_" + std::to_string(::getpid()) + ".pem";
  std::FILE* f = std::fopen(junk.c_str(), "wb");
  REQUIRE(f != nullptr);
  std::fputs("this is not a certificate\n", f);
  std::fclose(f);
  s.tls_ca_file = junk;
  o = call(s);
  std::remove(junk.c_str());
  REQUIRE_FALSE(o.r.has_value());
  CHECK(o.r.error().code == backend_errc::unavailable);
  CHECK(o.r.error().message.find("trusted certificates") != std::string::npos);
}
