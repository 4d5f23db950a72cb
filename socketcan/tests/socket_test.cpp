// gyroless::socketcan without a CAN bus: error objects, filter building, link queries.
#include "gyroless/socketcan/socket.hpp"

#include <gtest/gtest.h>
#include <linux/can/error.h>

#include <cerrno>
#include <string>

namespace gyroless::socketcan {
namespace {

TEST(SocketCanError, MessageNamesInterfaceOperationAndErrno) {
  const Error e{"vcan3", "bind", ENODEV, ""};
  const std::string m = e.message();
  EXPECT_NE(m.find("vcan3"), std::string::npos) << m;
  EXPECT_NE(m.find("bind"), std::string::npos) << m;
  EXPECT_NE(m.find("errno 19"), std::string::npos) << m;
  const Error d{"lo", "", 0, "is not a CAN interface"};
  EXPECT_EQ(d.message(), "lo: is not a CAN interface");
}

TEST(SocketCanOpen, NonexistentInterfaceGivesClearError) {
  const auto r = Socket::open("gyrnosuch0");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error.iface, "gyrnosuch0");
  EXPECT_EQ(r.error.errnum, ENODEV);
  const std::string m = r.error.message();
  EXPECT_NE(m.find("gyrnosuch0"), std::string::npos) << m;
  EXPECT_NE(m.find("no such network interface"), std::string::npos) << m;
}

TEST(SocketCanOpen, BadNamesAndOptionsAreRejectedBeforeAnySocket) {
  auto r = Socket::open("");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error.message().find("empty interface name"), std::string::npos);
  r = Socket::open("a-name-that-is-far-too-long");
  ASSERT_FALSE(r);
  EXPECT_NE(r.error.message().find("longer than 15"), std::string::npos) << r.error.message();

  Options zero;
  zero.batch_capacity = 0;
  r = Socket::open("lo", zero);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error.message().find("batch capacity"), std::string::npos);

  Options many;
  many.filters = std::vector<Filter>(513, Filter::exact(1, false));
  r = Socket::open("lo", many);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error.message().find("513 receive filters"), std::string::npos);

  Options badmask;
  badmask.error_mask = 0x80000000u;
  r = Socket::open("lo", badmask);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error.message().find("CAN_ERR_MASK"), std::string::npos);
}

TEST(SocketCanOpen, LoopbackIsNotACanInterface) {
  // "lo" exists everywhere and is never ARPHRD_CAN, with or without CAN in the kernel.
  const auto r = Socket::open("lo");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error.message(), "lo: is not a CAN interface");
}

TEST(SocketCanLink, QueriesWithoutCan) {
  const LinkState lo = query_link("lo");
  EXPECT_TRUE(lo.exists);
  EXPECT_TRUE(lo.up);
  EXPECT_FALSE(lo.is_can);
  EXPECT_FALSE(lo.usable());
  EXPECT_GT(lo.ifindex, 0);
  const LinkState none = query_link("gyrnosuch0");
  EXPECT_FALSE(none.exists);
  EXPECT_EQ(none.errnum, ENODEV);
  EXPECT_FALSE(query_link("").exists);

  Error err;
  EXPECT_EQ(interface_index("lo", &err), lo.ifindex);
  EXPECT_FALSE(interface_index("gyrnosuch0", &err));
  EXPECT_EQ(err.errnum, ENODEV);
}

TEST(SocketCanFilters, BuildsKernelFilters) {
  const std::vector<Filter> in{
      Filter::exact(0x03200005u, true),
      {0x03240007u, 0x1FFCFFFFu, true, false},
      Filter::exact(0x130, false),
      {0x7FF, 0xFFFFFFFFu, false, true},
      {0xFFFFFFFFu, 0xFFFFFFFFu, true, false},
  };
  const auto k = build_filters(in);
  ASSERT_EQ(k.size(), in.size());
  EXPECT_EQ(k[0].can_id, 0x03200005u | CAN_EFF_FLAG);
  EXPECT_EQ(k[0].can_mask, CAN_EFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG);
  EXPECT_EQ(k[1].can_id, 0x03240007u | CAN_EFF_FLAG);
  EXPECT_EQ(k[1].can_mask, 0x1FFCFFFFu | CAN_EFF_FLAG | CAN_RTR_FLAG);
  // A standard filter must not match extended frames: CAN_EFF_FLAG is in the mask, not the id.
  EXPECT_EQ(k[2].can_id, 0x130u);
  EXPECT_EQ(k[2].can_mask, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG);
  EXPECT_EQ(k[3].can_id, 0x7FFu | CAN_INV_FILTER);
  EXPECT_EQ(k[3].can_mask, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG);
  // Out-of-range bits are clipped instead of spilling into the flag bits.
  EXPECT_EQ(k[4].can_id, CAN_EFF_MASK | CAN_EFF_FLAG);
  EXPECT_TRUE(build_filters({}).empty());
}

TEST(SocketCanSocket, DefaultSocketIsClosedAndSafe) {
  Socket s;
  EXPECT_FALSE(s.is_open());
  std::array<ReceivedFrame, 4> batch{};
  EXPECT_EQ(s.receive(batch).errnum, EBADF);
  const auto r = s.send(can::Frame{});
  EXPECT_EQ(r.status, SendStatus::kError);
  EXPECT_EQ(r.errnum, EBADF);
  const std::array<can::Frame, 3> frames{};
  const auto m = s.send_many(frames);
  EXPECT_EQ(m.sent, 0u);
  EXPECT_EQ(m.failure.status, SendStatus::kError);
  EXPECT_EQ(m.failure.errnum, EBADF);
  EXPECT_TRUE(s.send_many({}).failure.ok());  // nothing to send: nothing failed
  s.close();
  Socket moved = std::move(s);
  EXPECT_FALSE(moved.is_open());
}

}  // namespace
}  // namespace gyroless::socketcan
