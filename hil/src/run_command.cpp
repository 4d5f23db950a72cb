#include "gyroless/hil/run.hpp"

#include "gyroless/can/candump.hpp"
#include "gyroless/can/ids.hpp"
#include "gyroless/can/sample.hpp"
#include "gyroless/hil/capture.hpp"
#include "gyroless/hil/exit_codes.hpp"
#include "gyroless/hil/output.hpp"
#include "gyroless/hil/process.hpp"
#include "gyroless/hil/replay.hpp"
#include "gyroless/fileio/guard.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/fmt/fmt.h>
#include <toml++/toml.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <cstddef>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include <signal.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#ifdef GYROLESS_HIL_HAVE_SOCKETCAN
#include "gyroless/socketcan/socket.hpp"
#endif

#ifndef GYROLESS_SOURCE_DIR
#define GYROLESS_SOURCE_DIR ""
#endif

namespace gyroless::hil {
namespace {

namespace fs = std::filesystem;

struct RunFailure : std::runtime_error {
  RunFailure(int c, const std::string& m) : std::runtime_error(m), code(c) {}
  int code;
};

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw RunFailure(kExitNoInput, "cannot open " + p.string());
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_text(const fs::path& p, const std::string& text) {
  AtomicFile f(p);
  f.write(text);
  f.commit();
}

/// config.toml for the run: the scenario's, with these keys of `table` set (replaced where the
/// scenario has them, added otherwise; the table is added when it has none).
std::string run_config(const std::string& text, const std::string& table,
                       const std::vector<std::pair<std::string, std::string>>& can_keys) {
  std::istringstream in(text);
  std::string out, line;
  const std::string header = "[" + table + "]";
  bool in_can = false, saw_can = false;
  std::vector<bool> wrote(can_keys.size(), false);
  const auto key_of = [](const std::string& l) { return l.substr(0, l.find_first_of(" =")); };
  const auto finish_can = [&]() {
    if (!in_can) return;
    for (std::size_t i = 0; i < can_keys.size(); ++i)
      if (!wrote[i]) out += can_keys[i].first + " = " + can_keys[i].second + "\n";
    in_can = false;
  };
  while (std::getline(in, line)) {
    if (!line.empty() && line[0] == '[') {
      finish_can();
      if (line.rfind(header, 0) == 0) in_can = saw_can = true;
    } else if (in_can) {
      bool replaced = false;
      for (std::size_t i = 0; i < can_keys.size() && !replaced; ++i) {
        if (key_of(line) != can_keys[i].first) continue;
        out += can_keys[i].first + " = " + can_keys[i].second + "\n";
        wrote[i] = replaced = true;
      }
      if (replaced) continue;
    }
    out += line + "\n";
  }
  finish_can();
  if (!saw_can) {
    out += "\n" + header + "\n";
    for (const auto& [k, v] : can_keys) out += k + " = " + v + "\n";
  }
  return out;
}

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
#endif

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

}  // namespace

CLI::App* add_run_command(CLI::App& app, RunOptions& o) {
  CLI::App* cmd = app.add_subcommand(
      "run",
      "Hardware-in-the-loop run: bring up vcan (re-running itself through hil/vm/with-vcan "
      "when needed), start gyrolessd --config on it, capture its output frames, replay "
      "--sim DIR's samples.log, stop the daemon with SIGTERM, compare with the truth, check "
      "DIR/expect.toml, write the report and plots");
  cmd->footer(R"(
Exit codes: 0 every check held; 1 a check failed (the report's "Scenario checks" says which);
64 usage; 66 an input is missing; 69 no CAN interface / cannot start a program; 70 internal
error; 73 cannot write the outputs; 74 reading the capture or the truth back failed
part-way; 124/125 with-vcan timed out / failed. See docs/hil.md.)");
  cmd->add_option("--sim", o.sim_dir,
                  "simulate's output directory (samples.log, config.toml, truth.csv, expect.toml)")
      ->required();
  cmd->add_option("--out", o.out_dir, "Where the report, plots and run files go")->required();
  cmd->add_option("--iface", o.iface, "CAN interface (written into the run's config)")
      ->default_val("vcan0");
  cmd->add_option("--speed", o.speed, "Replay speed factor (1 = real time)")
      ->check(CLI::PositiveNumber)
      ->default_val(1.0);
  cmd->add_option("--gyrolessd", o.gyrolessd, "The daemon (default: the build tree's, else PATH)");
  cmd->add_option("--with-vcan", o.with_vcan, "hil/vm/with-vcan to re-run through");
  cmd->add_option("--vcan-timeout", o.vcan_timeout_s, "with-vcan --timeout, s")
      ->default_val(600);
  cmd->add_flag("--offline", o.offline,
                "No bus: gyrolessd --replay samples.log --output capture.log (checks the "
                "scenario without SocketCAN; link actions are skipped)");
  cmd->add_flag("--no-vm", o.no_vm, "Never re-run through with-vcan (the interface must exist)");
  cmd->add_flag("--progress", o.progress, "Show replay progress even when stderr is no terminal");
  cmd->add_flag("!--no-plots", o.plots, "No PNG plots");
  cmd->add_option("--node-id", o.node_id, "The daemon's [can] node_id")
      ->check(CLI::Range(1, 255))
      ->default_val(1);
  cmd->add_option("--health-period", o.health_period_s,
                  "[can] health_period_s of the run's config, s")
      ->check(CLI::PositiveNumber)
      ->default_val(0.01);
  cmd->add_option("--deadline", o.deadline_s,
                  "[can] deadline_s of the run's config, s (default: the scenario's). Tests set "
                  "it far above the stalls of the machine (a QEMU guest stalls for tens of ms), "
                  "so that no set misses it by the machine's timing")
      ->check(CLI::Range(1e-6, 10.0))
      ->type_name("S");
  cmd->add_option("--stale-timeout", o.stale_timeout_s,
                  "[can] stale_timeout_s of the run's config, s (default: the scenario's); "
                  "likewise")
      ->check(CLI::PositiveNumber)
      ->type_name("S");
  cmd->add_option("--filter", o.filter,
                  "[filter] mode of the run's config (default: the scenario's). With the filter "
                  "on, the report and plots show the per-sample estimates of the same samples "
                  "(gyrolessd --replay with the filter off) side by side")
      ->check(CLI::IsMember({"off", "forward"}))
      ->type_name("MODE");
  return cmd;
}

int run_run(const RunOptions& o) {
  try {
    const fs::path sim(o.sim_dir), out(o.out_dir);
    // Inside with-vcan the host's /tmp is not the guest's.
    if (!o.offline && !o.no_vm && std::getenv("GYROLESS_VCAN_RUNNER") == nullptr) {
      std::string wv = o.with_vcan.empty() ? std::string(GYROLESS_SOURCE_DIR) + "/hil/vm/with-vcan"
                                           : o.with_vcan;
      std::vector<std::string> argv = {wv, "--timeout", std::to_string(o.vcan_timeout_s), "--"};
      argv.push_back(self_exe_path().empty() ? o.argv.at(0) : self_exe_path());
      for (std::size_t i = 1; i < o.argv.size(); ++i) argv.push_back(o.argv[i]);
      spdlog::info("run: no bus here yet: re-running through {}", wv);
      Child c = Child::spawn(argv);
      return c.wait();
    }
    for (const char* f : {"samples.log", "config.toml", "truth.csv", "expect.toml"})
      if (!fs::exists(sim / f))
        throw RunFailure(kExitNoInput, fmt::format("{}: missing (run gyroless-hil simulate "
                                                   "--out {} first)", (sim / f).string(),
                                                   sim.string()));
    // No output of the run may replace the scenario it runs (--out = --sim, say).
    for (const char* f : {"samples.log", "config.toml", "truth.csv", "expect.toml", "samples.csv"})
      fileio::register_input(sim / f);
    std::error_code ec;
    fs::create_directories(out, ec);
    if (ec) throw RunFailure(kExitCantCreate, "cannot create " + out.string() + ": " + ec.message());
    for (const char* f : {"capture.log", "report.md", "summary.json", "checks.txt", "daemon.log",
                          "replay.json", "per-sample.csv", "per-sample.toml", "per-sample.txt"})
      fs::remove(out / f, ec);
    const Expectation expect = load_expectation((sim / "expect.toml").string());
    const fs::path config = out / "config.toml";
    std::vector<std::pair<std::string, std::string>> keys = {
        {"interface", "\"" + o.iface + "\""}, {"health_period_s", fmt::format("{}", o.health_period_s)}};
    if (o.deadline_s > 0.0) keys.emplace_back("deadline_s", fmt::format("{}", o.deadline_s));
    if (o.stale_timeout_s > 0.0)
      keys.emplace_back("stale_timeout_s", fmt::format("{}", o.stale_timeout_s));
    std::string config_text = run_config(read_text(sim / "config.toml"), "can", keys);
    if (!o.filter.empty())
      config_text = run_config(config_text, "filter", {{"mode", "\"" + o.filter + "\""}});
    write_text(config, config_text);
    // The filter's mode as the daemon will read it (a bad file is its to report).
    std::string filter_mode = "off";
    try {
      filter_mode = toml::parse(config_text)["filter"]["mode"].value_or(std::string("off"));
    } catch (const toml::parse_error&) {
    }
    const std::string gyrolessd =
        o.gyrolessd.empty() ? find_tool("daemon/gyrolessd", "gyrolessd") : o.gyrolessd;
    const fs::path capture_path = out / "capture.log";
    const fs::path daemon_log = out / "daemon.log";
    RunObservation obs;
    ReportExtras extras;
    std::optional<PacingStats> replay_stats;

    if (o.offline) {
      spdlog::info("run: offline: {} --replay {}", gyrolessd, (sim / "samples.log").string());
      const int rc = run_process({gyrolessd, "--config", config.string(), "--replay",
                                  (sim / "samples.log").string(), "--output",
                                  capture_path.string()},
                                 {"/dev/null", "", daemon_log.string()});
      extras.bus.emplace_back("mode", "offline (gyrolessd --replay, no bus)");
      extras.bus.emplace_back("gyrolessd --replay exit status", std::to_string(rc));
      if (rc != 0 && rc != kExitDataErr)
        throw RunFailure(kExitSoftware, fmt::format("gyrolessd --replay exited with {} (see {})",
                                                    rc, daemon_log.string()));
      if (rc == kExitDataErr && fs::exists(capture_path.string() + ".partial"))
        fs::rename(capture_path.string() + ".partial", capture_path, ec);
    } else {
#ifndef GYROLESS_HIL_HAVE_SOCKETCAN
      throw RunFailure(kExitUnavailable,
                       "this gyroless-hil was built without gyroless::socketcan: use --offline");
#else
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

    // Compare the captured output with the truth.
    bool found = false;
    obs.rejected_by_kind = count_rejections(daemon_log.string(), &found);
    obs.have_rejected_by_kind = found;
    obs.samples_missing = count_missing(daemon_log.string());
    {
      std::ifstream cin(capture_path, std::ios::binary);
      const CaptureResult cap = read_capture(cin, capture_path.string(), {o.node_id, {}});
      obs.clusters_fused = cap.clusters_fused;
      obs.flags = cap.flags;
      if (cap.last_health) obs.rejected_total = cap.last_health->frames_rejected;
    }
    CompareOptions co;
    if (filter_mode != "off") {
      // The per-sample estimates of the same samples, for the side by side: the same
      // configuration with the filter off, through gyrolessd --replay.
      const fs::path base_cfg = out / "per-sample.toml";
      const fs::path base_rates = out / "per-sample.csv";
      write_text(base_cfg, run_config(config_text, "filter", {{"mode", "\"off\""}}));
      spdlog::info("run: the per-sample baseline: {} --replay {} with [filter] mode = \"off\"",
                   gyrolessd, (sim / "samples.log").string());
      const int rc = run_process({gyrolessd, "--config", base_cfg.string(), "--replay",
                                  (sim / "samples.log").string(), "--output", base_rates.string()},
                                 {"/dev/null", "", (out / "per-sample.txt").string()});
      if (rc == kExitDataErr && fs::exists(base_rates.string() + ".partial"))
        fs::rename(base_rates.string() + ".partial", base_rates, ec);
      if ((rc != 0 && rc != kExitDataErr) || !fs::exists(base_rates))
        throw RunFailure(kExitSoftware,
                         fmt::format("the per-sample baseline: gyrolessd --replay exited with {} "
                                     "(see {})",
                                     rc, (out / "per-sample.txt").string()));
      co.baseline_path = base_rates.string();
      co.label = filter_mode + " filter";
      co.baseline_label = "per-sample";
      extras.bus.emplace_back("[filter] mode", filter_mode + " (the baseline: per-sample, " +
                                                   "gyrolessd --replay with the filter off)");
    }
    co.truth_path = (sim / "truth.csv").string();
    co.rates_path = capture_path.string();
    co.report_path = (out / "report.md").string();
    co.json_path = (out / "summary.json").string();
    co.node_id = o.node_id;
    if (o.plots) co.plots_dir = (out / "plots").string();
    {
      std::ifstream truth(co.truth_path), rates(co.rates_path, std::ios::binary);
      const CaptureResult cap = read_capture(rates, co.rates_path, {o.node_id, {}});
      std::istringstream rs(cap.rates_csv);
      compare_streams(truth, co.truth_path, rs, co.rates_path, {}, {},
                      [&](double t, std::span<const double> e, std::span<const double> tr,
                          bool usable) {
                        MatchedRow m;
                        m.t = t;
                        for (std::size_t i = 0; i < kAxes; ++i) {
                          m.estimate[i] = usable ? e[i] : std::nan("");
                          m.truth[i] = tr[i];
                        }
                        obs.rows.push_back(m);
                      });
      // clusters_fused and flags are per rate-state row; keep only rows inside the truth's span.
      if (obs.clusters_fused.size() != obs.rows.size()) {
        std::vector<int> kept;
        std::vector<std::uint32_t> kept_flags;
        std::size_t j = 0;
        std::istringstream again(cap.rates_csv);
        std::string line;
        std::getline(again, line);
        std::size_t i = 0;
        while (std::getline(again, line) && j < obs.rows.size()) {
          const double t = std::strtod(line.c_str(), nullptr);
          if (std::abs(t - obs.rows[j].t) < 1e-9) {
            kept.push_back(i < obs.clusters_fused.size() ? obs.clusters_fused[i] : 0);
            kept_flags.push_back(i < obs.flags.size() ? obs.flags[i] : 0u);
            ++j;
          }
          ++i;
        }
        obs.clusters_fused = kept;
        obs.flags = kept_flags;
      }
    }
    const std::vector<CheckResult> checks = check_expectation(expect, obs);
    bool all = true;
    std::string table = "| check | seen | result |\n| --- | --- | --- |\n";
    std::string text;
    for (const CheckResult& c : checks) {
      all = all && c.passed;
      table += fmt::format("| {} | {} | {} |\n", c.what, c.detail,
                           c.skipped ? "skipped" : (c.passed ? "pass" : "**FAIL**"));
      text += fmt::format("{} {}: {}\n", c.skipped ? "SKIP" : (c.passed ? "ok  " : "FAIL"), c.what,
                          c.detail);
    }
    extras.notes.push_back(fmt::format("## Scenario checks (`{}`, fault `{}`)\n\n{}\n{}",
                                       (sim / "expect.toml").string(), to_string(expect.fault.kind),
                                       table, all ? "**All checks held.**"
                                                  : "**Some checks failed.**"));
    for (const std::string& n : expect.notes) extras.notes.push_back("Note: " + n);
    co.extras = extras;
    std::FILE* null = std::fopen("/dev/null", "w");
    const int crc = run_compare(co, null ? null : stdout);
    if (null) std::fclose(null);
    write_text(out / "checks.txt", text);
    std::fputs(text.c_str(), stdout);
    if (replay_stats) std::printf("%s\n", format_replay_summary(*replay_stats, o.speed).c_str());
    std::printf("run: %s; report %s, plots %s\n", all ? "all checks held" : "CHECKS FAILED",
                (out / "report.md").c_str(), o.plots ? (out / "plots").c_str() : "(none)");
    if (crc == kExitCantCreate || crc == kExitIo) return crc;
    return all ? kExitOk : kExitAcceptance;
  } catch (const RunFailure& e) {
    spdlog::error("run: {}", e.what());
    return e.code;
  } catch (const OutputError& e) {
    spdlog::error("run: {}", e.what());
    return kExitCantCreate;
  } catch (const std::exception& e) {
    spdlog::error("run: {}", e.what());
    return kExitSoftware;
  }
}

}  // namespace gyroless::hil
