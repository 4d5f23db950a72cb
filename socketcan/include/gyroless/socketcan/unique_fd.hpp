#pragma once
// An owned file descriptor, closed on destruction: the control socket of the interface
// queries here, and the daemon's signalfd, epoll and timerfd descriptors.

#include <unistd.h>

namespace gyroless::socketcan {

class UniqueFd {
 public:
  explicit UniqueFd(int fd = -1) noexcept : fd_(fd) {}
  ~UniqueFd() {
    if (fd_ >= 0) ::close(fd_);
  }
  UniqueFd(const UniqueFd&) = delete;
  UniqueFd& operator=(const UniqueFd&) = delete;
  /// The descriptor, or -1 when the call that made it failed (errno says why).
  int get() const noexcept { return fd_; }

 private:
  int fd_;
};

}  // namespace gyroless::socketcan
