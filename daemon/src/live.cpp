// gyrolessd live mode: the event loop. See live.hpp and docs/daemon.md.
#include "gyroless/daemon/live.hpp"

#include "gyroless/can/ids.hpp"
#include "gyroless/daemon/engine.hpp"
#include "gyroless/daemon/gyrolessd.hpp"
#include "gyroless/daemon/sd_notify.hpp"
#include "gyroless/pipeline/calibrations.hpp"
#include "gyroless/socketcan/socket.hpp"
#include "gyroless/socketcan/unique_fd.hpp"

#include <linux/can/error.h>
#include <sched.h>
#include <signal.h>
#include <sys/epoll.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/signalfd.h>
#include <sys/timerfd.h>
#include <unistd.h>

#include <spdlog/spdlog.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace gyroless {
namespace {

// Error classes the input sockets subscribe to (linux/can/error.h). Arbitration loss is left
// out: it is normal operation for a transmitter, not a fault.
constexpr std::uint32_t kErrorMask = CAN_ERR_TX_TIMEOUT | CAN_ERR_CRTL | CAN_ERR_PROT |
                                     CAN_ERR_TRX | CAN_ERR_ACK | CAN_ERR_BUSOFF |
                                     CAN_ERR_BUSERROR | CAN_ERR_RESTARTED;
constexpr std::int64_t kSendBudgetNs = 2'000'000;  // ENOBUFS retry budget per output burst
constexpr double kLinkCheckS = 0.25;               // how often a down interface is probed
constexpr std::size_t kBatch = 64;                 // frames per recvmmsg
constexpr int kMaxBatchesPerWake = 16;             // then the other descriptors get a turn
constexpr double kErrorLogPeriodS = 1.0;           // error-frame / send-error log rate limit

enum : std::uint64_t { kTagSignal = 1, kTagDeadline = 2, kTagTick = 3, kTagOutput = 4 };
constexpr std::uint64_t kTagInput0 = 100;

/// Kernel filters for the configured clusters: the sample frame and the 8 classic segments of
/// each (3 filters per cluster); with more clusters than 512 filters allow, the frame kinds
/// only, and the intake ignores the other clusters.
std::vector<socketcan::Filter> cluster_filters(const Config& cfg) {
  std::vector<socketcan::Filter> f;
  const auto add = [&f](std::uint32_t kind, std::uint32_t kind_mask, std::uint32_t source,
                        std::uint32_t source_mask) {
    f.push_back({(kind << 16) | source, (kind_mask << 16) | source_mask, true, false});
  };
  if (cfg.clusters.size() * 3 <= 510) {
    for (const ClusterConfig& c : cfg.clusters) {
      add(can::kKindSample, 0x1FFF, c.id, 0xFFFF);
      add(can::kKindSegment0, 0x1FFC, c.id, 0xFFFF);      // segments 0..3
      add(can::kKindSegment0 + 4, 0x1FFC, c.id, 0xFFFF);  // segments 4..7
    }
  } else {
    add(can::kKindSample, 0x1FFF, 0, 0);
    add(can::kKindSegment0, 0x1FFC, 0, 0);
    add(can::kKindSegment0 + 4, 0x1FFC, 0, 0);
  }
  return f;
}

socketcan::Options input_options(const Config& cfg) {
  socketcan::Options o;
  o.filters = cluster_filters(cfg);
  o.error_mask = kErrorMask;
  o.timestamps = socketcan::Timestamps::kSocket;
  o.rx_overflow_counter = true;
  o.receive_buffer_bytes = cfg.can.receive_buffer_bytes;  // capped by rmem_max if unprivileged
  o.batch_capacity = kBatch;
  return o;
}

socketcan::Options output_options() {
  socketcan::Options o;
  o.filters = std::vector<socketcan::Filter>{};  // send only
  o.timestamps = socketcan::Timestamps::kNone;
  o.rx_overflow_counter = false;
  o.loopback = true;  // other local sockets (candump, a second daemon) see our frames
  o.batch_capacity = 1;
  return o;
}

/// One interface socket.
struct Port {
  std::string iface;
  bool input{true};
  socketcan::Socket sock;
  bool up{false};
  double next_check{0.0};
  double last_error_log{-1e9};
  double last_error_frame_log{-1e9};
  std::uint64_t unlogged_errors{0};  // error frames since the last error-frame log line
};

std::string rejected_by_kind(const can::RejectCounters& r) {
  std::string out;
  for (std::size_t k = 1; k < can::kRejectKinds; ++k) {
    if (r.counts[k] == 0) continue;
    if (!out.empty()) out += ", ";
    out += std::string(can::reject_name(static_cast<can::Reject>(k))) + " " +
           std::to_string(r.counts[k]);
  }
  return out.empty() ? "none" : out;
}

const char* state_name(can::DaemonState s) noexcept {
  switch (s) {
    case can::DaemonState::kStarting: return "starting";
    case can::DaemonState::kRunning: return "running";
    case can::DaemonState::kDegraded: return "degraded";
    case can::DaemonState::kNoOutput: return "no output";
    case can::DaemonState::kStopping: return "stopping";
  }
  return "?";
}

/// [daemon] sched_fifo_priority, mlockall, cpu_affinity. Returns an empty string or why not.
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

bool is_link_gone(int e) noexcept { return e == ENETDOWN || e == ENODEV || e == ENXIO; }

class Live final : public OutputSink, public EngineObserver {
 public:
  Live(const Config& config, const LiveOptions& options, spdlog::logger& log)
      : config_(config), options_(options), log_(log) {}

  int run();

  // OutputSink
  void begin_burst() noexcept override { burst_deadline_ns_ = monotonic_ns() + kSendBudgetNs; }
  void send(const can::Frame& frame) noexcept override;
  void send_burst(std::span<const can::Frame> frames) noexcept override;
  // EngineObserver
  void cluster_stale(std::size_t index, std::uint16_t id, bool stale) noexcept override;
  void rejected(std::uint16_t cluster, can::Reject why) noexcept override;
  void state_changed(can::DaemonState state) noexcept override;
  void fdir_event(const Pipeline::ClusterFdirEvent& event) noexcept override;

 private:
  bool open_port(Port& p, const Config& cfg, std::string* why);
  void report_receive_buffer(const Port& p, const Config& cfg);
  void collect_overflow(Port& p, double now, bool refresh);
  void add_to_epoll(Port& p, std::uint64_t tag);
  void mark_down(Port& p, int err, double now);
  void check_links(double now);
  bool read_port(std::size_t index);
  void drain_inputs();
  void error_frame(Port& p, const can::Frame& f, double now);
  void summarise_errors(Port& p, double now);
  void on_signal();
  void reload();
  void on_tick_timer();
  void arm_deadline();
  double arm_tick();
  void log_stats(double now, bool final_line = false);
  void set_status(const std::string& s);
  std::string describe_ports() const;
  [[noreturn]] void stall();

  Config config_;
  LiveOptions options_;
  spdlog::logger& log_;
  LiveCounters counters_;
  std::unique_ptr<Engine> engine_;
  std::vector<Port> inputs_;
  Port output_;
  SdNotifier notifier_;
  int epoll_{-1};
  int signal_fd_{-1};
  int deadline_fd_{-1};
  int tick_fd_{-1};
  double armed_deadline_{-1.0};
  double start_{0.0};
  double next_stats_{0.0};
  double next_link_check_{0.0};
  double next_ping_{0.0};
  double ping_period_{0.0};
  double stats_t_{0.0};
  LiveCounters stats_prev_;
  std::int64_t burst_deadline_ns_{0};
  bool stop_{false};
  std::array<socketcan::ReceivedFrame, kBatch> batch_{};
  std::array<double, can::kRejectKinds> reject_logged_{};
  double last_drop_log_{-1e9};
  std::string status_;
};

void Live::set_status(const std::string& s) {
  if (s == status_) return;
  status_ = s;
  notifier_.status(s);
}

std::string Live::describe_ports() const {
  std::string in;
  for (const Port& p : inputs_) in += (in.empty() ? "" : ",") + p.iface + (p.up ? "" : "(down)");
  return in + " -> " + output_.iface + (output_.up ? "" : "(down)");
}

bool Live::open_port(Port& p, const Config& cfg, std::string* why) {
  auto r = socketcan::Socket::open(p.iface, p.input ? input_options(cfg) : output_options());
  if (!r) {
    if (why != nullptr) *why = r.error.message();
    return false;
  }
  p.sock = std::move(*r.socket);
  p.up = true;
  if (p.input) report_receive_buffer(p, cfg);
  return true;
}

void Live::report_receive_buffer(const Port& p, const Config& cfg) {
  // The kernel doubles what it is asked for; without CAP_NET_ADMIN it caps the request at
  // net.core.rmem_max (SO_RCVBUF), silently.
  const long asked = 2L * cfg.can.receive_buffer_bytes;
  const int granted = p.sock.receive_buffer_bytes();
  if (granted < 0) return;
  if (granted >= asked) {
    log_.info("{}: receive buffer {} bytes ([can] receive_buffer_bytes = {}, doubled by the kernel)",
              p.iface, granted, cfg.can.receive_buffer_bytes);
    return;
  }
  log_.warn("{}: receive buffer {} bytes, less than the {} asked for ([can] receive_buffer_bytes = "
            "{}, doubled by the kernel): net.core.rmem_max caps it without CAP_NET_ADMIN. A stall "
            "of the daemon loses frames {:.1f} times sooner; install /usr/lib/sysctl.d/"
            "60-gyroless.conf (the package does) or raise net.core.rmem_max (docs/daemon.md)",
            p.iface, granted, asked, cfg.can.receive_buffer_bytes,
            static_cast<double>(asked) / static_cast<double>(std::max(granted, 1)));
}

void Live::collect_overflow(Port& p, double now, bool refresh) {
  // SO_RXQ_OVFL comes with frames queued after the drops; at the end of a burst only a fresh
  // read of the counter (SO_MEMINFO) sees the last ones.
  if (refresh) p.sock.refresh_overflow();
  const std::uint32_t lost = p.sock.take_new_overflow();
  if (lost == 0) return;
  counters_.rx_overflow += lost;
  if (now - p.last_error_log >= kErrorLogPeriodS) {
    p.last_error_log = now;
    log_.warn("{}: the kernel dropped {} received frame(s): receive queue full ({} so far)", p.iface,
              lost, counters_.rx_overflow);
  }
}

void Live::add_to_epoll(Port& p, std::uint64_t tag) {
  epoll_event ev{};
  ev.events = p.input ? static_cast<std::uint32_t>(EPOLLIN) : 0u;  // the output socket only reports errors (EPOLLERR)
  ev.data.u64 = tag;
  if (::epoll_ctl(epoll_, EPOLL_CTL_ADD, p.sock.fd(), &ev) != 0) {
    log_.error("{}: epoll_ctl(ADD): {}", p.iface, std::strerror(errno));
  }
}

void Live::mark_down(Port& p, int err, double now) {
  if (!p.up) return;
  if (p.sock.is_open()) ::epoll_ctl(epoll_, EPOLL_CTL_DEL, p.sock.fd(), nullptr);
  p.sock.close();
  p.up = false;
  p.next_check = now;  // probe at the next tick
  ++counters_.link_down;
  log_.warn("{}: {} ({}); {} reopened when the interface is back", p.iface,
            err == ENETDOWN ? "interface went down" : "socket failed", std::strerror(err),
            p.input ? "sample input" : "output");
  set_status("waiting for " + p.iface + " (" + std::strerror(err) + "): " + describe_ports());
}

void Live::check_links(double now) {
  const auto probe = [&](Port& p, std::uint64_t tag) {
    if (p.up || now < p.next_check) return;
    p.next_check = now + kLinkCheckS;
    const socketcan::LinkState s = socketcan::query_link(p.iface);
    if (!s.usable()) return;
    std::string why;
    if (!open_port(p, config_, &why)) {
      if (now - p.last_error_log >= kErrorLogPeriodS * 10) {
        p.last_error_log = now;
        log_.warn("{}: is up again but cannot be reopened: {}", p.iface, why);
      }
      return;
    }
    add_to_epoll(p, tag);
    ++counters_.reopened;
    if (p.input) engine_->abandon_partial_payloads();  // the sequence checks count the loss
    log_.info("{}: interface is back, {} socket reopened", p.iface, p.input ? "input" : "output");
    set_status(std::string(state_name(engine_->state(now))) + ": " + describe_ports());
  };
  for (std::size_t i = 0; i < inputs_.size(); ++i) probe(inputs_[i], kTagInput0 + i);
  probe(output_, kTagOutput);
}

void Live::send(const can::Frame& frame) noexcept {
  if (!output_.up) {
    ++counters_.send_errors;
    return;
  }
  const std::int64_t left = std::max<std::int64_t>(0, burst_deadline_ns_ - monotonic_ns());
  const socketcan::SendResult r = output_.sock.send_with_retry(frame, std::chrono::nanoseconds(left));
  switch (r.status) {
    case socketcan::SendStatus::kSent: ++counters_.frames_out; return;
    case socketcan::SendStatus::kWouldBlock: {
      ++counters_.frames_dropped;
      const double now = monotonic_s();
      if (now - last_drop_log_ >= kErrorLogPeriodS) {
        last_drop_log_ = now;
        log_.warn("{}: transmit queue full ({}) for {} ms: output frame dropped ({} so far)",
                  output_.iface, std::strerror(r.errnum), kSendBudgetNs / 1'000'000,
                  counters_.frames_dropped);
      }
      return;
    }
    case socketcan::SendStatus::kError: {
      ++counters_.send_errors;
      const double now = monotonic_s();
      if (is_link_gone(r.errnum)) {
        mark_down(output_, r.errnum, now);
      } else if (now - output_.last_error_log >= kErrorLogPeriodS) {
        output_.last_error_log = now;
        log_.error("{}: send: {} (frame {:08X}, {} bytes{}); {} send errors so far", output_.iface,
                   std::strerror(r.errnum), frame.id, frame.len,
                   frame.fd && !output_.sock.fd_capable() ? ", CAN FD on a classic interface" : "",
                   counters_.send_errors);
      }
      return;
    }
  }
}

void Live::send_burst(std::span<const can::Frame> frames) noexcept {
  if (!output_.up) {
    counters_.send_errors += frames.size();
    return;
  }
  // One sendmmsg for the output's frames (in a guest, or on a busy core, the system calls are
  // most of the daemon's cost); the frame the kernel refused and those after it go through
  // send(), with its retry budget, its drop and error counts and its link-down handling.
  const socketcan::SendManyResult r = output_.sock.send_many(frames);
  counters_.frames_out += r.sent;
  if (r.sent == frames.size()) return;
  begin_burst();
  for (std::size_t i = r.sent; i < frames.size(); ++i) send(frames[i]);
}

void Live::cluster_stale(std::size_t /*index*/, std::uint16_t id, bool stale) noexcept {
  if (stale) {
    log_.warn("cluster {}: stale (no good sample for {} s): no longer waited for", id,
              config_.can.stale_timeout_s);
  } else {
    log_.info("cluster {}: samples again", id);
  }
}

void Live::rejected(std::uint16_t cluster, can::Reject why) noexcept {
  const double now = monotonic_s();
  double& last = reject_logged_[static_cast<std::size_t>(why)];
  if (last != 0.0 && now - last < config_.daemon.stats_period_s) return;  // summarised in the stats
  last = now;
  log_.warn("cluster {}: rejected frame: {} ({}); further {} rejections are counted in the stats",
            cluster, can::reject_name(why), can::to_string(why), can::reject_name(why));
}

void Live::fdir_event(const Pipeline::ClusterFdirEvent& ev) noexcept {
  // Once per change (the estimator reports transitions, not samples): no rate limit needed.
  try {
    bool warning = false;
    const std::string text = describe_fdir_event(ev.cluster, ev.event, &warning);
    if (warning) {
      log_.warn("{}", text);
    } else {
      log_.info("{}", text);
    }
  } catch (...) {  // (formatting allocates: a failure loses one log line, nothing else)
  }
}

void Live::state_changed(can::DaemonState state) noexcept {
  log_.info("state: {}", state_name(state));
  set_status(std::string(state_name(state)) + ": " + describe_ports());
}

void Live::error_frame(Port& p, const can::Frame& f, double now) {
  ++counters_.error_frames;
  const std::uint32_t cls = f.id;
  std::string what;
  if (cls & CAN_ERR_BUSOFF) {
    ++counters_.bus_off;
    what += " bus-off";
  }
  if (cls & CAN_ERR_CRTL) {
    ++counters_.controller;
    const std::uint8_t d = f.len > 1 ? f.data[1] : 0;
    what += " controller-problem";
    if (d & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW)) what += "(overflow)";
    if (d & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) what += "(error-passive)";
    if (d & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) what += "(warning)";
  }
  if (cls & CAN_ERR_RESTARTED) {
    ++counters_.restarted;
    what += " restarted";
  }
  if (cls & CAN_ERR_TX_TIMEOUT) what += " tx-timeout";
  if (cls & CAN_ERR_PROT) what += " protocol-violation";
  if (cls & CAN_ERR_TRX) what += " transceiver";
  if (cls & CAN_ERR_ACK) what += " no-ack";
  if (cls & CAN_ERR_BUSERROR) what += " bus-error";
  if (cls & (CAN_ERR_BUSOFF | CAN_ERR_RESTARTED)) engine_->abandon_partial_payloads();
  // The first error frame is logged at once, then at most one line per kErrorLogPeriodS: the
  // frames in between are summarised (a bus that goes bus-off 1000 times logs a few lines).
  if (now - p.last_error_frame_log >= kErrorLogPeriodS) {
    p.last_error_frame_log = now;
    log_.warn("{}: error frame:{} (class 0x{:03X}); {} error frames so far ({} bus-off, {} "
              "controller, {} restarts){}",
              p.iface, what, cls, counters_.error_frames, counters_.bus_off, counters_.controller,
              counters_.restarted,
              p.unlogged_errors > 0 ? fmt::format(", {} not logged since the last line", p.unlogged_errors)
                                    : std::string());
    p.unlogged_errors = 0;
  } else {
    ++p.unlogged_errors;
  }
}

void Live::summarise_errors(Port& p, double now) {
  if (p.unlogged_errors == 0 || now - p.last_error_frame_log < kErrorLogPeriodS) return;
  p.last_error_frame_log = now;
  log_.warn("{}: {} more error frame(s) in the last {} s; {} so far ({} bus-off, {} controller, "
            "{} restarts)",
            p.iface, p.unlogged_errors, kErrorLogPeriodS, counters_.error_frames, counters_.bus_off,
            counters_.controller, counters_.restarted);
  p.unlogged_errors = 0;
}

bool Live::read_port(std::size_t index) {
  Port& p = inputs_[index];
  for (int b = 0; b < kMaxBatchesPerWake && p.up; ++b) {
    const socketcan::ReceiveResult r = p.sock.receive(batch_);
    const double now = monotonic_s();
    if (r.errnum != 0) {
      if (is_link_gone(r.errnum)) {
        mark_down(p, r.errnum, now);
        // Down and up again before we looked: reopen at once instead of at the next probe.
        check_links(now);
      } else if (now - p.last_error_log >= kErrorLogPeriodS) {
        p.last_error_log = now;
        log_.error("{}: receive: {}", p.iface, std::strerror(r.errnum));
      }
      return false;
    }
    for (std::size_t i = 0; i < r.count; ++i) {
      const can::Frame& f = batch_[i].frame;
      if (f.error) {
        error_frame(p, f, now);
      } else {
        engine_->on_frame(f, now);
      }
    }
    collect_overflow(p, now, false);
    if (r.count < batch_.size()) return false;
  }
  return p.up;  // the batch limit, not an empty queue, ended this turn
}

void Live::drain_inputs() {
  // At the stop, frames already queued are processed, not dropped unread: every frame sent
  // before SIGTERM is counted (used, rejected or lost). Bounded: a flooded bus cannot keep the
  // daemon from stopping.
  constexpr int kMaxTurns = 256;  // x 16 batches x 64 frames
  for (std::size_t i = 0; i < inputs_.size(); ++i) {
    for (int turn = 0; turn < kMaxTurns && read_port(i); ++turn) {
    }
  }
}

void Live::arm_deadline() {
  const double d = engine_->deadline();
  if (d < 0.0 || d == armed_deadline_) return;
  armed_deadline_ = d;
  itimerspec its{};
  const auto ns = static_cast<std::int64_t>(std::ceil(d * 1e9));
  its.it_value.tv_sec = static_cast<time_t>(ns / 1'000'000'000);
  its.it_value.tv_nsec = static_cast<long>(ns % 1'000'000'000);
  if (its.it_value.tv_sec == 0 && its.it_value.tv_nsec == 0) its.it_value.tv_nsec = 1;
  ::timerfd_settime(deadline_fd_, TFD_TIMER_ABSTIME, &its, nullptr);
}

void Live::log_stats(double now, bool final_line) {
  for (Port& p : inputs_)
    if (p.up) collect_overflow(p, now, true);
  const LiveCounters& c = counters_;
  const LiveCounters& p = stats_prev_;
  const double dt = std::max(now - stats_t_, 1e-9);
  const double est_us = c.estimates > 0 ? static_cast<double>(c.estimation_ns) / 1e3 /
                                              static_cast<double>(c.estimates)
                                        : 0.0;
  log_.info("{}: in {} frames ({:.0f}/s), {} samples, {} ignored, rejected {} [{}], {} missing, "
            "{} late, {} duplicate; error frames {} (bus-off {}, controller {}, restarts {}); "
            "rx overflow {}; sets {} complete / {} deadline / {} superseded; {} estimates "
            "({} warming up, {:.1f} us mean, {:.1f} us max); published {}; out {} frames "
            "({:.0f}/s), {} dropped (ENOBUFS), {} send errors; links down {} / reopened {}",
            final_line ? "final counters" : "stats", c.frames_in,
            static_cast<double>(c.frames_in - p.frames_in) / dt, c.samples, c.ignored,
            c.rejected.total(), rejected_by_kind(c.rejected), c.missing, c.late, c.duplicates,
            c.error_frames, c.bus_off, c.controller, c.restarted, c.rx_overflow,
            c.sets_complete, c.sets_deadline, c.sets_superseded, c.estimates, c.warming_up,
            est_us, static_cast<double>(c.estimation_max_ns) / 1e3, c.published, c.frames_out,
            static_cast<double>(c.frames_out - p.frames_out) / dt, c.frames_dropped,
            c.send_errors, c.link_down, c.reopened);
  stats_prev_ = counters_;
  stats_t_ = now;
}

void Live::stall() {
  log_.warn("test: --test-stall-after {} s reached: the event loop stops here (watchdog pings "
            "stop; SIGTERM/SIGKILL end the process)",
            options_.test_stall_after_s);
  log_.flush();
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  ::signal(SIGTERM, SIG_DFL);
  ::signal(SIGINT, SIG_DFL);
  ::sigprocmask(SIG_UNBLOCK, &set, nullptr);
  for (;;) ::pause();
}

void Live::on_tick_timer() {
  const double now = monotonic_s();
  if (options_.test_stall_after_s >= 0.0 && now - start_ >= options_.test_stall_after_s) stall();
  engine_->on_tick(now);
  for (Port& p : inputs_) summarise_errors(p, now);
  if (now >= next_link_check_) {
    next_link_check_ = now + kLinkCheckS;
    check_links(now);
  }
  if (ping_period_ > 0.0 && now >= next_ping_) {
    notifier_.watchdog();
    next_ping_ = now + ping_period_;
  }
  if (now >= next_stats_) {
    next_stats_ = now + config_.daemon.stats_period_s;
    log_stats(now);
  }
}

double Live::arm_tick() {
  // Often enough for the stale timeout, the health period and the watchdog: a quarter of the
  // shortest (the watchdog ping period halved), at most 0.1 s, at least 1 ms.
  double tick = std::min({0.1, config_.can.stale_timeout_s / 4.0, config_.can.health_period_s / 4.0});
  if (ping_period_ > 0.0) tick = std::min(tick, ping_period_ / 2.0);
  tick = std::max(tick, 0.001);
  itimerspec its{};
  const auto tick_ns = static_cast<long>(tick * 1e9);
  its.it_interval.tv_sec = tick_ns / 1'000'000'000;
  its.it_interval.tv_nsec = tick_ns % 1'000'000'000;
  its.it_value = its.it_interval;
  ::timerfd_settime(tick_fd_, 0, &its, nullptr);
  return tick;
}

void Live::reload() {
  notifier_.reloading();
  log_.info("SIGHUP: reloading {}", options_.config_path);
  const auto fail = [&](const std::string& why) {
    ++counters_.reload_failures;
    log_.error("reload failed: {}; keeping the running configuration", why);
    set_status("reload failed (" + why + "); running with the previous configuration: " +
               describe_ports());
    notifier_.ready();
  };
  Config next;
  try {
    next = load_config(options_.config_path);
  } catch (const ConfigError& e) {
    for (const auto& d : e.diagnostics()) log_.error("{}", d.to_string());
    fail(std::to_string(e.diagnostics().size()) + " configuration error(s) in " +
         options_.config_path);
    return;
  }
  // The calibration files are re-read with the configuration: a bad one keeps the running
  // configuration (and its calibrations) whole, like a bad configuration does.
  if (const auto problems = apply_calibrations(next); !problems.empty()) {
    for (const auto& d : problems) log_.error("{}", d.to_string());
    fail(std::to_string(problems.size()) + " calibration file(s) rejected for " +
         options_.config_path);
    return;
  }
  if (next.filter.mode == FilterMode::kSmoother) {
    log_.error("{}: [filter] mode = \"smoother\" runs with --replay only", options_.config_path);
    fail("[filter] mode = \"smoother\" in " + options_.config_path + " (live: use \"forward\")");
    return;
  }
  for (const auto& w : next.warnings) log_.warn("{}", w.to_string());
  const bool same_ports = next.can.interfaces == config_.can.interfaces &&
                          next.can.output_iface() == config_.can.output_iface();
  std::vector<Port> ports;
  Port out;
  if (!same_ports) {
    for (const std::string& name : next.can.interfaces) {
      Port p;
      p.iface = name;
      std::string why;
      if (!open_port(p, next, &why)) {
        fail(why);
        return;
      }
      ports.push_back(std::move(p));
    }
    out.iface = next.can.output_iface();
    out.input = false;
    std::string why;
    if (!open_port(out, next, &why)) {
      fail(why);
      return;
    }
  }
  // Publish what the old configuration had assembled before the new engine takes over the
  // output encoders' counters.
  engine_->flush(monotonic_s());
  std::unique_ptr<Engine> engine;
  try {
    engine = std::make_unique<Engine>(next, counters_, *this, this, monotonic_s(), engine_.get());
  } catch (const std::exception& e) {
    fail(e.what());
    return;
  }
  if (next.daemon.sched_fifo_priority != config_.daemon.sched_fifo_priority ||
      next.daemon.mlockall != config_.daemon.mlockall ||
      next.daemon.cpu_affinity != config_.daemon.cpu_affinity) {
    log_.warn("reload: [daemon] real-time settings change only at the next start");
  }
  if (!same_ports) {
    const auto drop = [&](Port& p) {
      if (p.sock.is_open()) ::epoll_ctl(epoll_, EPOLL_CTL_DEL, p.sock.fd(), nullptr);
    };
    for (Port& p : inputs_) drop(p);
    drop(output_);
    inputs_ = std::move(ports);
    output_ = std::move(out);
    for (std::size_t i = 0; i < inputs_.size(); ++i) add_to_epoll(inputs_[i], kTagInput0 + i);
    add_to_epoll(output_, kTagOutput);
  }
  engine_ = std::move(engine);
  config_ = std::move(next);
  armed_deadline_ = -1.0;
  ++counters_.reloads;
  // The tick follows the new stale timeout and health period.
  const double tick = arm_tick();
  log_.info("reload: {} with {} cluster(s), method {}, filter {}, {}; tick {} ms",
            options_.config_path, config_.clusters.size(), to_string(config_.method),
            to_string(config_.filter.mode), describe_ports(), tick * 1e3);
  set_status("reloaded: " + describe_ports());
  notifier_.ready();
}

void Live::on_signal() {
  signalfd_siginfo si{};
  while (::read(signal_fd_, &si, sizeof si) == static_cast<ssize_t>(sizeof si)) {
    if (si.ssi_signo == SIGHUP) {
      reload();
    } else {
      log_.info("{}: stopping", si.ssi_signo == SIGTERM ? "SIGTERM" : "SIGINT");
      stop_ = true;
    }
  }
}

int Live::run() {
  start_ = monotonic_s();
  stats_t_ = start_;
  // Signals arrive through the signalfd only.
  sigset_t mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGTERM);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGHUP);
  ::sigprocmask(SIG_BLOCK, &mask, nullptr);
  ::signal(SIGPIPE, SIG_IGN);
  const socketcan::UniqueFd sfd(::signalfd(-1, &mask, SFD_NONBLOCK | SFD_CLOEXEC));
  const socketcan::UniqueFd efd(::epoll_create1(EPOLL_CLOEXEC));
  const socketcan::UniqueFd dfd(::timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC));
  const socketcan::UniqueFd tfd(::timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC));
  if (sfd.get() < 0 || efd.get() < 0 || dfd.get() < 0 || tfd.get() < 0) {
    log_.critical("cannot create the event loop's descriptors: {}", std::strerror(errno));
    return kExitOsErr;
  }
  signal_fd_ = sfd.get();
  epoll_ = efd.get();
  deadline_fd_ = dfd.get();
  tick_fd_ = tfd.get();

  if (const std::string why = apply_realtime(config_.daemon, log_); !why.empty()) {
    log_.error("{}", why);
    return kExitNoPerm;
  }
  // Sockets: every one must open (interface present, CAN, permitted) before READY=1.
  for (const std::string& name : config_.can.interfaces) {
    Port p;
    p.iface = name;
    inputs_.push_back(std::move(p));
  }
  output_.iface = config_.can.output_iface();
  output_.input = false;
  for (Port* p : [&] {
         std::vector<Port*> all;
         for (Port& q : inputs_) all.push_back(&q);
         all.push_back(&output_);
         return all;
       }()) {
    std::string why;
    if (!open_port(*p, config_, &why)) {
      log_.error("cannot open the {} interface: {}", p->input ? "input" : "output", why);
      return kExitUnavailable;
    }
    if (!socketcan::query_link(p->iface).usable()) {
      log_.warn("{}: the interface is down; waiting for it", p->iface);
    }
  }
  if (!output_.sock.fd_capable()) {
    log_.warn("{}: not CAN FD capable (MTU != 72): rate-state and health frames (CAN FD) "
              "cannot be sent there; only the CANaerospace messages will go out",
              output_.iface);
  }
  try {
    engine_ = std::make_unique<Engine>(config_, counters_, *this, this, monotonic_s());
  } catch (const std::exception& e) {
    log_.critical("internal error: {}", e.what());
    return kExitSoftware;
  }

  epoll_event ev{};
  ev.events = EPOLLIN;
  for (const auto& [fd, tag] : {std::pair{signal_fd_, kTagSignal}, std::pair{deadline_fd_, kTagDeadline},
                                std::pair{tick_fd_, kTagTick}}) {
    ev.data.u64 = tag;
    ::epoll_ctl(epoll_, EPOLL_CTL_ADD, fd, &ev);
  }
  for (std::size_t i = 0; i < inputs_.size(); ++i) add_to_epoll(inputs_[i], kTagInput0 + i);
  add_to_epoll(output_, kTagOutput);

  // notify: READY=1 now that every socket is bound; WATCHDOG=1 at half the interval, from
  // the tick handler (a stalled loop stops pinging).
  notifier_ = SdNotifier::from_environment();
  if (notifier_.watchdog_enabled()) {
    ping_period_ = static_cast<double>(notifier_.watchdog_interval().count()) * 1e-6 / 2.0;
    log_.info("systemd watchdog: {} s, pinging every {} s", ping_period_ * 2.0, ping_period_);
  }
  const double tick = arm_tick();
  next_stats_ = monotonic_s() + config_.daemon.stats_period_s;

  log_.info("live: {} cluster(s), method {}, fusion {}, filter {}, {}; deadline {} s, stale {} s, "
            "output every {} estimate(s), tick {} ms",
            config_.clusters.size(), to_string(config_.method), to_string(config_.fusion.method),
            to_string(config_.filter.mode), describe_ports(), config_.can.deadline_s,
            config_.can.stale_timeout_s, config_.can.output_every, tick * 1e3);
  notifier_.ready();
  set_status("starting: " + describe_ports());
  if (ping_period_ > 0.0) {
    notifier_.watchdog();
    next_ping_ = monotonic_s() + ping_period_;
  }

  std::array<epoll_event, 16> events{};
  while (!stop_) {
    const int n = ::epoll_wait(epoll_, events.data(), static_cast<int>(events.size()), -1);
    if (n < 0) {
      if (errno == EINTR) continue;
      log_.critical("epoll_wait: {}", std::strerror(errno));
      return kExitOsErr;
    }
    for (int k = 0; k < n && !stop_; ++k) {
      const std::uint64_t tag = events[static_cast<std::size_t>(k)].data.u64;
      const std::uint32_t what = events[static_cast<std::size_t>(k)].events;
      if (tag == kTagSignal) {
        on_signal();
      } else if (tag == kTagDeadline || tag == kTagTick) {
        std::uint64_t expirations = 0;
        [[maybe_unused]] const ssize_t got =
            ::read(tag == kTagDeadline ? deadline_fd_ : tick_fd_, &expirations, sizeof expirations);
        if (tag == kTagDeadline) {
          armed_deadline_ = -1.0;
          engine_->on_tick(monotonic_s());
        } else {
          on_tick_timer();
        }
      } else if (tag == kTagOutput) {
        if (what & (EPOLLERR | EPOLLHUP)) {
          const int e = output_.sock.take_socket_error();
          if (is_link_gone(e) || e == 0) mark_down(output_, e != 0 ? e : ENETDOWN, monotonic_s());
        }
      } else if (tag >= kTagInput0 && tag - kTagInput0 < inputs_.size()) {
        read_port(static_cast<std::size_t>(tag - kTagInput0));
      }
    }
    arm_deadline();
  }

  const double now = monotonic_s();
  notifier_.stopping();
  set_status("stopping");
  drain_inputs();
  engine_->flush(now);
  const can::DaemonState stopping = can::DaemonState::kStopping;
  engine_->send_health(now, &stopping);
  log_stats(now, true);
  return kExitOk;
}

}  // namespace

int run_live(const Config& config, const LiveOptions& options, spdlog::logger& log) {
  Live live(config, options, log);
  return live.run();
}

}  // namespace gyroless
