// gyrolessd live mode: the event loop (signals, SIGHUP reload, the deadline and tick timers,
// stats, the systemd notifications). The sockets are in live_ports.cpp. See live.hpp and
// docs/daemon.md.
#include "gyroless/daemon/live.hpp"

#include "gyroless/daemon/gyrolessd.hpp"
#include "gyroless/pipeline/calibrations.hpp"
#include "gyroless/socketcan/unique_fd.hpp"
#include "filter_log.hpp"
#include "live_loop.hpp"
#include "realtime.hpp"

#include <signal.h>
#include <sys/epoll.h>
#include <sys/signalfd.h>
#include <sys/timerfd.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <optional>

namespace gyroless {
namespace live {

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


void Live::set_status(const std::string& s) {
  if (s == status_) return;
  status_ = s;
  notifier_.status(s);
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
  log_filter_activity();
}

void Live::log_filter_activity() {
  if (config_.filter.mode != FilterMode::kForward) return;
  const PipelineCounters& pc = engine_->pipeline().counters();
  const FilterActivity a = filter_activity(pc, filter_prev_);
  filter_prev_ = pc;
  gyroless::log_filter_activity(log_, a, false);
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
  log_filter_activity();  // the old pipeline's, since the last stats line
  engine_ = std::move(engine);
  filter_prev_ = PipelineCounters{};  // the new pipeline counts from zero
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

}  // namespace live

int run_live(const Config& config, const LiveOptions& options, spdlog::logger& log) {
  live::Live loop(config, options, log);
  return loop.run();
}

}  // namespace gyroless
