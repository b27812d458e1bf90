// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief A small, bounded HTTP/1.1 client for plain `http://` model servers: one POST
/// per connection (`Connection: close`), every wait bounded by a deadline, every byte
/// count bounded by a limit. `backends/http_llm.hpp` uses it for `http://` URLs (the
/// usual local llama.cpp / vLLM / Ollama server) and cpp-httplib for `https://`.
///
/// Why not cpp-httplib for plain HTTP: Debian's compiled build reads headers without a size
/// limit, has no overall deadline (a 1 byte/s drip resets its read timeout at every byte)
/// and reports a reset connection as a read timeout.
///
/// What it guarantees (each a `wire_failure` kind, for the caller to map to its codes):
///  - the whole exchange (connect, send, status line, headers, body) ends by `deadline`;
///    no single wait is longer than `idle_timeout` either (`timeout`);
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

#include <fcntl.h>
#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/types.h>
#include <unistd.h>

namespace gvla::detail::wire {

using clock = std::chrono::steady_clock;

/// @brief Why an exchange failed.
enum class wire_failure : unsigned char { connect, timeout, reset, closed, too_large, bad_response, bad_request };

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

/// @brief `http://host[:port][/prefix]` split up.
struct http_url {
  std::string host;
  std::string port{"80"};
  std::string prefix;  ///< path prefix without a trailing '/', may be empty
};

/// @return the parts, or `std::nullopt` when `base` is not a plain `http://` URL.
[[nodiscard]] inline std::optional<http_url> parse_http_url(std::string_view base) {
  constexpr std::string_view scheme = "http://";
  if (base.size() <= scheme.size() || base.substr(0, scheme.size()) != scheme) return std::nullopt;
  std::string_view rest = base.substr(scheme.size());
  http_url u;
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

/// Buffered reads with the deadline, the idle timeout and a byte budget.
class reader {
 public:
  reader(int fd, clock::time_point deadline, double idle_s) : fd_(fd), deadline_(deadline), idle_s_(idle_s) {}

  /// Reads more bytes into the buffer (at most 64 KiB); `closed` at EOF when `eof_ok` is false.
  tl::expected<bool, wire_error> fill(const char* what) {
    char chunk[1 << 16];
    for (;;) {
      const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
      if (n > 0) {
        buf_.append(chunk, static_cast<std::size_t>(n));
        return true;
      }
      if (n == 0) return false;
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) {
        if (auto w = wait_for(fd_, POLLIN, deadline_, idle_s_, what); !w) return tl::unexpected<wire_error>(w.error());
        continue;
      }
      if (errno == ECONNRESET) return fail(wire_failure::reset, std::string("connection reset ") + what);
      return fail(wire_failure::reset, std::string("recv failed ") + what + ": " + std::strerror(errno));
    }
  }
  std::string& buffer() noexcept { return buf_; }

 private:
  int fd_;
  clock::time_point deadline_;
  double idle_s_;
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
/// @param[in] connect_s, idle_s the longest connect, and the longest wait for any progress.
[[nodiscard]] inline tl::expected<wire_response, wire_error> post(const http_url& u, const std::string& path,
                                                                  const std::vector<std::pair<std::string, std::string>>& headers,
                                                                  std::string_view body, const std::string& content_type,
                                                                  clock::time_point deadline, double connect_s, double idle_s,
                                                                  const wire_limits& limits = {}) {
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
  const int fd = s->get();
  if (auto w = impl::send_all(fd, req, deadline, idle_s); !w) return tl::unexpected<wire_error>(w.error());
  if (auto w = impl::send_all(fd, body, deadline, idle_s); !w) return tl::unexpected<wire_error>(w.error());

  impl::reader in(fd, deadline, idle_s);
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
