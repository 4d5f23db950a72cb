// gyroless::socketcan on a real vcan0 (run through hil/vm/with-vcan; every case skips when no
// usable vcan0 exists, e.g. when the binary is started directly on a host without CAN).
#include "gyroless/socketcan/socket.hpp"

#include <gtest/gtest.h>
#include <linux/can/error.h>
#include <poll.h>
#include <time.h>

#include <array>
#include <cstdlib>
#include <string>

namespace gyroless::socketcan {
namespace {

constexpr const char* kIface = "vcan0";

bool vcan_usable() { return query_link(kIface).usable(); }

#define REQUIRE_VCAN()                                                           \
  do {                                                                           \
    if (!vcan_usable()) GTEST_SKIP() << "no usable vcan0 (run via with-vcan)";   \
  } while (0)

Socket open_or_die(const Options& o) {
  auto r = Socket::open(kIface, o);
  if (!r) {
    ADD_FAILURE() << r.error.message();
    return Socket{};
  }
  return std::move(*r.socket);
}

Options send_only() {
  Options o;
  o.filters = std::vector<Filter>{};  // receive nothing
  return o;
}

can::Frame fd_frame(std::uint32_t id, std::uint8_t fill) {
  can::Frame f;
  f.id = id;
  f.extended = true;
  f.fd = true;
  f.fd_flags = can::kFdFlagBrs;
  f.len = 64;
  for (std::size_t i = 0; i < f.len; ++i) f.data[i] = static_cast<std::uint8_t>(fill + i);
  return f;
}

// Waits until the socket is readable, then receives once.
std::size_t receive_some(Socket& s, std::span<ReceivedFrame> out, int timeout_ms = 1000) {
  pollfd p{s.fd(), POLLIN, 0};
  if (::poll(&p, 1, timeout_ms) <= 0) return 0;
  const auto r = s.receive(out);
  EXPECT_EQ(r.errnum, 0);
  return r.count;
}

std::int64_t realtime_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

TEST(Vcan, LinkQuery) {
  REQUIRE_VCAN();
  const LinkState s = query_link(kIface);
  EXPECT_TRUE(s.is_can);
  EXPECT_EQ(s.mtu, 72);
  auto tx = open_or_die(send_only());
  EXPECT_TRUE(tx.fd_capable());
  EXPECT_EQ(tx.ifindex(), s.ifindex);
}

TEST(Vcan, FiltersTimestampsAndFlags) {
  REQUIRE_VCAN();
  Options ro;
  ro.filters = std::vector<Filter>{Filter::exact(0x03200005u, true), Filter::exact(0x130, false)};
  auto rx = open_or_die(ro);
  auto tx = open_or_die(send_only());
  ASSERT_TRUE(rx.is_open() && tx.is_open());
  const std::int64_t before = realtime_ns();
  const can::Frame want = fd_frame(0x03200005u, 7);
  can::Frame other = fd_frame(0x03200006u, 1);   // filtered out
  can::Frame std_ext = fd_frame(0x130, 2);       // extended 0x130: filtered out (not standard)
  can::Frame classic;
  classic.id = 0x130;
  classic.len = 8;
  classic.data[0] = 0xAB;
  ASSERT_TRUE(tx.send(other).ok());
  ASSERT_TRUE(tx.send(std_ext).ok());
  ASSERT_TRUE(tx.send(want).ok());
  ASSERT_TRUE(tx.send(classic).ok());
  std::array<ReceivedFrame, 8> got{};
  std::size_t n = 0;
  while (n < 2) {
    const std::size_t k = receive_some(rx, std::span(got).subspan(n));
    if (k == 0) break;
    n += k;
  }
  ASSERT_EQ(n, 2u);
  EXPECT_TRUE(got[0].frame == want);
  EXPECT_TRUE(got[1].frame == classic);
  EXPECT_FALSE(got[1].frame.fd);
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_EQ(got[i].ifindex, rx.ifindex());
    EXPECT_TRUE(got[i].local);
    EXPECT_FALSE(got[i].own);
    EXPECT_GE(got[i].timestamp_ns, before);
    EXPECT_LE(got[i].timestamp_ns, realtime_ns());
  }
  EXPECT_EQ(rx.receive(got).count, 0u);  // nothing else arrived
}

TEST(Vcan, SendManySendsEveryFrameInOrder) {
  // More frames than one sendmmsg batch, FD and classic mixed: all arrive, in order, intact.
  REQUIRE_VCAN();
  auto rx = open_or_die(Options{});
  auto tx = open_or_die(send_only());
  std::array<can::Frame, Socket::kSendBatch + 5> frames{};
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (i % 3 == 2) {
      frames[i].id = 0x100 + static_cast<std::uint32_t>(i);
      frames[i].len = 8;
      frames[i].data[0] = static_cast<std::uint8_t>(i);
    } else {
      frames[i] = fd_frame(0x18000000u + static_cast<std::uint32_t>(i), static_cast<std::uint8_t>(i));
    }
  }
  const SendManyResult r = tx.send_many(frames);
  ASSERT_EQ(r.sent, frames.size()) << "errno " << r.failure.errnum;
  EXPECT_TRUE(r.failure.ok());
  std::array<ReceivedFrame, 64> got{};
  std::size_t n = 0;
  while (n < frames.size()) {
    const std::size_t k = receive_some(rx, std::span(got).subspan(n));
    if (k == 0) break;
    n += k;
  }
  ASSERT_EQ(n, frames.size());
  for (std::size_t i = 0; i < n; ++i) EXPECT_TRUE(got[i].frame == frames[i]) << "frame " << i;
}

TEST(Vcan, TimestampingAndOwnMessages) {
  REQUIRE_VCAN();
  Options o;
  o.timestamps = Timestamps::kTimestamping;
  o.recv_own_msgs = true;
  auto s = open_or_die(o);
  const std::int64_t before = realtime_ns();
  ASSERT_TRUE(s.send(fd_frame(0x1234, 3)).ok());
  std::array<ReceivedFrame, 2> got{};
  ASSERT_EQ(receive_some(s, got), 1u);
  EXPECT_TRUE(got[0].own);
  EXPECT_GE(got[0].timestamp_ns, before);
  EXPECT_LE(got[0].timestamp_ns, realtime_ns());
}

TEST(Vcan, BatchedReceive) {
  REQUIRE_VCAN();
  auto rx = open_or_die(Options{});
  auto tx = open_or_die(send_only());
  for (int i = 0; i < 10; ++i) {
    ASSERT_TRUE(tx.send(fd_frame(0x100u + static_cast<std::uint32_t>(i), 0)).ok());
  }
  std::array<ReceivedFrame, 4> got{};
  std::size_t total = 0;
  std::uint32_t expect_id = 0x100;
  for (int round = 0; round < 10 && total < 10; ++round) {
    const std::size_t k = receive_some(rx, got);
    EXPECT_LE(k, 4u);
    for (std::size_t i = 0; i < k; ++i) EXPECT_EQ(got[i].frame.id, expect_id++);
    total += k;
  }
  EXPECT_EQ(total, 10u);
}

TEST(Vcan, OverflowCounterAccountsForEveryFrame) {
  REQUIRE_VCAN();
  Options ro;
  ro.receive_buffer_bytes = 4096;  // the kernel doubles it; a few dozen frames fit
  auto rx = open_or_die(ro);
  auto tx = open_or_die(send_only());
  constexpr int kSent = 2000;
  for (int i = 0; i < kSent; ++i) {
    ASSERT_TRUE(tx.send_with_retry(fd_frame(0x200, static_cast<std::uint8_t>(i)),
                                   std::chrono::milliseconds(100)).ok());
  }
  std::array<ReceivedFrame, 64> got{};
  std::size_t received = 0;
  for (;;) {
    const auto r = rx.receive(got);
    ASSERT_EQ(r.errnum, 0);
    if (r.count == 0) break;
    received += r.count;
  }
  EXPECT_LT(received, static_cast<std::size_t>(kSent));
  // The kernel stamps its drop counter on each frame as it queues it: the frames that got in
  // before the queue filled carry 0. One more frame, sent after the drain, carries the count.
  ASSERT_TRUE(tx.send(fd_frame(0x200, 0)).ok());
  ASSERT_EQ(receive_some(rx, got), 1u);
  EXPECT_GT(rx.overflow_count(), 0u);
  EXPECT_EQ(received + rx.overflow_count(), static_cast<std::size_t>(kSent));
  EXPECT_EQ(rx.take_new_overflow(), rx.overflow_count());
  EXPECT_EQ(rx.take_new_overflow(), 0u);
}

TEST(Vcan, TheDropCounterIsReadWithoutAnotherFrame) {
  // SO_RXQ_OVFL rides only on frames queued after the drops: after the last burst, SO_MEMINFO
  // reads the count without waiting for a next frame (the end of a burst used to go uncounted).
  REQUIRE_VCAN();
  Options ro;
  ro.receive_buffer_bytes = 4096;
  auto rx = open_or_die(ro);
  EXPECT_EQ(rx.receive_buffer_bytes(), 8192);  // what the kernel granted: doubled (root: forced)
  auto tx = open_or_die(send_only());
  constexpr int kSent = 500;
  for (int i = 0; i < kSent; ++i) {
    ASSERT_TRUE(tx.send_with_retry(fd_frame(0x210, static_cast<std::uint8_t>(i)),
                                   std::chrono::milliseconds(100)).ok());
  }
  std::array<ReceivedFrame, 64> got{};
  std::size_t received = 0;
  for (;;) {
    const auto r = rx.receive(got);
    ASSERT_EQ(r.errnum, 0);
    if (r.count == 0) break;
    received += r.count;
  }
  ASSERT_LT(received, static_cast<std::size_t>(kSent));
  EXPECT_EQ(rx.overflow_count(), 0u);  // every frame received was queued before the drops
  ASSERT_TRUE(rx.refresh_overflow());
  EXPECT_EQ(received + rx.overflow_count(), static_cast<std::size_t>(kSent));
  EXPECT_EQ(rx.take_new_overflow(), rx.overflow_count());
}

TEST(Vcan, ErrorFramesOnlyWithAnErrorMask) {
  REQUIRE_VCAN();
  Options eo;
  eo.error_mask = CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_RESTARTED;
  auto with_mask = open_or_die(eo);
  auto without = open_or_die(Options{});
  auto tx = open_or_die(send_only());
  can::Frame err;
  err.error = true;
  err.id = CAN_ERR_BUSOFF;
  err.len = 8;
  const auto sr = tx.send(err);
  if (!sr.ok()) GTEST_SKIP() << "this kernel does not let a raw socket send an error frame";
  std::array<ReceivedFrame, 2> got{};
  ASSERT_EQ(receive_some(with_mask, got), 1u);
  EXPECT_TRUE(got[0].frame.error);
  EXPECT_EQ(got[0].frame.id & CAN_ERR_BUSOFF, static_cast<std::uint32_t>(CAN_ERR_BUSOFF));
  EXPECT_EQ(receive_some(without, got, 200), 0u);
}

TEST(Vcan, SendWithRetrySucceedsAtOnceWhenThereIsRoom) {
  REQUIRE_VCAN();
  auto tx = open_or_die(send_only());
  const auto r = tx.send_with_retry(fd_frame(0x300, 0), std::chrono::milliseconds(5));
  EXPECT_TRUE(r.ok());
  EXPECT_EQ(r.retries, 0u);
}

TEST(Vcan, InterfaceDownAndUpAgain) {
  REQUIRE_VCAN();
  auto rx = open_or_die(Options{});
  auto tx = open_or_die(send_only());
  ASSERT_EQ(std::system("ip link set vcan0 down"), 0);
  const LinkState down = query_link(kIface);
  EXPECT_TRUE(down.exists);
  EXPECT_FALSE(down.up);
  EXPECT_FALSE(down.usable());
  // The kernel reports the event once as a socket error on bound sockets...
  std::array<ReceivedFrame, 2> got{};
  pollfd p{rx.fd(), POLLIN, 0};
  ASSERT_EQ(::poll(&p, 1, 1000), 1);
  EXPECT_NE(p.revents & POLLERR, 0);
  EXPECT_EQ(rx.receive(got).errnum, ENETDOWN);
  EXPECT_EQ(rx.take_socket_error(), 0);  // consumed by the receive
  // ...and sending fails without blocking.
  const auto sr = tx.send(fd_frame(0x400, 0));
  EXPECT_EQ(sr.status, SendStatus::kError);
  EXPECT_EQ(sr.errnum, ENETDOWN);
  ASSERT_EQ(std::system("ip link set vcan0 up"), 0);
  EXPECT_TRUE(query_link(kIface).usable());
  // A freshly opened pair works again.
  auto rx2 = open_or_die(Options{});
  auto tx2 = open_or_die(send_only());
  ASSERT_TRUE(tx2.send(fd_frame(0x401, 1)).ok());
  ASSERT_EQ(receive_some(rx2, got), 1u);
  EXPECT_EQ(got[0].frame.id, 0x401u);
}

}  // namespace
}  // namespace gyroless::socketcan
