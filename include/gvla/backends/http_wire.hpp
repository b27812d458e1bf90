// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief A small, bounded HTTP/1.1 client for model servers over `http://` and
/// `https://`: one POST per connection (`Connection: close`), every wait bounded by a
/// deadline, every byte count bounded by a limit. `backends/http_llm.hpp` sends every
/// request through it.
///
/// Why not cpp-httplib: Debian's compiled build reads headers without a size limit, has no
/// overall deadline (a 1 byte/s drip resets its read timeout at every byte), reads a
/// whole body before a size check can refuse it, and reports a reset connection as a
/// read timeout.
///
/// What it guarantees (each a `wire_failure` kind, for the caller to map to its codes):
///  - the whole exchange (connect, TLS handshake, send, status line, headers, body) ends
///    by `deadline`; no single wait is longer than `idle_timeout` either (`timeout`);
///  - the status line and headers together are at most `max_header_bytes` and the body at
///    most `max_body_bytes`, raw or chunked; a larger `Content-Length` is refused before
///    any byte of the body is read (`too_large`), so memory stays within the two limits;
///  - a refused or unreachable server is `connect`; a connection reset (RST) is `reset`;
///    a server that closes before the end of the answer is `closed`;
///  - a status line that is not `HTTP/1.x NNN ...`, a malformed header, a bad chunk size
///    or a bad Content-Length is `bad_response`. `1xx` interim answers are skipped.
///    Redirects are not followed (the caller sees the 3xx status).
///  - Header values given by the caller must not contain CR or LF (`bad_request`).
///
/// TLS (`https://`, OpenSSL): TLS 1.2 or later, SNI with the host name, and by default the
/// server's certificate verified against the system's trust store (or `tls_options::ca_file`)
/// and matched to the host (a DNS name, or an IP address against the certificate's IP
/// entries), as curl does. A failed handshake or verification is `tls` (not retried by
/// the caller: the server's certificate does not change between tries). OpenSSL only
/// transforms bytes here (memory BIOs): every socket read and write goes through the same
/// deadline and limits as plain HTTP. A server that closes without TLS's close_notify is
/// taken as an end of stream, as plain TCP (the body's framing is still checked).
///
/// POSIX sockets (poll, non-blocking connect). Thread-safe: no shared state.

#include <tl/expected.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <unistd.h>

#include <openssl/err.h>
#include <openssl/ssl.h>
#include <openssl/x509v3.h>

#include <memory>

namespace gvla::detail::wire {

using clock = std::chrono::steady_clock;

/// @brief Why an exchange failed.
enum class wire_failure : unsigned char { connect, timeout, reset, closed, too_large, bad_response, bad_request, tls };

struct wire_error {
  wire_failure kind;
  std::string message;
};

/// @brief An answer: status, headers (names lower-cased), body.
struct wire_response {
  int status{0};
  std::vector<std::pair<std::string, std::string>> headers;
  std::string body;
  [[nodiscard]] std::optional<std::string> header(std::string_view lower_name) const {
    for (const auto& [k, v] : headers)
      if (k == lower_name) return v;
    return std::nullopt;
  }
};

/// @brief The limits of one exchange.
struct wire_limits {
  std::size_t max_header_bytes{100u << 10};  ///< status line + headers, bytes (curl's limit is 100 KiB too)
  std::size_t max_body_bytes{16u << 20};     ///< decoded body, bytes
};

/// @brief How an `https://` server is trusted.
struct tls_options {
  bool verify_peer{true};  ///< verify the certificate chain and the host name (false: encrypt only)
  std::string ca_file{};   ///< PEM file of trusted certificates; empty = the system's trust store
};

/// @brief `http[s]://host[:port][/prefix]` split up.
struct http_url {
  std::string host;
  std::string port{"80"};
  std::string prefix;  ///< path prefix without a trailing '/', may be empty
  bool tls{false};     ///< `https://` (default port 443)
};

/// @return the parts, or `std::nullopt` when `base` is not an `http://` or `https://` URL
/// with a host, an optional numeric port and no user information.
[[nodiscard]] inline std::optional<http_url> parse_http_url(std::string_view base) {
  http_url u;
  std::string_view scheme = "http://";
  if (base.starts_with("https://")) {
    scheme = "https://";
    u.tls = true;
    u.port = "443";
  }
  if (base.size() <= scheme.size() || base.substr(0, scheme.size()) != scheme) return std::nullopt;
  std::string_view rest = base.substr(scheme.size());
  const auto slash = rest.find('/');
  std::string_view authority = rest.substr(0, slash);
  if (slash != std::string_view::npos) u.prefix = std::string(rest.substr(slash));
  while (!u.prefix.empty() && u.prefix.back() == '/') u.prefix.pop_back();
  if (authority.empty() || authority.find('@') != std::string_view::npos) return std::nullopt;
  if (authority.front() == '[') {  // [v6]:port
    const auto close = authority.find(']');
    if (close == std::string_view::npos) return std::nullopt;
    u.host = std::string(authority.substr(1, close - 1));
    authority.remove_prefix(close + 1);
    if (!authority.empty()) {
      if (authority.front() != ':') return std::nullopt;
      u.port = std::string(authority.substr(1));
    }
  } else if (const auto colon = authority.rfind(':'); colon != std::string_view::npos) {
    u.host = std::string(authority.substr(0, colon));
    u.port = std::string(authority.substr(colon + 1));
  } else {
    u.host = std::string(authority);
  }
  if (u.host.empty() || u.port.empty() || u.port.size() > 5 ||
      !std::all_of(u.port.begin(), u.port.end(), [](char c) { return c >= '0' && c <= '9'; }))
    return std::nullopt;
  for (char c : u.host)
    if (static_cast<unsigned char>(c) <= 0x20 || c == '/' || c == '?' || c == '#') return std::nullopt;
  return u;
}

namespace impl {

class socket_fd {
 public:
  explicit socket_fd(int fd = -1) : fd_(fd) {}
  socket_fd(const socket_fd&) = delete;
  socket_fd& operator=(const socket_fd&) = delete;
  socket_fd(socket_fd&& o) noexcept : fd_(std::exchange(o.fd_, -1)) {}
  socket_fd& operator=(socket_fd&& o) noexcept {
    std::swap(fd_, o.fd_);
    return *this;
  }
  ~socket_fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  [[nodiscard]] int get() const noexcept { return fd_; }

 private:
  int fd_;
};

inline tl::unexpected<wire_error> fail(wire_failure k, std::string m) { return tl::unexpected<wire_error>(wire_error{k, std::move(m)}); }

/// Milliseconds to wait now: the smaller of the time to the deadline and the idle timeout.
inline int wait_ms(clock::time_point deadline, double idle_s) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - clock::now()).count();
  const double idle_ms = std::clamp(idle_s, 0.0, 1e7) * 1e3;
  const double ms = std::min(static_cast<double>(std::max<long long>(left, 0)), idle_ms);
  return static_cast<int>(std::clamp(ms, 0.0, 2.0e9));
}

/// Waits for `events` on `fd`; false when the wait timed out (deadline or idle).
inline tl::expected<void, wire_error> wait_for(int fd, short events, clock::time_point deadline, double idle_s, const char* what) {
  for (;;) {
    const int ms = wait_ms(deadline, idle_s);
    if (ms <= 0) return fail(wire_failure::timeout, std::string("no progress ") + what + " before the deadline");
    pollfd p{fd, events, 0};
    const int r = ::poll(&p, 1, ms);
    if (r > 0) return {};
    if (r == 0) {
      const bool at_deadline = clock::now() >= deadline;
      return fail(wire_failure::timeout, std::string(at_deadline ? "the call deadline passed " : "idle timeout ") + what);
    }
    if (errno != EINTR) return fail(wire_failure::reset, std::string("poll failed ") + what + ": " + std::strerror(errno));
  }
}

inline tl::expected<socket_fd, wire_error> connect_to(const http_url& u, clock::time_point deadline, double connect_s) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  if (const int rc = ::getaddrinfo(u.host.c_str(), u.port.c_str(), &hints, &res); rc != 0)
    return fail(wire_failure::connect, "cannot resolve " + u.host + ": " + ::gai_strerror(rc));
  struct freer {
    addrinfo* r;
    ~freer() { ::freeaddrinfo(r); }
  } guard{res};
  std::string last = "no address";
  const auto connect_deadline = std::min(deadline, clock::now() + std::chrono::microseconds(static_cast<long long>(
                                                                      std::clamp(connect_s, 0.0, 1e7) * 1e6)));
  for (addrinfo* a = res; a; a = a->ai_next) {
    socket_fd s(::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol));
    if (s.get() < 0) {
      last = std::strerror(errno);
      continue;
    }
    if (::connect(s.get(), a->ai_addr, a->ai_addrlen) != 0 && errno != EINPROGRESS) {
      last = std::strerror(errno);
      continue;
    }
    auto w = wait_for(s.get(), POLLOUT, connect_deadline, 1e7, "while connecting");
    if (!w) {
      if (clock::now() >= deadline) return fail(wire_failure::timeout, w.error().message);
      last = "connect timed out";
      continue;
    }
    int err = 0;
    socklen_t len = sizeof err;
    if (::getsockopt(s.get(), SOL_SOCKET, SO_ERROR, &err, &len) != 0 || err != 0) {
      last = std::strerror(err ? err : errno);
      continue;
    }
    return s;
  }
  return fail(wire_failure::connect, "cannot connect to " + u.host + ":" + u.port + ": " + last);
}

inline tl::expected<void, wire_error> send_all(int fd, std::string_view data, clock::time_point deadline, double idle_s) {
  std::size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::send(fd, data.data() + done, data.size() - done, MSG_NOSIGNAL);
    if (n > 0) {
      done += static_cast<std::size_t>(n);
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      if (auto w = wait_for(fd, POLLOUT, deadline, idle_s, "while sending the request"); !w) return w;
      continue;
    }
    if (errno == ECONNRESET || errno == EPIPE) return fail(wire_failure::reset, "connection reset while sending the request");
    return fail(wire_failure::reset, std::string("send failed: ") + std::strerror(errno));
  }
  return {};
}

/// Appends what the socket has (at most 64 KiB, waiting for it within the deadline and the
/// idle timeout) to `out`; false at the end of the stream.
inline tl::expected<bool, wire_error> recv_some(int fd, std::string& out, clock::time_point deadline, double idle_s,
                                                const char* what) {
  char chunk[1 << 16];
  for (;;) {
    const ssize_t n = ::recv(fd, chunk, sizeof chunk, 0);
    if (n > 0) {
      out.append(chunk, static_cast<std::size_t>(n));
      return true;
    }
    if (n == 0) return false;
    if (errno == EINTR) continue;
    if (errno == EAGAIN || errno == EWOULDBLOCK) {
      if (auto w = wait_for(fd, POLLIN, deadline, idle_s, what); !w) return tl::unexpected<wire_error>(w.error());
      continue;
    }
    if (errno == ECONNRESET) return fail(wire_failure::reset, std::string("connection reset ") + what);
    return fail(wire_failure::reset, std::string("recv failed ") + what + ": " + std::strerror(errno));
  }
}

struct openssl_free {
  void operator()(SSL_CTX* p) const noexcept { SSL_CTX_free(p); }
  void operator()(SSL* p) const noexcept { SSL_free(p); }
};

/// OpenSSL's queued errors of this thread as one line (and the queue emptied).
inline std::string openssl_errors() {
  std::string m;
  while (const unsigned long e = ERR_get_error()) {
    char line[256];
    ERR_error_string_n(e, line, sizeof line);
    if (!m.empty()) m += "; ";
    m += line;
  }
  return m.empty() ? std::string("no detail from OpenSSL") : m;
}

/// One connection: the socket, with a TLS session over memory BIOs for `https://`. Every
/// byte on the wire goes through `send_all` / `recv_some`, so TLS has the same deadline,
/// idle timeouts and limits as plain HTTP.
class channel {
 public:
  channel(socket_fd s, clock::time_point deadline, double read_idle_s, double send_idle_s)
      : s_(std::move(s)), deadline_(deadline), read_idle_s_(read_idle_s), send_idle_s_(send_idle_s) {}

  /// The TLS handshake (SNI, and verification unless `t.verify_peer` is false).
  tl::expected<void, wire_error> start_tls(const std::string& host, const tls_options& t) {
    ERR_clear_error();
    ctx_.reset(SSL_CTX_new(TLS_client_method()));
    if (!ctx_) return fail(wire_failure::tls, "cannot create a TLS context: " + openssl_errors());
    SSL_CTX_set_min_proto_version(ctx_.get(), TLS1_2_VERSION);
    if (t.verify_peer) {
      const int loaded = t.ca_file.empty() ? SSL_CTX_set_default_verify_paths(ctx_.get())
                                           : SSL_CTX_load_verify_locations(ctx_.get(), t.ca_file.c_str(), nullptr);
      if (loaded != 1)
        return fail(wire_failure::tls, "cannot load the trusted certificates from " +
                                           (t.ca_file.empty() ? std::string("the system's store") : "'" + t.ca_file + "'") +
                                           ": " + openssl_errors());
      SSL_CTX_set_verify(ctx_.get(), SSL_VERIFY_PEER, nullptr);
    }
    ssl_.reset(SSL_new(ctx_.get()));
    BIO* rbio = BIO_new(BIO_s_mem());
    BIO* wbio = BIO_new(BIO_s_mem());
    if (!ssl_ || !rbio || !wbio) {
      BIO_free(rbio);
      BIO_free(wbio);
      return fail(wire_failure::tls, "cannot create a TLS session: " + openssl_errors());
    }
    SSL_set_bio(ssl_.get(), rbio, wbio);  // the session owns both
    rbio_ = rbio;
    wbio_ = wbio;
    SSL_set_options(ssl_.get(), SSL_OP_IGNORE_UNEXPECTED_EOF);  // no close_notify = end of stream, as TCP
    unsigned char addr[16];
    const bool is_ip = ::inet_pton(AF_INET, host.c_str(), addr) == 1 || ::inet_pton(AF_INET6, host.c_str(), addr) == 1;
    if (!is_ip && SSL_set_tlsext_host_name(ssl_.get(), host.c_str()) != 1)
      return fail(wire_failure::tls, "cannot send the host name '" + host + "' (SNI): " + openssl_errors());
    if (t.verify_peer) {
      const int set = is_ip ? X509_VERIFY_PARAM_set1_ip_asc(SSL_get0_param(ssl_.get()), host.c_str())
                            : SSL_set1_host(ssl_.get(), host.c_str());
      if (set != 1) return fail(wire_failure::tls, "cannot check the certificate against '" + host + "': " + openssl_errors());
    }
    SSL_set_connect_state(ssl_.get());
    for (;;) {
      ERR_clear_error();
      const int r = SSL_do_handshake(ssl_.get());
      if (auto f = flush_tls(); !f) return f;
      if (r == 1) return {};
      const int e = SSL_get_error(ssl_.get(), r);
      if (e == SSL_ERROR_WANT_READ) {
        auto more = pull("during the TLS handshake");
        if (!more) return tl::unexpected<wire_error>(more.error());
        if (!*more) return fail(wire_failure::closed, "the server closed the connection during the TLS handshake");
        continue;
      }
      std::string why = openssl_errors();
      if (const long v = SSL_get_verify_result(ssl_.get()); v != X509_V_OK)
        why = std::string("certificate verification failed: ") + X509_verify_cert_error_string(v) + " (" + why + ")";
      return fail(wire_failure::tls, "TLS handshake with " + host + " failed: " + why);
    }
  }

  /// Sends all of `data` (encrypted for TLS), in pieces of at most 64 KiB.
  tl::expected<void, wire_error> send(std::string_view data) {
    if (!ssl_) return send_all(s_.get(), data, deadline_, send_idle_s_);
    while (!data.empty()) {
      const int piece = static_cast<int>(std::min<std::size_t>(data.size(), 1u << 16));
      ERR_clear_error();
      const int n = SSL_write(ssl_.get(), data.data(), piece);
      if (n <= 0) return fail(wire_failure::tls, "TLS write failed: " + openssl_errors());
      data.remove_prefix(static_cast<std::size_t>(n));
      if (auto f = flush_tls(); !f) return f;
    }
    return {};
  }

  /// Appends received (decrypted) bytes to `out`, at most 64 KiB; false at the end of the stream.
  tl::expected<bool, wire_error> recv(std::string& out, const char* what) {
    if (!ssl_) return recv_some(s_.get(), out, deadline_, read_idle_s_, what);
    for (;;) {
      char chunk[1 << 16];
      ERR_clear_error();
      const int n = SSL_read(ssl_.get(), chunk, sizeof chunk);
      if (n > 0) {
        out.append(chunk, static_cast<std::size_t>(n));
        return true;
      }
      const int e = SSL_get_error(ssl_.get(), n);
      if (e == SSL_ERROR_ZERO_RETURN) return false;
      if (e == SSL_ERROR_WANT_READ && !eof_) {
        if (auto f = flush_tls(); !f) return tl::unexpected<wire_error>(f.error());  // e.g. a key update's answer
        auto more = pull(what);
        if (!more) return tl::unexpected<wire_error>(more.error());
        continue;
      }
      if (eof_ && (e == SSL_ERROR_WANT_READ || e == SSL_ERROR_SYSCALL)) return false;
      return fail(wire_failure::tls, std::string("TLS read failed ") + what + ": " + openssl_errors());
    }
  }

 private:
  // Moves what the session wrote into its output BIO to the socket.
  tl::expected<void, wire_error> flush_tls() {
    char out[1 << 14];
    for (;;) {
      const int n = BIO_read(wbio_, out, sizeof out);
      if (n <= 0) return {};
      if (auto w = send_all(s_.get(), std::string_view(out, static_cast<std::size_t>(n)), deadline_, send_idle_s_); !w)
        return w;
    }
  }
  // Reads from the socket into the session's input BIO; false (and the BIO marked at its
  // end) at the end of the stream.
  tl::expected<bool, wire_error> pull(const char* what) {
    raw_.clear();
    auto more = recv_some(s_.get(), raw_, deadline_, read_idle_s_, what);
    if (!more) return more;
    if (!*more) {
      eof_ = true;
      BIO_set_mem_eof_return(rbio_, 0);
      return false;
    }
    if (BIO_write(rbio_, raw_.data(), static_cast<int>(raw_.size())) != static_cast<int>(raw_.size()))
      return fail(wire_failure::tls, "cannot buffer received TLS bytes: " + openssl_errors());
    return true;
  }

  socket_fd s_;
  clock::time_point deadline_;
  double read_idle_s_, send_idle_s_;
  std::unique_ptr<SSL_CTX, openssl_free> ctx_;
  std::unique_ptr<SSL, openssl_free> ssl_;
  BIO* rbio_{nullptr};  // owned by ssl_
  BIO* wbio_{nullptr};  // owned by ssl_
  std::string raw_;
  bool eof_{false};
};

/// Buffered reads from a channel.
class reader {
 public:
  explicit reader(channel& c) : c_(c) {}

  /// Reads more bytes into the buffer (at most 64 KiB); false at the end of the stream.
  tl::expected<bool, wire_error> fill(const char* what) { return c_.recv(buf_, what); }
  std::string& buffer() noexcept { return buf_; }

 private:
  channel& c_;
  std::string buf_;
};

inline std::string lower(std::string_view s) {
  std::string o(s);
  for (char& c : o) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return o;
}

inline std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

/// Parses the head (status line + headers, without the final CRLF CRLF).
inline tl::expected<wire_response, wire_error> parse_head(std::string_view head) {
  wire_response r;
  const auto eol = head.find("\r\n");
  const std::string_view status_line = head.substr(0, eol);
  if (status_line.size() < 12 || status_line.substr(0, 7) != "HTTP/1." || (status_line[7] != '0' && status_line[7] != '1') ||
      status_line[8] != ' ' || (status_line.size() > 12 && status_line[12] != ' '))
    return fail(wire_failure::bad_response, "not an HTTP/1.x status line");
  int status = 0;
  const auto sc = std::from_chars(status_line.data() + 9, status_line.data() + 12, status);
  if (sc.ec != std::errc{} || sc.ptr != status_line.data() + 12 || status < 100 || status > 599)
    return fail(wire_failure::bad_response, "bad status code in the status line");
  r.status = status;
  std::size_t pos = eol == std::string_view::npos ? head.size() : eol + 2;
  while (pos < head.size()) {
    auto e = head.find("\r\n", pos);
    if (e == std::string_view::npos) e = head.size();
    const std::string_view line = head.substr(pos, e - pos);
    pos = e + 2;
    const auto colon = line.find(':');
    if (colon == 0 || colon == std::string_view::npos || line.front() == ' ' || line.front() == '\t')
      return fail(wire_failure::bad_response, "malformed header line");
    r.headers.emplace_back(lower(line.substr(0, colon)), std::string(trim(line.substr(colon + 1))));
  }
  return r;
}

}  // namespace impl

/// @brief One POST; see the file doc for the guarantees.
/// @param[in] u the server; `path` is appended to `u.prefix`.
/// @param[in] headers extra request headers (no CR/LF in names or values).
/// @param[in] deadline the whole exchange ends by then.
/// @param[in] connect_s, idle_s the longest connect, and the longest wait for any progress
/// while reading (`send_idle_s` while sending; default `idle_s`).
/// @param[in] tls how an `https://` server is trusted (ignored for `http://`).
[[nodiscard]] inline tl::expected<wire_response, wire_error> post(const http_url& u, const std::string& path,
                                                                  const std::vector<std::pair<std::string, std::string>>& headers,
                                                                  std::string_view body, const std::string& content_type,
                                                                  clock::time_point deadline, double connect_s, double idle_s,
                                                                  const wire_limits& limits = {}, const tls_options& tls = {},
                                                                  std::optional<double> send_idle_s = std::nullopt) {
  using impl::fail;
  const auto clean = [](std::string_view s) { return s.find_first_of("\r\n") == std::string_view::npos; };
  std::string req = "POST " + u.prefix + path + " HTTP/1.1\r\nHost: " +
                    (u.host.find(':') != std::string::npos ? "[" + u.host + "]" : u.host) + ":" + u.port +
                    "\r\nContent-Type: " + content_type + "\r\nContent-Length: " + std::to_string(body.size()) +
                    "\r\nAccept: application/json\r\nConnection: close\r\n";
  if (!clean(path) || path.find(' ') != std::string::npos || !clean(content_type))
    return fail(wire_failure::bad_request, "the request path or content type holds a space or a line break");
  for (const auto& [k, v] : headers) {
    if (!clean(k) || !clean(v) || k.empty() || k.find(':') != std::string::npos)
      return fail(wire_failure::bad_request, "a request header holds a line break or a colon in its name");
    req += k + ": " + v + "\r\n";
  }
  req += "\r\n";
  auto s = impl::connect_to(u, deadline, connect_s);
  if (!s) return tl::unexpected<wire_error>(s.error());
  impl::channel ch(std::move(*s), deadline, idle_s, send_idle_s.value_or(idle_s));
  if (u.tls)
    if (auto t = ch.start_tls(u.host, tls); !t) return tl::unexpected<wire_error>(t.error());
  if (auto w = ch.send(req); !w) return tl::unexpected<wire_error>(w.error());
  if (auto w = ch.send(body); !w) return tl::unexpected<wire_error>(w.error());

  impl::reader in(ch);
  std::string& buf = in.buffer();
  wire_response resp;
  std::size_t head_total = 0;
  for (;;) {  // the head; 1xx interim answers are skipped (their size counts against the limit)
    std::size_t end;
    while ((end = buf.find("\r\n\r\n")) == std::string::npos) {
      if (head_total + buf.size() > limits.max_header_bytes)
        return fail(wire_failure::too_large, "response headers larger than " + std::to_string(limits.max_header_bytes) + " bytes");
      auto more = in.fill("while reading the response headers");
      if (!more) return tl::unexpected<wire_error>(more.error());
      if (!*more)
        return fail(buf.empty() && head_total == 0 ? wire_failure::closed : wire_failure::bad_response,
                    buf.empty() && head_total == 0 ? "the server closed the connection without an answer"
                                                   : "the server closed the connection inside the response headers");
    }
    if (head_total + end + 4 > limits.max_header_bytes)
      return fail(wire_failure::too_large, "response headers larger than " + std::to_string(limits.max_header_bytes) + " bytes");
    auto head = impl::parse_head(std::string_view(buf).substr(0, end));
    if (!head) return tl::unexpected<wire_error>(head.error());
    head_total += end + 4;
    buf.erase(0, end + 4);
    if (head->status >= 100 && head->status < 200) continue;
    resp = std::move(*head);
    break;
  }
  const auto too_big = [&] {
    return fail(wire_failure::too_large, "response body larger than " + std::to_string(limits.max_body_bytes) + " bytes");
  };
  const auto te = resp.header("transfer-encoding");
  if (te && impl::lower(*te).find("chunked") != std::string::npos) {
    std::size_t pos = 0;  // parse position in buf; decoded bytes go to resp.body
    for (;;) {
      std::size_t eol;
      while ((eol = buf.find("\r\n", pos)) == std::string::npos) {
        if (buf.size() - pos > 1024) return fail(wire_failure::bad_response, "a chunk size line longer than 1 KiB");
        auto more = in.fill("while reading a chunked body");
        if (!more) return tl::unexpected<wire_error>(more.error());
        if (!*more) return fail(wire_failure::closed, "the server closed the connection inside a chunked body");
      }
      std::string_view size_line = std::string_view(buf).substr(pos, eol - pos);
      if (const auto semi = size_line.find(';'); semi != std::string_view::npos) size_line = size_line.substr(0, semi);
      size_line = impl::trim(size_line);
      std::uint64_t n = 0;
      const auto r = std::from_chars(size_line.data(), size_line.data() + size_line.size(), n, 16);
      if (size_line.empty() || r.ec != std::errc{} || r.ptr != size_line.data() + size_line.size())
        return fail(wire_failure::bad_response, "bad chunk size");
      if (n > limits.max_body_bytes || resp.body.size() + n > limits.max_body_bytes) return too_big();
      pos = eol + 2;
      if (n == 0) break;  // trailers (if any) are not read: the connection is closed anyway
      while (buf.size() - pos < n + 2) {
        if (pos > 0) {
          buf.erase(0, pos);
          pos = 0;
        }
        auto more = in.fill("while reading a chunked body");
        if (!more) return tl::unexpected<wire_error>(more.error());
        if (!*more) return fail(wire_failure::closed, "the server closed the connection inside a chunk");
      }
      resp.body.append(buf, pos, static_cast<std::size_t>(n));
      if (buf.compare(pos + static_cast<std::size_t>(n), 2, "\r\n") != 0) return fail(wire_failure::bad_response, "a chunk does not end in CRLF");
      pos += static_cast<std::size_t>(n) + 2;
      buf.erase(0, pos);
      pos = 0;
    }
    return resp;
  }
  if (const auto cl = resp.header("content-length")) {
    std::uint64_t n = 0;
    const auto r = std::from_chars(cl->data(), cl->data() + cl->size(), n);
    if (cl->empty() || r.ec != std::errc{} || r.ptr != cl->data() + cl->size())
      return fail(wire_failure::bad_response, "bad Content-Length");
    if (n > limits.max_body_bytes) return too_big();
    while (buf.size() < n) {
      auto more = in.fill("while reading the response body");
      if (!more) return tl::unexpected<wire_error>(more.error());
      if (!*more) return fail(wire_failure::closed, "the server closed the connection before the end of the body");
    }
    buf.resize(static_cast<std::size_t>(n));
    resp.body = std::move(buf);
    return resp;
  }
  for (;;) {  // no length: the body ends when the server closes
    if (buf.size() > limits.max_body_bytes) return too_big();
    auto more = in.fill("while reading the response body");
    if (!more) return tl::unexpected<wire_error>(more.error());
    if (!*more) break;
  }
  if (buf.size() > limits.max_body_bytes) return too_big();
  resp.body = std::move(buf);
  return resp;
}

}  // namespace gvla::detail::wire
