// The interface queries of gyroless::socketcan (socket.hpp): an interface's index and its link
// state, through a control socket that works without AF_CAN in the kernel.
#include "socket_internal.hpp"

#include <linux/can.h>
#include <net/if_arp.h>
#include <sys/ioctl.h>

#include <cerrno>
#include <string>

namespace gyroless::socketcan {

using namespace internal;

std::optional<int> interface_index(std::string_view iface, Error* error) {
  ifreq ifr{};
  if (!set_ifr_name(ifr, iface)) {
    if (error != nullptr) {
      *error = make_error(iface, "", 0,
                          iface.empty() ? "empty interface name"
                                        : "interface name longer than " +
                                              std::to_string(IFNAMSIZ - 1) + " characters");
    }
    return std::nullopt;
  }
  const UniqueFd ctl = control_socket();
  if (ctl.get() < 0) {
    if (error != nullptr) *error = make_error(iface, "socket(AF_UNIX)", errno);
    return std::nullopt;
  }
  if (::ioctl(ctl.get(), SIOCGIFINDEX, &ifr) != 0) {
    const int e = errno;
    if (error != nullptr) {
      *error = make_error(iface, "ioctl(SIOCGIFINDEX)", e,
                          e == ENODEV ? "no such network interface" : "");
    }
    return std::nullopt;
  }
  return ifr.ifr_ifindex;
}

LinkState query_link(std::string_view iface) noexcept {
  LinkState s;
  ifreq ifr{};
  if (!set_ifr_name(ifr, iface)) {
    s.errnum = EINVAL;
    return s;
  }
  const UniqueFd ctl = control_socket();
  if (ctl.get() < 0) {
    s.errnum = errno;
    return s;
  }
  if (::ioctl(ctl.get(), SIOCGIFINDEX, &ifr) != 0) {
    s.errnum = errno;
    return s;
  }
  s.exists = true;
  s.ifindex = ifr.ifr_ifindex;
  if (::ioctl(ctl.get(), SIOCGIFFLAGS, &ifr) != 0) {
    s.errnum = errno;
    return s;
  }
  const auto flags = static_cast<unsigned>(static_cast<unsigned short>(ifr.ifr_flags));
  s.up = (flags & IFF_UP) != 0;
  s.running = (flags & IFF_RUNNING) != 0;
  if (::ioctl(ctl.get(), SIOCGIFMTU, &ifr) == 0) s.mtu = ifr.ifr_mtu;
  if (::ioctl(ctl.get(), SIOCGIFHWADDR, &ifr) == 0) {
    s.is_can = ifr.ifr_hwaddr.sa_family == ARPHRD_CAN;
  }
  return s;
}

}  // namespace gyroless::socketcan
