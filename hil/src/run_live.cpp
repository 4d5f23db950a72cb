// `gyroless-hil run` over a CAN bus (docs/hil.md, "gyroless-hil run"): the daemon on the bus,
// the replay with the scenario's link actions, the capture of the daemon's output frames and
// the latency from a sample sent to its rate state received.
#include "run_internal.hpp"

#include "gyroless/can/candump.hpp"
#include "gyroless/can/ids.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/can/sample.hpp"
#include "gyroless/hil/exit_codes.hpp"
#include "gyroless/hil/process.hpp"
#include "gyroless/hil/replay.hpp"

#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <cstddef>
#include <fstream>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

#include <signal.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#ifdef GYROLESS_HIL_HAVE_SOCKETCAN
#include "gyroless/socketcan/socket.hpp"
#endif

namespace gyroless::hil::run_detail {
namespace {

namespace fs = std::filesystem;

#ifdef GYROLESS_HIL_HAVE_SOCKETCAN
/// Receives the daemon's output frames on a thread and keeps them with the kernel's receive
/// time (CLOCK_REALTIME).
class Capture {
 public:
  Capture(const std::string& iface, std::uint8_t node, const can::CanasIds& canas) {
    socketcan::Options o;
    std::vector<socketcan::Filter> f = {
        socketcan::Filter::exact(can::rate_state_id(node), true),
        socketcan::Filter::exact(can::roll_state_id(node), true),
        socketcan::Filter::exact(can::health_id(node), true)};
    for (std::uint16_t id : canas.in_order())
      if (id != 0) f.push_back(socketcan::Filter::exact(id, false));
    // The roll angle and the roll state too (the daemon sends them with the filter on): every
    // frame the daemon counts as sent must reach the capture, or the wait for them below runs
    // to its bound.
    if (canas.roll_angle != 0) f.push_back(socketcan::Filter::exact(canas.roll_angle, false));
    o.filters = f;
    o.receive_buffer_bytes = 8 << 20;
    o.batch_capacity = 256;
    auto opened = socketcan::Socket::open(iface, o);
    if (!opened) throw RunFailure(kExitUnavailable, "capture: " + opened.error.message());
    sock_ = std::move(*opened.socket);
    frames_.reserve(1 << 16);
    thread_ = std::thread([this] { loop(); });
  }
  ~Capture() { stop(); }
  Capture(const Capture&) = delete;
  Capture& operator=(const Capture&) = delete;

  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  /// Newest rate-state sensor timestamp seen (us, low 32 bits) and when anything last arrived.
  std::uint64_t frames() const noexcept { return count_.load(); }
  std::uint32_t last_rate_state_us() const noexcept { return last_ts_.load(); }
  std::uint32_t overflow() const noexcept { return sock_.overflow_count(); }

  std::string candump_log(const std::string& iface) {
    std::lock_guard<std::mutex> lock(mutex_);
    std::string out;
    out.reserve(frames_.size() * 160);
    for (const auto& f : frames_) {
      can::LogRecord r;
      r.timestamp_us = static_cast<std::uint64_t>(f.timestamp_ns / 1000);
      r.set_interface(iface);
      r.frame = f.frame;
      append_record(out, r);
    }
    return out;
  }
  /// Receive times of rate-state frames by their sensor timestamp (us, low 32 bits).
  std::vector<std::pair<std::uint32_t, std::int64_t>> rate_state_times() {
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<std::pair<std::uint32_t, std::int64_t>> out;
    for (const auto& f : frames_) {
      if (can::classify(f.frame).type != can::FrameType::kRateState) continue;
      can::RateState s;
      if (can::decode_rate_state(f.frame, s) == can::Reject::kNone)
        out.emplace_back(s.timestamp_us, f.timestamp_ns);
    }
    return out;
  }

 private:
  void loop() {
    std::array<socketcan::ReceivedFrame, 256> batch;
    while (!stop_) {
      const socketcan::ReceiveResult r = sock_.receive(batch);
      if (r.count == 0) {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
        continue;
      }
      std::lock_guard<std::mutex> lock(mutex_);
      for (std::size_t i = 0; i < r.count; ++i) {
        frames_.push_back(batch[i]);
        if (can::classify(batch[i].frame).type == can::FrameType::kRateState) {
          can::RateState s;
          if (can::decode_rate_state(batch[i].frame, s) == can::Reject::kNone)
            last_ts_ = s.timestamp_us;
        }
      }
      count_ += r.count;
    }
  }

  socketcan::Socket sock_;
  std::thread thread_;
  std::mutex mutex_;
  std::vector<socketcan::ReceivedFrame> frames_;
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> count_{0};
  std::atomic<std::uint32_t> last_ts_{0};
};

/// A datagram socket in the abstract namespace for $NOTIFY_SOCKET: READY=1 from the daemon.
class NotifySocket {
 public:
  NotifySocket() {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (fd_ < 0) return;
    name_ = fmt::format("@gyroless-hil-run-{}", ::getpid());
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::memcpy(a.sun_path + 1, name_.data() + 1, name_.size() - 1);
    const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + name_.size());
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&a), len) != 0) {
      ::close(fd_);
      fd_ = -1;
    }
  }
  ~NotifySocket() {
    if (fd_ >= 0) ::close(fd_);
  }
  NotifySocket(const NotifySocket&) = delete;
  NotifySocket& operator=(const NotifySocket&) = delete;
  const std::string& name() const noexcept { return name_; }
  bool ok() const noexcept { return fd_ >= 0; }
  bool ready() {
    char buf[4096];
    for (;;) {
      const ssize_t n = ::recv(fd_, buf, sizeof buf - 1, 0);
      if (n <= 0) return ready_;
      buf[n] = 0;
      if (std::strstr(buf, "READY=1")) ready_ = true;
    }
  }

 private:
  int fd_{-1};
  std::string name_;
  bool ready_{false};
};

/// Receivers registered on the interface (/proc/net/can/rcvlist_all), or -1 if unknown.
int receivers_on(const std::string& iface) {
  std::ifstream in("/proc/net/can/rcvlist_all");
  if (!in) return -1;
  std::string line;
  int n = 0;
  while (std::getline(in, line))
    if (line.find(iface) != std::string::npos && line.find("rcvlist") == std::string::npos) ++n;
  return n;
}

/// Takes the interface down or up (SIOCSIFFLAGS, needs CAP_NET_ADMIN: root in the guest).
/// In-process, so the replay's pacing is not held up by starting `ip` (~0.5 s in the guest).
/// Returns "" or what failed.
std::string set_link(const std::string& iface, bool up) {
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return std::string("socket: ") + std::strerror(errno);
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, iface.c_str(), IFNAMSIZ - 1);
  std::string err;
  if (::ioctl(fd, SIOCGIFFLAGS, &ifr) != 0) {
    err = std::string("SIOCGIFFLAGS: ") + std::strerror(errno);
  } else {
    if (up)
      ifr.ifr_flags = static_cast<short>(ifr.ifr_flags | IFF_UP);
    else
      ifr.ifr_flags = static_cast<short>(ifr.ifr_flags & ~IFF_UP);
    if (::ioctl(fd, SIOCSIFFLAGS, &ifr) != 0)
      err = std::string("SIOCSIFFLAGS: ") + std::strerror(errno);
  }
  ::close(fd);
  return err;
}

std::string us(double ns) { return fmt::format("{:.1f} µs", ns * 1e-3); }
#endif  // GYROLESS_HIL_HAVE_SOCKETCAN

}  // namespace

void run_live(const RunOptions& o, const LiveRunFiles& files, const Expectation& expect,
              RunObservation& obs, ReportExtras& extras, std::optional<PacingStats>& replay_stats) {
#ifndef GYROLESS_HIL_HAVE_SOCKETCAN
  (void)o;
  (void)files;
  (void)expect;
  (void)obs;
  (void)extras;
  (void)replay_stats;
  throw RunFailure(kExitUnavailable,
                   "this gyroless-hil was built without gyroless::socketcan: use --offline");
#else
  const fs::path& sim = files.sim;
  const fs::path& out = files.out;
  const fs::path& config = files.config;
  const fs::path& capture_path = files.capture_path;
  const fs::path& daemon_log = files.daemon_log;
  const std::string& gyrolessd = files.gyrolessd;
  obs.live = true;
  const socketcan::LinkState link = socketcan::query_link(o.iface);
  if (!link.usable())
    throw RunFailure(kExitUnavailable,
                     fmt::format("{}: not a usable CAN interface (exists {}, up {}, CAN {}); "
                                 "run inside hil/vm/with-vcan or create it (docs/vcan.md)",
                                 o.iface, link.exists, link.up, link.is_can));
  const bool qemu = std::getenv("GYROLESS_VCAN_RUNNER") &&
                    std::string(std::getenv("GYROLESS_VCAN_RUNNER")) == "qemu";
  const double slow = qemu ? 20.0 : 1.0;  // docs/vcan.md: the guest is 14-30x slower
  Capture capture(o.iface, o.node_id, can::CanasIds{});
  NotifySocket notify;
  if (notify.ok()) ::setenv("NOTIFY_SOCKET", notify.name().c_str(), 1);
  const int before = receivers_on(o.iface);
  spdlog::info("run: starting {} --config {} on {}", gyrolessd, config.string(), o.iface);
  Child daemon = Child::spawn({gyrolessd, "--config", config.string()},
                              {"/dev/null", "", daemon_log.string()});
  ::unsetenv("NOTIFY_SOCKET");
  // Ready: READY=1, or one more receiver on the interface; bounded.
  const auto t0 = std::chrono::steady_clock::now();
  const double ready_bound = 10.0 * slow;
  bool ready = false;
  while (!ready) {
    if (!daemon.running())
      throw RunFailure(kExitSoftware, fmt::format("gyrolessd exited with {} before it was "
                                                  "ready; see {}", daemon.status(),
                                                  daemon_log.string()));
    ready = (notify.ok() && notify.ready()) ||
            (before >= 0 && receivers_on(o.iface) > before);
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() >
        ready_bound) {
      spdlog::warn("run: gyrolessd gave no READY=1 and no receiver within {:.0f} s; going on",
                   ready_bound);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(50 * slow)));
  // Replay, with the scenario's link actions.
  std::vector<PacedAction> actions;
  for (const auto& a : expect.actions) {
    const bool up = a.what != "link-down";
    actions.push_back({static_cast<std::uint64_t>(std::llround(a.at_s * 1e6)),
                       [iface = o.iface, up]() {
                         const std::string err = set_link(iface, up);
                         if (!err.empty())
                           spdlog::error("run: cannot take {} {}: {}", iface,
                                         up ? "up" : "down", err);
                       },
                       a.what});
  }
  // The log's first stamp is the flight's t = 0: shift actions by it.
  {
    const LoadedLog probe = load_log((sim / "samples.log").string());
    const std::uint64_t ts0 = probe.frames.empty() ? 0 : probe.frames.front().timestamp_us;
    for (auto& a : actions) a.timestamp_us += ts0;
  }
  ReplayOptions ro;
  ro.log_path = (sim / "samples.log").string();
  ro.iface = o.iface;
  ro.speed = o.speed;
  ro.json_path = (out / "replay.json").string();
  ro.sent_log_path = (out / "sent.log").string();
  ro.progress = o.progress;
  const ReplayOutcome rep = replay_log(ro, std::move(actions));
  if (rep.exit_code != kExitOk && rep.exit_code != kExitDataErr)
    throw RunFailure(rep.exit_code, "replay failed");
  replay_stats = rep.stats;
  // Wait for the last outputs: the newest rate state reaches the last sample, or quiet.
  const LoadedLog sent = load_log((sim / "samples.log").string());
  const auto last_us = static_cast<std::uint32_t>(
      (sent.frames.empty() ? 0 : sent.frames.back().timestamp_us) & 0xFFFFFFFFu);
  const auto w0 = std::chrono::steady_clock::now();
  std::uint64_t seen = capture.frames();
  auto quiet_since = w0;
  for (;;) {
    if (capture.last_rate_state_us() >= last_us) break;
    const auto now = std::chrono::steady_clock::now();
    if (capture.frames() != seen) {
      seen = capture.frames();
      quiet_since = now;
    }
    if (std::chrono::duration<double>(now - quiet_since).count() > 0.5 * slow) break;
    if (std::chrono::duration<double>(now - w0).count() > 5.0 * slow) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(20 * slow)));
  daemon.signal(SIGTERM);
  int drc = daemon.wait(10.0 * slow);
  if (drc < 0) {
    spdlog::error("run: gyrolessd did not stop within {:.0f} s of SIGTERM: killed", 10.0 * slow);
    daemon.signal(SIGKILL);
    drc = daemon.wait();
  }
  obs.daemon_exit = drc;
  // Every frame the daemon sent is in the capture's queue by now (vcan delivers at send
  // time); wait until the capture thread has taken them all: as many as the daemon's final
  // counters say it sent ("out N frames"), bounded, not for a guess at the machine's pace.
  if (const auto out_frames = count_frames_out(daemon_log.string())) {
    const auto c0 = std::chrono::steady_clock::now();
    while (capture.frames() < *out_frames &&
           std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count() <
               10.0 * slow) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(20 * slow)));
  capture.stop();
  obs.capture_overflow = capture.overflow();
  write_text(capture_path, capture.candump_log(o.iface));
  extras.bus.emplace_back("mode", fmt::format("live on {} ({})", o.iface,
                                              qemu ? "QEMU guest" : "native"));
  if (qemu)
    extras.notes.push_back("This run was in the QEMU guest of hil/vm/with-vcan (TCG, "
                           "14-30x slower than the host, docs/vcan.md): lateness and "
                           "latency figures measure the emulator, not the daemon.");
  extras.bus.emplace_back("frames in: sample frames in the log", std::to_string(sent.frames.size()));
  extras.bus.emplace_back("frames sent / dropped (ENOBUFS) / send errors",
                          fmt::format("{} / {} / {}", rep.stats.sent, rep.stats.dropped,
                                      rep.stats.errors));
  extras.bus.emplace_back("frames out: output frames captured", std::to_string(capture.frames()));
  extras.bus.emplace_back("capture socket overflow", std::to_string(obs.capture_overflow));
  extras.bus.emplace_back("gyrolessd exit status after SIGTERM", std::to_string(drc));
  extras.latency.emplace_back("replay lateness max / p99 / mean",
                              fmt::format("{} / {} / {}",
                                          us(static_cast<double>(rep.stats.lateness.max_ns())),
                                          us(static_cast<double>(rep.stats.lateness.quantile_ns(0.99))),
                                          us(rep.stats.lateness.mean_ns())));
  // Latency: the last sample frame of an instant sent -> its rate-state frame received.
  {
    std::map<std::uint32_t, std::int64_t> sent_by_ts;
    std::ifstream sl(out / "sent.log");
    can::CandumpReader rd(sl, "sent.log");
    can::LogRecord rec;
    std::string err;
    for (;;) {
      const auto st = rd.next(rec, err);
      if (st == can::CandumpReader::Status::kEnd ||
          st == can::CandumpReader::Status::kReadError)
        break;
      if (st != can::CandumpReader::Status::kRecord) continue;
      const can::IdInfo info = can::classify(rec.frame);
      if (info.type != can::FrameType::kSample) continue;
      can::SamplePayload p;
      if (can::decode_sample_payload(info.source, rec.frame.payload(), p) != can::Reject::kNone)
        continue;
      auto& v = sent_by_ts[p.timestamp_us];
      v = std::max(v, static_cast<std::int64_t>(rec.timestamp_us) * 1000);
    }
    LatenessStats lat;
    for (const auto& [ts, rx] : capture.rate_state_times()) {
      const auto it = sent_by_ts.find(ts);
      if (it != sent_by_ts.end()) lat.add(rx - it->second);
    }
    if (lat.count() > 0)
      extras.latency.emplace_back(
          "sample sent -> rate state received: p50 / p99 / max",
          fmt::format("{} / {} / {} over {} estimates",
                      us(static_cast<double>(lat.quantile_ns(0.5))),
                      us(static_cast<double>(lat.quantile_ns(0.99))),
                      us(static_cast<double>(lat.max_ns())), lat.count()));
  }
#endif
}

}  // namespace gyroless::hil::run_detail
