// The systemd notification protocol (sd_notify(3)) without libsystemd: one AF_UNIX datagram
// per state change to the socket named by $NOTIFY_SOCKET. The protocol is stable and tiny, so
// gyrolessd speaks it itself instead of linking libsystemd.
//
// Real-time safe after construction: the socket is opened once (non-blocking, close-on-exec),
// every message is built in a fixed buffer inside the object and sent with
// MSG_DONTWAIT | MSG_NOSIGNAL, nothing allocates, nothing throws. When $NOTIFY_SOCKET is unset
// (not run by systemd, or Type= other than notify) the notifier is disabled and every call is a
// silent no-op returning false.
#pragma once

#include <sys/socket.h>
#include <sys/types.h>
#include <sys/un.h>

#include <array>
#include <chrono>
#include <cstddef>
#include <string_view>

namespace gyroless {

class SdNotifier {
 public:
  /// Disabled notifier: every call is a no-op.
  SdNotifier() noexcept = default;
  ~SdNotifier();
  SdNotifier(SdNotifier&& other) noexcept;
  SdNotifier& operator=(SdNotifier&& other) noexcept;
  SdNotifier(const SdNotifier&) = delete;
  SdNotifier& operator=(const SdNotifier&) = delete;

  /// Reads $NOTIFY_SOCKET (an absolute path, or "@name" for the abstract namespace),
  /// $WATCHDOG_USEC and $WATCHDOG_PID. The watchdog is enabled only when WATCHDOG_USEC is a
  /// positive integer and WATCHDOG_PID is unset or names this process. With
  /// unset_environment, the three variables are removed afterwards (so that child processes
  /// do not inherit them); by default nothing is unset. Never throws: a malformed or
  /// unsupported value (e.g. a relative path, a vsock address) just disables the notifier.
  static SdNotifier from_environment(bool unset_environment = false) noexcept;

  /// The same from explicit values (nullptr = unset); self_pid is the pid WATCHDOG_PID must
  /// match. For tests and for callers that read the environment themselves.
  static SdNotifier from_values(const char* notify_socket, const char* watchdog_usec,
                                const char* watchdog_pid, pid_t self_pid) noexcept;

  /// A notification socket is configured and open.
  [[nodiscard]] bool enabled() const noexcept { return fd_ >= 0; }
  /// systemd expects WATCHDOG=1 pings from this process (WatchdogSec= is set).
  [[nodiscard]] bool watchdog_enabled() const noexcept {
    return enabled() && watchdog_.count() > 0;
  }
  /// The full WATCHDOG_USEC period (zero when disabled). Ping at half of it or more often.
  [[nodiscard]] std::chrono::microseconds watchdog_interval() const noexcept {
    return watchdog_enabled() ? watchdog_ : std::chrono::microseconds{0};
  }

  // Each returns true when the datagram was handed to the kernel, false when disabled or the
  // send failed (last_errno() then says why; EAGAIN means systemd's queue is full).
  bool ready() noexcept;                        ///< READY=1: start-up done, sockets bound
  bool status(std::string_view text) noexcept;  ///< STATUS=text (truncated to fit the buffer)
  bool watchdog() noexcept;                     ///< WATCHDOG=1 (false if the watchdog is off)
  bool stopping() noexcept;                     ///< STOPPING=1: shutdown begins
  /// RELOADING=1 plus MONOTONIC_USEC=<CLOCK_MONOTONIC now> (Type=notify-reload in systemd
  /// 253 requires it; 252 ignores the extra field). Send ready() when the reload is done.
  bool reloading() noexcept;
  /// Any newline-separated assignment list, sent as is (e.g. "ERRNO=5\nSTATUS=...").
  bool notify(std::string_view raw) noexcept;

  /// errno of the last failed send (0 after a successful one).
  [[nodiscard]] int last_errno() const noexcept { return last_errno_; }

  /// Capacity of the message buffer: longer STATUS= texts are truncated.
  static constexpr std::size_t kBufferSize = 512;

 private:
  bool send(const char* data, std::size_t size) noexcept;
  bool send_prefixed(std::string_view prefix, std::string_view text) noexcept;
  void close_socket() noexcept;

  int fd_ = -1;
  sockaddr_un addr_{};
  socklen_t addr_len_ = 0;
  std::chrono::microseconds watchdog_{0};
  int last_errno_ = 0;
  std::array<char, kBufferSize> buf_{};
};

}  // namespace gyroless
