// What the parts of gyroless::socketcan share (socket.cpp: open and receive; link.cpp: the
// interface queries; send.cpp: sending). Internal.
#pragma once

#include "gyroless/socketcan/socket.hpp"
#include "gyroless/socketcan/unique_fd.hpp"

#include <net/if.h>
#include <sys/socket.h>
#include <time.h>

#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <utility>

namespace gyroless::socketcan::internal {

// Copies the name into ifr_name; false when it does not fit (IFNAMSIZ includes the NUL).
inline bool set_ifr_name(ifreq& ifr, std::string_view iface) noexcept {
  if (iface.empty() || iface.size() >= IFNAMSIZ) return false;
  std::memset(&ifr, 0, sizeof ifr);
  std::memcpy(ifr.ifr_name, iface.data(), iface.size());
  return true;
}

// A control socket for interface ioctls that works without AF_CAN in the kernel.
inline UniqueFd control_socket() noexcept {
  return UniqueFd(::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0));
}

inline std::int64_t to_ns(const timespec& ts) noexcept {
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

inline std::int64_t monotonic_ns() noexcept {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return to_ns(ts);
}

inline Error make_error(std::string_view iface, std::string operation, int errnum,
                        std::string detail = {}) {
  return Error{std::string(iface), std::move(operation), errnum, std::move(detail)};
}

}  // namespace gyroless::socketcan::internal
