// gyroless::socketcan: a RAII Linux SocketCAN CAN_RAW socket for the live daemon and the HIL
// tools (docs/daemon.md, "SocketCAN").
//
//   auto opened = socketcan::Socket::open("vcan0", options);
//   if (!opened) { log(opened.error.message()); ... }
//   socketcan::Socket sock = std::move(*opened.socket);
//   std::array<socketcan::ReceivedFrame, 32> batch;
//   const auto r = sock.receive(batch);        // recvmmsg, non-blocking, no allocation
//   sock.send_with_retry(frame, 2ms);          // ENOBUFS retried with poll(POLLOUT), bounded
//
// Everything is set up in open(): CAN_RAW_FD_FRAMES, kernel ID filters (CAN_RAW_FILTER),
// the error-frame mask (CAN_RAW_ERR_FILTER), receive timestamps (SO_TIMESTAMPNS or
// SO_TIMESTAMPING), the receive-overflow counter (SO_RXQ_OVFL), loopback / own messages,
// buffer sizes, O_NONBLOCK. open() allocates (the receive batch buffers) and may return an
// error object; receive() and send() neither allocate nor throw. Frames are converted with
// can-protocol's socketcan.hpp, so callers only see gyroless::can::Frame.
#pragma once

#include "gyroless/can/frame.hpp"

#include <linux/can.h>
#include <sys/socket.h>
#include <sys/uio.h>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace gyroless::socketcan {

/// What went wrong, with the interface and the system call it happened in. errnum is the
/// errno (0 for errors found without a system call, e.g. a name that is too long).
struct Error {
  std::string iface;
  std::string operation;  // e.g. "bind", "setsockopt(CAN_RAW_FD_FRAMES)", "lookup"
  int errnum{0};
  std::string detail;     // extra words, e.g. "is not a CAN interface"

  /// "vcan0: bind: No such device (errno 19)" / "lo: is not a CAN interface (ARPHRD 772)".
  std::string message() const;
};

/// One kernel receive filter: a frame passes when (frame id & mask) == (id & mask) and its
/// format (11/29-bit) matches `extended`. Remote frames never pass (the RTR bit is in the
/// mask); `inverted` passes everything the filter would not.
struct Filter {
  std::uint32_t id{0};
  std::uint32_t mask{0};
  bool extended{true};
  bool inverted{false};

  static Filter exact(std::uint32_t id, bool extended) noexcept {
    return {id, extended ? can::kExtendedIdMask : can::kStandardIdMask, extended, false};
  }
};

/// The struct can_filter list of CAN_RAW_FILTER for these filters (ids and masks clipped to
/// 11/29 bits, CAN_EFF_FLAG and CAN_RTR_FLAG in every mask).
std::vector<can_filter> build_filters(std::span<const Filter> filters);

enum class Timestamps : std::uint8_t {
  kNone,         // timestamp_ns is 0
  kSocket,       // SO_TIMESTAMPNS: the kernel's receive time (CLOCK_REALTIME)
  kTimestamping, // SO_TIMESTAMPING, software receive stamps (and hardware ones when the
                 // controller provides them; the hardware stamp wins)
};

struct Options {
  bool fd_frames{true};                 // CAN_RAW_FD_FRAMES (needs an interface MTU of 72 to send FD)
  /// Kernel filters. nullopt: receive every frame; an empty list: receive no data frames
  /// (a send-only socket). At most 512 (CAN_RAW_FILTER_MAX).
  std::optional<std::vector<Filter>> filters{};
  /// CAN_RAW_ERR_FILTER: the error classes (CAN_ERR_* bits of linux/can/error.h, within
  /// CAN_ERR_MASK) delivered as error frames; 0 = none.
  std::uint32_t error_mask{0};
  Timestamps timestamps{Timestamps::kSocket};
  bool rx_overflow_counter{true};       // SO_RXQ_OVFL: the kernel's drop counter per frame
  bool loopback{true};                  // CAN_RAW_LOOPBACK: other local sockets see our frames
  bool recv_own_msgs{false};            // CAN_RAW_RECV_OWN_MSGS: this socket sees its own frames
  bool nonblocking{true};               // O_NONBLOCK
  /// SO_RCVBUFFORCE (with CAP_NET_ADMIN), else SO_RCVBUF (capped by net.core.rmem_max);
  /// 0 = the kernel default. The kernel doubles the value for its bookkeeping.
  int receive_buffer_bytes{0};
  int send_buffer_bytes{0};             // SO_SNDBUF; 0 = the kernel default
  std::size_t batch_capacity{64};       // most frames one receive() returns (1..1024)
};

/// One received frame.
struct ReceivedFrame {
  can::Frame frame;
  /// Per Options::timestamps (CLOCK_REALTIME ns), 0 = none. A frame the kernel did not stamp
  /// although stamps are on (the first frames after a socket switched them on: the kernel
  /// enables receive stamping from a work queue) gets the time of the receive() call instead,
  /// as the kernel itself does for SO_TIMESTAMPNS.
  std::int64_t timestamp_ns{0};
  int ifindex{0};                // interface it came from
  std::uint32_t overflow{0};     // SO_RXQ_OVFL: frames the kernel dropped on this socket so far
  bool local{false};             // sent by a socket of this host (MSG_DONTROUTE)
  bool own{false};               // sent by this very socket (MSG_CONFIRM)
};

struct ReceiveResult {
  std::size_t count{0};  // frames written to the front of the span
  int errnum{0};         // 0, or the errno of a failed recvmmsg (never EAGAIN: that is count 0)
};

enum class SendStatus : std::uint8_t {
  kSent,        // handed to the kernel
  kWouldBlock,  // ENOBUFS / EAGAIN: the transmit queue is full (send_with_retry: budget spent)
  kError,       // any other errno (e.g. ENETDOWN, EINVAL for FD on a classic interface)
};

struct SendResult {
  SendStatus status{SendStatus::kSent};
  int errnum{0};            // errno for kWouldBlock / kError
  std::uint32_t retries{0}; // send_with_retry: attempts after the first
  bool ok() const noexcept { return status == SendStatus::kSent; }
};

/// What send_many() did: the frames that went out (the first `sent`, in order) and the
/// result of the first one that did not (kSent when every frame went out).
struct SendManyResult {
  std::size_t sent{0};
  SendResult failure;
};

struct OpenResult;

class Socket {
 public:
  Socket() noexcept = default;
  ~Socket();
  Socket(Socket&& other) noexcept;
  Socket& operator=(Socket&& other) noexcept;
  Socket(const Socket&) = delete;
  Socket& operator=(const Socket&) = delete;

  /// Opens a CAN_RAW socket bound to `iface` with `options`. Errors name the interface and
  /// the failing call: a name that is too long, no such interface, not a CAN interface, no
  /// CAN in the kernel (socket: Address family not supported), a rejected option.
  static OpenResult open(std::string_view iface, const Options& options = {});

  bool is_open() const noexcept { return fd_ >= 0; }
  int fd() const noexcept { return fd_; }
  int ifindex() const noexcept { return ifindex_; }
  const std::string& iface() const noexcept { return iface_; }
  /// The interface MTU at open is CANFD_MTU (72) and fd_frames is on: FD frames can be sent.
  bool fd_capable() const noexcept { return fd_capable_; }
  std::size_t batch_capacity() const noexcept { return frames_.size(); }

  /// Reads up to min(out.size(), batch_capacity()) frames with one recvmmsg(MSG_DONTWAIT).
  /// Nothing pending: count 0, errnum 0. A pending socket error (ENETDOWN when the interface
  /// went down) is returned once as errnum. No allocation.
  ReceiveResult receive(std::span<ReceivedFrame> out) noexcept;

  /// One write() of the frame (CANFD_MTU bytes for FD frames, CAN_MTU for classic ones).
  SendResult send(const can::Frame& frame) noexcept;
  /// send(), and while the kernel says ENOBUFS / EAGAIN, waits with ppoll(POLLOUT) and retries
  /// until `budget` has passed; then kWouldBlock (the caller counts a dropped frame). Never
  /// waits longer than `budget` (plus one system call).
  SendResult send_with_retry(const can::Frame& frame, std::chrono::nanoseconds budget) noexcept;
  /// The frames in order, kSendBatch per sendmmsg(MSG_DONTWAIT) system call rather than one
  /// write() each. Stops at the first frame the kernel refuses (ENOBUFS, a link gone, ...):
  /// that frame and those after it were not sent (retry them with send_with_retry()). No
  /// allocation.
  SendManyResult send_many(std::span<const can::Frame> frames) noexcept;
  static constexpr std::size_t kSendBatch = 16;

  /// The kernel's count of frames it dropped because this socket's receive queue was full, as
  /// last seen: on a received frame (SO_RXQ_OVFL) or by refresh_overflow().
  std::uint32_t overflow_count() const noexcept { return overflow_; }
  /// Reads the drop counter now (SO_MEMINFO). SO_RXQ_OVFL carries it only on frames queued
  /// after the drops, so the frames lost at the end of a burst would stay uncounted until the
  /// next frame arrives; call this before reporting. false when the kernel does not say.
  bool refresh_overflow() noexcept;
  /// Frames lost since the last call (difference of the drop counter, wrap-safe).
  std::uint32_t take_new_overflow() noexcept;
  /// The receive buffer the kernel granted (SO_RCVBUF as read back: twice the usable size, as
  /// the kernel doubles what it is asked for), or -1 when it cannot be read.
  int receive_buffer_bytes() const noexcept;

  /// Reads and clears the socket's pending error (SO_ERROR); 0 when none.
  int take_socket_error() noexcept;

  void close() noexcept;

 private:
  int fd_{-1};
  int ifindex_{0};
  bool fd_capable_{false};
  bool stamped_{false};  // Options::timestamps != kNone
  std::string iface_;
  void note_drops(std::uint32_t drops) noexcept;

  std::uint32_t overflow_{0};
  std::uint32_t overflow_reported_{0};
  // recvmmsg storage, one entry per batch slot (allocated in open(), reused by receive()).
  std::vector<mmsghdr> headers_;
  std::vector<iovec> iov_;
  std::vector<sockaddr_can> addrs_;
  std::vector<canfd_frame> frames_;
  std::vector<std::uint64_t> control_;  // 8-byte aligned cmsg space
  std::size_t control_words_{0};        // per slot
};

/// The result of Socket::open: a socket or an error.
struct OpenResult {
  std::optional<Socket> socket;
  Error error;
  explicit operator bool() const noexcept { return socket.has_value(); }
};

/// Link state of an interface (ioctl SIOCGIFFLAGS / SIOCGIFINDEX / SIOCGIFMTU on an AF_UNIX
/// socket: works without CAN in the kernel and under RestrictAddressFamilies=AF_UNIX AF_CAN).
struct LinkState {
  bool exists{false};
  bool up{false};       // IFF_UP
  bool running{false};  // IFF_RUNNING (carrier / operational)
  bool is_can{false};   // ARPHRD_CAN
  int ifindex{0};
  int mtu{0};           // 16 classic CAN, 72 CAN FD
  int errnum{0};        // errno of the failed lookup (ENODEV when the interface does not exist)

  bool usable() const noexcept { return exists && up && running && is_can; }
};

/// Queries the interface. No allocation; at most a few system calls.
LinkState query_link(std::string_view iface) noexcept;

/// The interface index, or nullopt with `error` set (no such interface, name too long).
std::optional<int> interface_index(std::string_view iface, Error* error = nullptr);

}  // namespace gyroless::socketcan
