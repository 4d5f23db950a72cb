// Sending on a gyroless::socketcan::Socket (socket.hpp): one frame, a batch by sendmmsg, and
// one frame with a bounded retry while the device queue is full (ENOBUFS).
#include "socket_internal.hpp"

#include "gyroless/can/socketcan.hpp"

#include <poll.h>
#include <sys/uio.h>

#include <algorithm>
#include <array>
#include <cerrno>

namespace gyroless::socketcan {

using namespace internal;

namespace {

/// A refused send: ENOBUFS / EAGAIN are a full queue (retry), anything else an error.
SendResult refused(int e) noexcept {
  SendResult r;
  r.errnum = e;
  r.status = (e == ENOBUFS || e == EAGAIN || e == EWOULDBLOCK) ? SendStatus::kWouldBlock
                                                               : SendStatus::kError;
  return r;
}

}  // namespace

SendResult Socket::send(const can::Frame& frame) noexcept {
  if (fd_ < 0) return refused(EBADF);
  const canfd_frame raw = can::to_socketcan(frame);
  const std::size_t size = frame.fd ? CANFD_MTU : CAN_MTU;
  const ssize_t n = ::send(fd_, &raw, size, MSG_DONTWAIT | MSG_NOSIGNAL);
  if (n == static_cast<ssize_t>(size)) return SendResult{};
  return refused(n < 0 ? errno : EIO);
}

SendManyResult Socket::send_many(std::span<const can::Frame> frames) noexcept {
  SendManyResult r;
  if (frames.empty()) return r;
  if (fd_ < 0) {
    r.failure = refused(EBADF);
    return r;
  }
  std::array<canfd_frame, kSendBatch> raw;
  std::array<iovec, kSendBatch> iov;
  std::array<mmsghdr, kSendBatch> msgs;
  while (r.sent < frames.size()) {
    const std::size_t n = std::min(kSendBatch, frames.size() - r.sent);
    for (std::size_t i = 0; i < n; ++i) {
      const can::Frame& f = frames[r.sent + i];
      raw[i] = can::to_socketcan(f);
      iov[i] = iovec{&raw[i], f.fd ? CANFD_MTU : CAN_MTU};
      msgs[i] = mmsghdr{};
      msgs[i].msg_hdr.msg_iov = &iov[i];
      msgs[i].msg_hdr.msg_iovlen = 1;
    }
    // After a partial send the kernel drops the next message's error; the next call, which
    // starts at that message, reports it.
    const int k = ::sendmmsg(fd_, msgs.data(), static_cast<unsigned>(n), MSG_DONTWAIT | MSG_NOSIGNAL);
    if (k <= 0) {
      r.failure = refused(k < 0 ? errno : EAGAIN);
      return r;
    }
    for (int i = 0; i < k; ++i) {
      if (msgs[static_cast<std::size_t>(i)].msg_len != iov[static_cast<std::size_t>(i)].iov_len) {
        r.sent += static_cast<std::size_t>(i);
        r.failure = refused(EIO);
        return r;
      }
    }
    r.sent += static_cast<std::size_t>(k);
  }
  return r;
}

SendResult Socket::send_with_retry(const can::Frame& frame,
                                   std::chrono::nanoseconds budget) noexcept {
  SendResult r = send(frame);
  if (r.status != SendStatus::kWouldBlock || budget.count() <= 0) return r;
  const std::int64_t deadline = monotonic_ns() + budget.count();
  std::uint32_t retries = 0;
  for (;;) {
    const std::int64_t left = deadline - monotonic_ns();
    if (left <= 0) break;
    // POLLOUT reports send-buffer space; ENOBUFS comes from the device queue, which poll
    // does not see, so a POLLOUT that is already true is followed by a short back-off.
    pollfd p{fd_, POLLOUT, 0};
    timespec ts{static_cast<time_t>(left / 1'000'000'000), static_cast<long>(left % 1'000'000'000)};
    const int ready = ::ppoll(&p, 1, &ts, nullptr);
    if (ready > 0 && retries > 0) {
      const std::int64_t nap = std::min<std::int64_t>(deadline - monotonic_ns(), 20'000);
      if (nap > 0) {
        timespec ns{0, static_cast<long>(nap)};
        ::nanosleep(&ns, nullptr);
      }
    }
    ++retries;
    r = send(frame);
    if (r.status != SendStatus::kWouldBlock) break;
  }
  r.retries = retries;
  return r;
}

}  // namespace gyroless::socketcan
