# gyroless::socketcan: a RAII SocketCAN CAN_RAW socket (docs/daemon.md, "SocketCAN"): FD
# frames, kernel filters, error frames, receive timestamps, the overflow counter, batched
# recvmmsg, bounded ENOBUFS retry, link-state queries. Used by gyrolessd's live mode and the
# HIL tools. The frame conversion is can-protocol's socketcan.hpp. unique_fd.hpp: an owned
# descriptor (the interface queries' control socket, the daemon's signalfd/epoll/timerfds).
add_library(gyroless_socketcan src/socket.cpp src/link.cpp src/send.cpp)
add_library(gyroless::socketcan ALIAS gyroless_socketcan)
target_include_directories(gyroless_socketcan PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(gyroless_socketcan PUBLIC gyroless::can)
gyroless_target_defaults(gyroless_socketcan)

if(GYROLESS_BUILD_TESTS)
  # No CAN needed: errors, filter building, link queries of non-CAN interfaces.
  gyroless_add_test(socketcan_test LABELS unit SOURCES tests/socket_test.cpp
    LIBS gyroless::socketcan)
  # Real sockets on vcan0 (QEMU guest on a kernel without CAN). One with-vcan boot runs the
  # whole binary, so it is registered as one CTest test, not discovered per case.
  add_executable(socketcan_vcan_test tests/socket_vcan_test.cpp)
  gyroless_target_defaults(socketcan_vcan_test)
  target_link_libraries(socketcan_vcan_test PRIVATE gyroless::socketcan GTest::gtest_main)
  add_test(NAME socketcan_vcan
           COMMAND ${PROJECT_SOURCE_DIR}/hil/vm/with-vcan --timeout 600 --
                   $<TARGET_FILE:socketcan_vcan_test>
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(socketcan_vcan PROPERTIES LABELS "hil" TIMEOUT 900 PROCESSORS 2)
endif()
