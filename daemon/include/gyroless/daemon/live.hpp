// gyrolessd live mode (docs/daemon.md): SocketCAN in and out, one epoll event loop.
//
//   epoll_wait -> CAN sockets (recvmmsg batches -> Engine::on_frame, error frames counted)
//              -> timerfd (assembly deadline)        -> Engine::on_tick
//              -> timerfd (tick: stale, health, stats, watchdog, interface reopen)
//              -> signalfd (SIGTERM/SIGINT stop, SIGHUP reload)
//
// Nothing blocks outside epoll_wait except the bounded ENOBUFS retry of a send.
#pragma once

#include "gyroless/config/config.hpp"

#include <spdlog/logger.h>

#include <string>

namespace gyroless {

struct LiveOptions {
  std::string config_path;        // for SIGHUP reloads
  double test_stall_after_s{-1};  // test only: the loop stops (sleeps forever) after this long
};

/// Runs the live daemon until SIGTERM / SIGINT; returns the process exit code (0 after a
/// clean stop; 69 when an interface cannot be opened at start, 77 when a real-time option is
/// not permitted, 71 when the event loop's descriptors cannot be created).
int run_live(const Config& config, const LiveOptions& options, spdlog::logger& log);

}  // namespace gyroless
