// gyrolessd's optional real-time setup ([daemon] sched_fifo_priority, mlockall,
// cpu_affinity), applied once at start (docs/daemon.md, "Real time").
#pragma once

#include "gyroless/config/config.hpp"

#include <spdlog/spdlog.h>

#include <string>

namespace gyroless::live {

/// [daemon] sched_fifo_priority, mlockall, cpu_affinity. Returns an empty string or why not.
std::string apply_realtime(const DaemonConfig& d, spdlog::logger& log);

}  // namespace gyroless::live
