#include "realtime.hpp"

#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace gyroless::live {

std::string apply_realtime(const DaemonConfig& d, spdlog::logger& log) {
  if (!d.cpu_affinity.empty()) {
    cpu_set_t set;
    CPU_ZERO(&set);
    const long online = ::sysconf(_SC_NPROCESSORS_CONF);
    std::string list;
    for (const int cpu : d.cpu_affinity) {
      if (online > 0 && cpu >= online) {
        return "[daemon] cpu_affinity: CPU " + std::to_string(cpu) + " does not exist (this machine has " +
               std::to_string(online) + ")";
      }
      CPU_SET(static_cast<std::size_t>(cpu), &set);
      list += (list.empty() ? "" : ",") + std::to_string(cpu);
    }
    if (::sched_setaffinity(0, sizeof set, &set) != 0) {
      return "[daemon] cpu_affinity = [" + list + "]: sched_setaffinity: " + std::strerror(errno) +
             " (the CPUs may be outside this service's CPUAffinity= / cpuset)";
    }
    log.info("realtime: running on CPU(s) {}", list);
  }
  if (d.mlockall) {
    if (::mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
      const int e = errno;
      rlimit rl{};
      ::getrlimit(RLIMIT_MEMLOCK, &rl);
      return std::string("[daemon] mlockall = true: mlockall(MCL_CURRENT | MCL_FUTURE): ") +
             std::strerror(e) + " (needs CAP_IPC_LOCK or RLIMIT_MEMLOCK above the daemon's size, " +
             "e.g. LimitMEMLOCK=infinity; the current limit is " +
             (rl.rlim_cur == RLIM_INFINITY ? std::string("unlimited")
                                           : std::to_string(rl.rlim_cur) + " bytes") +
             ")";
    }
    log.info("realtime: memory locked (mlockall)");
  }
  if (d.sched_fifo_priority > 0) {
    sched_param sp{};
    sp.sched_priority = d.sched_fifo_priority;
    if (::sched_setscheduler(0, SCHED_FIFO, &sp) != 0) {
      const int e = errno;
      rlimit rl{};
      ::getrlimit(RLIMIT_RTPRIO, &rl);
      return "[daemon] sched_fifo_priority = " + std::to_string(d.sched_fifo_priority) +
             ": sched_setscheduler(SCHED_FIFO): " + std::strerror(e) +
             " (needs CAP_SYS_NICE or RLIMIT_RTPRIO >= the priority, e.g. LimitRTPRIO=" +
             std::to_string(d.sched_fifo_priority) + "; the current limit is " +
             (rl.rlim_cur == RLIM_INFINITY ? std::string("unlimited")
                                           : std::to_string(rl.rlim_cur)) +
             ")";
    }
    log.info("realtime: SCHED_FIFO priority {}", d.sched_fifo_priority);
  }
  return {};
}

}  // namespace gyroless::live
