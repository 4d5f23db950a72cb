// The FrameSink of `gyroless-hil replay` on a real interface, through gyroless::socketcan.
#include "gyroless/hil/replay.hpp"

#include <stdexcept>

#ifdef GYROLESS_HIL_HAVE_SOCKETCAN
#include "gyroless/socketcan/socket.hpp"

namespace gyroless::hil {
namespace {

class SocketSink final : public FrameSink {
 public:
  explicit SocketSink(socketcan::Socket s) : sock_(std::move(s)) {}
  SinkResult send(const can::Frame& frame) noexcept override {
    const socketcan::SendResult r = sock_.send(frame);
    switch (r.status) {
      case socketcan::SendStatus::kSent: return {SinkStatus::kSent, 0};
      case socketcan::SendStatus::kWouldBlock: return {SinkStatus::kNoBuffer, r.errnum};
      case socketcan::SendStatus::kError: break;
    }
    return {SinkStatus::kError, r.errnum};
  }

 private:
  socketcan::Socket sock_;
};

}  // namespace

std::unique_ptr<FrameSink> open_can_sink(const std::string& iface) {
  socketcan::Options o;
  o.filters = std::vector<socketcan::Filter>{};  // send only
  o.nonblocking = true;
  o.timestamps = socketcan::Timestamps::kNone;
  o.rx_overflow_counter = false;
  auto opened = socketcan::Socket::open(iface, o);
  if (!opened) throw std::runtime_error(opened.error.message());
  return std::make_unique<SocketSink>(std::move(*opened.socket));
}

}  // namespace gyroless::hil
#else
// Without gyroless::socketcan: a minimal CAN_RAW socket of our own (send only).
#include "gyroless/can/socketcan.hpp"

#include <cerrno>
#include <cstring>

#include <fcntl.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <sys/socket.h>
#include <unistd.h>

namespace gyroless::hil {
namespace {

class RawSink final : public FrameSink {
 public:
  explicit RawSink(int fd) noexcept : fd_(fd) {}
  ~RawSink() override { ::close(fd_); }
  RawSink(const RawSink&) = delete;
  RawSink& operator=(const RawSink&) = delete;
  SinkResult send(const can::Frame& frame) noexcept override {
    const canfd_frame f = can::to_socketcan(frame);
    const std::size_t n = frame.fd ? CANFD_MTU : CAN_MTU;
    const ssize_t w = ::write(fd_, &f, n);
    if (w == static_cast<ssize_t>(n)) return {SinkStatus::kSent, 0};
    const int e = w < 0 ? errno : EIO;
    if (e == ENOBUFS || e == EAGAIN) return {SinkStatus::kNoBuffer, e};
    return {SinkStatus::kError, e};
  }

 private:
  int fd_;
};

}  // namespace

std::unique_ptr<FrameSink> open_can_sink(const std::string& iface) {
  const auto fail = [&](const char* what) {
    throw std::runtime_error(iface + ": " + what + ": " + std::strerror(errno));
  };
  if (iface.empty() || iface.size() >= IFNAMSIZ)
    throw std::runtime_error("'" + iface + "' is not an interface name");
  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW);
  if (fd < 0) fail("socket(PF_CAN)");
  const int on = 1;
  if (::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) != 0) {
    ::close(fd);
    fail("setsockopt(CAN_RAW_FD_FRAMES)");
  }
  ::setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, nullptr, 0);  // send only
  const unsigned idx = ::if_nametoindex(iface.c_str());
  if (idx == 0) {
    ::close(fd);
    fail("if_nametoindex");
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(idx);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(fd);
    fail("bind");
  }
  return std::make_unique<RawSink>(fd);
}

}  // namespace gyroless::hil
#endif
