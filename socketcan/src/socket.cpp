// gyroless::socketcan: opening a socket (its options, filters, timestamps and buffers) and
// receiving on it; the interface queries are link.cpp, sending send.cpp. See socket.hpp.
#include "gyroless/socketcan/socket.hpp"

#include "socket_internal.hpp"

#include "gyroless/can/socketcan.hpp"
#include "gyroless/socketcan/unique_fd.hpp"

#include <fcntl.h>
#include <linux/can/raw.h>
#include <linux/sock_diag.h>
#include <linux/errqueue.h>
#include <net/if_arp.h>
#include <linux/net_tstamp.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <utility>

namespace gyroless::socketcan {

using namespace internal;

namespace {

constexpr std::size_t kMaxBatch = 1024;
constexpr std::size_t kMaxFilters = 512;  // CAN_RAW_FILTER_MAX

bool setopt_int(int fd, int level, int name, int value) noexcept {
  return ::setsockopt(fd, level, name, &value, sizeof value) == 0;
}

}  // namespace

std::string Error::message() const {
  std::string m = iface.empty() ? std::string("(no interface)") : iface;
  m += ": ";
  if (!operation.empty()) m += operation;
  if (!detail.empty()) {
    if (!operation.empty()) m += ": ";
    m += detail;
  }
  if (errnum != 0) {
    if (!operation.empty() || !detail.empty()) m += ": ";
    m += std::strerror(errnum);
    m += " (errno " + std::to_string(errnum) + ")";
  }
  return m;
}

std::vector<can_filter> build_filters(std::span<const Filter> filters) {
  std::vector<can_filter> out;
  out.reserve(filters.size());
  for (const Filter& f : filters) {
    can_filter k{};
    if (f.extended) {
      k.can_id = (f.id & CAN_EFF_MASK) | CAN_EFF_FLAG;
      k.can_mask = (f.mask & CAN_EFF_MASK) | CAN_EFF_FLAG | CAN_RTR_FLAG;
    } else {
      k.can_id = f.id & CAN_SFF_MASK;
      k.can_mask = (f.mask & CAN_SFF_MASK) | CAN_EFF_FLAG | CAN_RTR_FLAG;
    }
    if (f.inverted) k.can_id |= CAN_INV_FILTER;
    out.push_back(k);
  }
  return out;
}

Socket::~Socket() { close(); }

Socket::Socket(Socket&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)),
      ifindex_(other.ifindex_),
      fd_capable_(other.fd_capable_),
      stamped_(other.stamped_),
      iface_(std::move(other.iface_)),
      overflow_(other.overflow_),
      overflow_reported_(other.overflow_reported_),
      headers_(std::move(other.headers_)),
      iov_(std::move(other.iov_)),
      addrs_(std::move(other.addrs_)),
      frames_(std::move(other.frames_)),
      control_(std::move(other.control_)),
      control_words_(other.control_words_) {}

Socket& Socket::operator=(Socket&& other) noexcept {
  if (this != &other) {
    close();
    fd_ = std::exchange(other.fd_, -1);
    ifindex_ = other.ifindex_;
    fd_capable_ = other.fd_capable_;
    stamped_ = other.stamped_;
    iface_ = std::move(other.iface_);
    overflow_ = other.overflow_;
    overflow_reported_ = other.overflow_reported_;
    headers_ = std::move(other.headers_);
    iov_ = std::move(other.iov_);
    addrs_ = std::move(other.addrs_);
    frames_ = std::move(other.frames_);
    control_ = std::move(other.control_);
    control_words_ = other.control_words_;
  }
  return *this;
}

void Socket::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

OpenResult Socket::open(std::string_view iface, const Options& options) {
  OpenResult r;
  if (options.batch_capacity == 0 || options.batch_capacity > kMaxBatch) {
    r.error = make_error(iface, "", 0,
                         "batch capacity must be 1.." + std::to_string(kMaxBatch));
    return r;
  }
  if (options.filters && options.filters->size() > kMaxFilters) {
    r.error = make_error(iface, "", 0,
                         std::to_string(options.filters->size()) +
                             " receive filters (the kernel takes at most " +
                             std::to_string(kMaxFilters) + ")");
    return r;
  }
  if ((options.error_mask & ~static_cast<std::uint32_t>(CAN_ERR_MASK)) != 0) {
    r.error = make_error(iface, "", 0, "error mask has bits outside CAN_ERR_MASK");
    return r;
  }
  Error lookup;
  const auto index = interface_index(iface, &lookup);
  if (!index) {
    r.error = std::move(lookup);
    return r;
  }
  const LinkState link = query_link(iface);
  if (link.exists && !link.is_can) {
    r.error = make_error(iface, "", 0, "is not a CAN interface");
    return r;
  }

  Socket s;
  s.iface_ = std::string(iface);
  s.ifindex_ = *index;
  int type = SOCK_RAW | SOCK_CLOEXEC;
  if (options.nonblocking) type |= SOCK_NONBLOCK;
  s.fd_ = ::socket(PF_CAN, type, CAN_RAW);
  if (s.fd_ < 0) {
    const int e = errno;
    r.error = make_error(iface, "socket(PF_CAN, SOCK_RAW, CAN_RAW)", e,
                         e == EAFNOSUPPORT ? "the kernel has no SocketCAN (modprobe can-raw)" : "");
    return r;
  }
  const int fd = s.fd_;
  auto fail = [&](const char* what) {
    r.error = make_error(iface, what, errno);
    return std::move(r);
  };

  if (options.fd_frames && !setopt_int(fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, 1)) {
    return fail("setsockopt(CAN_RAW_FD_FRAMES)");
  }
  if (options.filters) {
    const auto k = build_filters(*options.filters);
    const void* data = k.empty() ? nullptr : k.data();
    const auto size = static_cast<socklen_t>(k.size() * sizeof(can_filter));
    if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, data, size) != 0) {
      return fail("setsockopt(CAN_RAW_FILTER)");
    }
  }
  if (options.error_mask != 0) {
    const can_err_mask_t mask = options.error_mask;
    if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof mask) != 0) {
      return fail("setsockopt(CAN_RAW_ERR_FILTER)");
    }
  }
  if (!setopt_int(fd, SOL_CAN_RAW, CAN_RAW_LOOPBACK, options.loopback ? 1 : 0)) {
    return fail("setsockopt(CAN_RAW_LOOPBACK)");
  }
  if (!setopt_int(fd, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, options.recv_own_msgs ? 1 : 0)) {
    return fail("setsockopt(CAN_RAW_RECV_OWN_MSGS)");
  }
  s.stamped_ = options.timestamps != Timestamps::kNone;
  switch (options.timestamps) {
    case Timestamps::kNone: break;
    case Timestamps::kSocket:
      if (!setopt_int(fd, SOL_SOCKET, SO_TIMESTAMPNS, 1)) return fail("setsockopt(SO_TIMESTAMPNS)");
      break;
    case Timestamps::kTimestamping: {
      const int flags = SOF_TIMESTAMPING_RX_SOFTWARE | SOF_TIMESTAMPING_SOFTWARE |
                        SOF_TIMESTAMPING_RX_HARDWARE | SOF_TIMESTAMPING_RAW_HARDWARE;
      if (!setopt_int(fd, SOL_SOCKET, SO_TIMESTAMPING, flags)) {
        return fail("setsockopt(SO_TIMESTAMPING)");
      }
      break;
    }
  }
  if (options.rx_overflow_counter && !setopt_int(fd, SOL_SOCKET, SO_RXQ_OVFL, 1)) {
    return fail("setsockopt(SO_RXQ_OVFL)");
  }
  // SO_RCVBUFFORCE passes net.core.rmem_max but needs CAP_NET_ADMIN; SO_RCVBUF is capped.
  if (options.receive_buffer_bytes > 0 &&
      !setopt_int(fd, SOL_SOCKET, SO_RCVBUFFORCE, options.receive_buffer_bytes) &&
      !setopt_int(fd, SOL_SOCKET, SO_RCVBUF, options.receive_buffer_bytes)) {
    return fail("setsockopt(SO_RCVBUF)");
  }
  if (options.send_buffer_bytes > 0 &&
      !setopt_int(fd, SOL_SOCKET, SO_SNDBUF, options.send_buffer_bytes)) {
    return fail("setsockopt(SO_SNDBUF)");
  }

  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = s.ifindex_;
  if (::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    return fail("bind");
  }
  s.fd_capable_ = options.fd_frames && link.mtu == static_cast<int>(CANFD_MTU);

  const std::size_t n = options.batch_capacity;
  s.headers_.assign(n, mmsghdr{});
  s.iov_.assign(n, iovec{});
  s.addrs_.assign(n, sockaddr_can{});
  s.frames_.assign(n, canfd_frame{});
  const std::size_t control_bytes =
      CMSG_SPACE(sizeof(scm_timestamping)) + CMSG_SPACE(sizeof(std::uint32_t)) + 64;
  s.control_words_ = (control_bytes + sizeof(std::uint64_t) - 1) / sizeof(std::uint64_t);
  s.control_.assign(n * s.control_words_, 0);
  r.socket = std::move(s);
  return r;
}

ReceiveResult Socket::receive(std::span<ReceivedFrame> out) noexcept {
  ReceiveResult res;
  if (fd_ < 0) {
    res.errnum = EBADF;
    return res;
  }
  const std::size_t n = std::min(out.size(), frames_.size());
  if (n == 0) return res;
  for (std::size_t i = 0; i < n; ++i) {
    iov_[i].iov_base = &frames_[i];
    iov_[i].iov_len = sizeof(canfd_frame);
    msghdr& h = headers_[i].msg_hdr;
    h.msg_name = &addrs_[i];
    h.msg_namelen = sizeof(sockaddr_can);
    h.msg_iov = &iov_[i];
    h.msg_iovlen = 1;
    h.msg_control = &control_[i * control_words_];
    h.msg_controllen = control_words_ * sizeof(std::uint64_t);
    h.msg_flags = 0;
    headers_[i].msg_len = 0;
  }
  const int got = ::recvmmsg(fd_, headers_.data(), static_cast<unsigned>(n), MSG_DONTWAIT, nullptr);
  if (got < 0) {
    const int e = errno;
    if (e != EAGAIN && e != EWOULDBLOCK && e != EINTR) res.errnum = e;
    return res;
  }
  std::size_t count = 0;
  std::int64_t now_ns = 0;  // CLOCK_REALTIME of this call, read only if a frame lacks a stamp
  for (std::size_t i = 0; i < static_cast<std::size_t>(got); ++i) {
    const auto len = headers_[i].msg_len;
    if (len != CAN_MTU && len != CANFD_MTU) continue;  // not a frame we understand
    ReceivedFrame& rf = out[count++];
    rf.frame = can::from_socketcan(frames_[i], len == CANFD_MTU);
    // The kernel sets CANFD_FDF (0x04) in the flags of FD frames; Frame::fd carries that, and
    // fd_flags holds only BRS / ESI (so that a received frame equals the one that was sent).
    rf.frame.fd_flags &= static_cast<std::uint8_t>(can::kFdFlagBrs | can::kFdFlagEsi);
    rf.ifindex = addrs_[i].can_ifindex;
    const msghdr& h = headers_[i].msg_hdr;
    rf.local = (h.msg_flags & MSG_DONTROUTE) != 0;
    rf.own = (h.msg_flags & MSG_CONFIRM) != 0;
    rf.timestamp_ns = 0;
    for (cmsghdr* c = CMSG_FIRSTHDR(&h); c != nullptr;
         c = CMSG_NXTHDR(const_cast<msghdr*>(&h), c)) {
      if (c->cmsg_level != SOL_SOCKET) continue;
      if (c->cmsg_type == SO_TIMESTAMPNS) {
        timespec ts{};
        std::memcpy(&ts, CMSG_DATA(c), sizeof ts);
        rf.timestamp_ns = to_ns(ts);
      } else if (c->cmsg_type == SO_TIMESTAMPING) {
        scm_timestamping st{};
        std::memcpy(&st, CMSG_DATA(c), sizeof st);
        // ts[0] software, ts[2] raw hardware: the hardware stamp wins when present.
        rf.timestamp_ns = (st.ts[2].tv_sec != 0 || st.ts[2].tv_nsec != 0) ? to_ns(st.ts[2])
                                                                           : to_ns(st.ts[0]);
      } else if (c->cmsg_type == SO_RXQ_OVFL) {
        std::uint32_t drops = 0;
        std::memcpy(&drops, CMSG_DATA(c), sizeof drops);
        note_drops(drops);
      }
    }
    if (stamped_ && rf.timestamp_ns == 0) {
      if (now_ns == 0) {
        timespec ts{};
        ::clock_gettime(CLOCK_REALTIME, &ts);
        now_ns = to_ns(ts);
      }
      rf.timestamp_ns = now_ns;
    }
    rf.overflow = overflow_;
  }
  res.count = count;
  return res;
}

void Socket::note_drops(std::uint32_t drops) noexcept {
  // One counter seen at different times (a frame carries its value when it was queued): keep
  // the newest, wrap-safe.
  if (static_cast<std::int32_t>(drops - overflow_) > 0) overflow_ = drops;
}

bool Socket::refresh_overflow() noexcept {
  if (fd_ < 0) return false;
  std::array<std::uint32_t, SK_MEMINFO_VARS> mem{};
  socklen_t len = sizeof mem;
  if (::getsockopt(fd_, SOL_SOCKET, SO_MEMINFO, mem.data(), &len) != 0 ||
      len < static_cast<socklen_t>((SK_MEMINFO_DROPS + 1) * sizeof(std::uint32_t))) {
    return false;
  }
  note_drops(mem[SK_MEMINFO_DROPS]);
  return true;
}

int Socket::receive_buffer_bytes() const noexcept {
  int v = 0;
  socklen_t len = sizeof v;
  if (fd_ < 0 || ::getsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &v, &len) != 0) return -1;
  return v;
}

std::uint32_t Socket::take_new_overflow() noexcept {
  const std::uint32_t d = overflow_ - overflow_reported_;
  overflow_reported_ = overflow_;
  return d;
}

int Socket::take_socket_error() noexcept {
  if (fd_ < 0) return EBADF;
  int err = 0;
  socklen_t len = sizeof err;
  if (::getsockopt(fd_, SOL_SOCKET, SO_ERROR, &err, &len) != 0) return errno;
  return err;
}

}  // namespace gyroless::socketcan
