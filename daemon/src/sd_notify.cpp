#include "gyroless/daemon/sd_notify.hpp"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <system_error>
#include <utility>

namespace gyroless {

namespace {

constexpr std::string_view kReady = "READY=1";
constexpr std::string_view kWatchdog = "WATCHDOG=1";
constexpr std::string_view kStopping = "STOPPING=1";

// A whole decimal number, no sign, no spaces (what systemd writes).
bool parse_u64(const char* text, std::uint64_t& value) noexcept {
  if (text == nullptr || *text == '\0') return false;
  const char* end = text + std::strlen(text);
  const auto [ptr, ec] = std::from_chars(text, end, value);
  return ec == std::errc{} && ptr == end;
}

}  // namespace

SdNotifier::~SdNotifier() { close_socket(); }

SdNotifier::SdNotifier(SdNotifier&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)),
      addr_(other.addr_),
      addr_len_(std::exchange(other.addr_len_, 0)),
      watchdog_(std::exchange(other.watchdog_, std::chrono::microseconds{0})),
      last_errno_(other.last_errno_) {}

SdNotifier& SdNotifier::operator=(SdNotifier&& other) noexcept {
  if (this != &other) {
    close_socket();
    fd_ = std::exchange(other.fd_, -1);
    addr_ = other.addr_;
    addr_len_ = std::exchange(other.addr_len_, 0);
    watchdog_ = std::exchange(other.watchdog_, std::chrono::microseconds{0});
    last_errno_ = other.last_errno_;
  }
  return *this;
}

void SdNotifier::close_socket() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

SdNotifier SdNotifier::from_environment(bool unset_environment) noexcept {
  SdNotifier n = from_values(std::getenv("NOTIFY_SOCKET"), std::getenv("WATCHDOG_USEC"),
                             std::getenv("WATCHDOG_PID"), ::getpid());
  if (unset_environment) {
    ::unsetenv("NOTIFY_SOCKET");
    ::unsetenv("WATCHDOG_USEC");
    ::unsetenv("WATCHDOG_PID");
  }
  return n;
}

SdNotifier SdNotifier::from_values(const char* notify_socket, const char* watchdog_usec,
                                   const char* watchdog_pid, pid_t self_pid) noexcept {
  SdNotifier n;
  if (notify_socket == nullptr) return n;
  const std::size_t len = std::strlen(notify_socket);
  // Only AF_UNIX: "/absolute/path" or "@abstract". (systemd 254+ may also pass "vsock:...",
  // which a daemon on the same host never sees; treated as unsupported.)
  if (len < 2 || (notify_socket[0] != '/' && notify_socket[0] != '@')) return n;
  if (len >= sizeof(n.addr_.sun_path)) return n;

  n.addr_.sun_family = AF_UNIX;
  std::memcpy(n.addr_.sun_path, notify_socket, len);
  socklen_t addr_len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + len);
  if (notify_socket[0] == '@') {
    n.addr_.sun_path[0] = '\0';  // abstract namespace: the name is exactly len bytes
  } else {
    n.addr_.sun_path[len] = '\0';
    addr_len += 1;  // include the terminating NUL of a path name
  }

  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (fd < 0) return SdNotifier{};
  n.fd_ = fd;
  n.addr_len_ = addr_len;

  std::uint64_t usec = 0;
  if (parse_u64(watchdog_usec, usec) && usec > 0 &&
      usec <= static_cast<std::uint64_t>(std::chrono::microseconds::max().count())) {
    bool for_us = true;
    if (watchdog_pid != nullptr) {
      std::uint64_t pid = 0;
      for_us = parse_u64(watchdog_pid, pid) && self_pid > 0 &&
               pid == static_cast<std::uint64_t>(self_pid);
    }
    if (for_us) n.watchdog_ = std::chrono::microseconds{static_cast<std::int64_t>(usec)};
  }
  return n;
}

bool SdNotifier::send(const char* data, std::size_t size) noexcept {
  if (fd_ < 0) return false;
  // sendto() every time rather than connect() once: if systemd re-executes itself it binds a
  // new socket at the same address, which a connected socket would not follow.
  ssize_t sent = 0;
  do {
    sent = ::sendto(fd_, data, size, MSG_DONTWAIT | MSG_NOSIGNAL,
                    reinterpret_cast<const sockaddr*>(&addr_), addr_len_);
  } while (sent < 0 && errno == EINTR);
  if (sent < 0) {
    last_errno_ = errno;
    return false;
  }
  last_errno_ = 0;
  return true;
}

bool SdNotifier::send_prefixed(std::string_view prefix, std::string_view text) noexcept {
  if (fd_ < 0) return false;
  const std::size_t n = std::min(text.size(), buf_.size() - prefix.size());
  std::memcpy(buf_.data(), prefix.data(), prefix.size());
  std::memcpy(buf_.data() + prefix.size(), text.data(), n);
  std::size_t size = prefix.size() + n;
  // A STATUS= line must stay one line: cut at the first newline.
  for (std::size_t i = prefix.size(); i < size; ++i) {
    if (buf_[i] == '\n') {
      size = i;
      break;
    }
  }
  return send(buf_.data(), size);
}

bool SdNotifier::ready() noexcept { return send(kReady.data(), kReady.size()); }

bool SdNotifier::status(std::string_view text) noexcept { return send_prefixed("STATUS=", text); }

bool SdNotifier::watchdog() noexcept {
  if (!watchdog_enabled()) return false;
  return send(kWatchdog.data(), kWatchdog.size());
}

bool SdNotifier::stopping() noexcept { return send(kStopping.data(), kStopping.size()); }

bool SdNotifier::reloading() noexcept {
  if (fd_ < 0) return false;
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  const std::uint64_t usec = static_cast<std::uint64_t>(ts.tv_sec) * 1000000U +
                             static_cast<std::uint64_t>(ts.tv_nsec) / 1000U;
  constexpr std::string_view kPrefix = "RELOADING=1\nMONOTONIC_USEC=";
  std::memcpy(buf_.data(), kPrefix.data(), kPrefix.size());
  char* const first = buf_.data() + kPrefix.size();
  const auto [end, ec] = std::to_chars(first, buf_.data() + buf_.size(), usec);
  if (ec != std::errc{}) return false;  // cannot happen: 20 digits fit
  return send(buf_.data(), static_cast<std::size_t>(end - buf_.data()));
}

bool SdNotifier::notify(std::string_view raw) noexcept { return send(raw.data(), raw.size()); }

}  // namespace gyroless
