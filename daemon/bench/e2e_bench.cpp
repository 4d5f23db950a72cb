// gyrolessd_e2e_bench: end-to-end benchmark of the live daemon on a real (v)CAN interface
// (docs/daemon.md, "Benchmark"). Run it through hil/vm/with-vcan:
//
//   hil/vm/with-vcan -- build/daemon/gyrolessd_e2e_bench --daemon build/daemon/gyrolessd
//       [--iface vcan0] [--clusters 7] [--method gls] [--filter off] [--rates 1000,3500,7000] [--seconds 3]
//
// It writes a configuration with N clusters, starts gyrolessd on it, then for each input rate
// (CAN FD sample frames per second, all clusters together) sends exact sample frames of a
// rigid body in constant rotation, paced by clock_nanosleep, and reads the daemon's
// rate-state frames back on its own socket. Per rate it reports:
//   sets sent / outputs received (zero drops = every sample set gave its rate-state frame)
//   the daemon's CPU time per input frame and its share of one core (/proc/PID/stat)
//   latency from sending the last frame of a set to receiving its rate-state frame (kernel
//   receive timestamp), p50 and p99
// Exit 0 when it ran (whatever the figures), 1 when the daemon died, 2 on bad usage.
#include "gyroless/can/ids.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/can/sample.hpp"
#include "gyroless/config/config.hpp"
#include "gyroless/core/cluster.hpp"
#include "gyroless/socketcan/socket.hpp"

#include <CLI/CLI.hpp>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <iterator>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <string>
#include <variant>
#include <vector>

namespace {

using namespace gyroless;

struct Args {
  std::string daemon, iface = "vcan0", method = "gls", filter = "off", work = ".";
  int clusters = 7;
  std::vector<int> rates{1000, 3500, 7000};
  double seconds = 3.0;
};

/// Finite values of type T above zero (CLI11's PositiveNumber would print its upper bound,
/// 1.8e308, in full in its message, and let inf through).
template <typename T>
CLI::Validator positive(const char* what) {
  return CLI::Validator(
      [what](std::string& v) {
        T x{};
        const bool ok = CLI::detail::lexical_cast(v, x) && x > T{0} &&
                        std::isfinite(static_cast<double>(x));
        return ok ? std::string{} : "value " + v + " is not a positive " + what;
      },
      "POSITIVE");
}

/// The command line as Args or, when there is nothing to run, the exit status: 0 after
/// --help, 2 after a usage error (CLI11's message printed to stderr).
std::variant<Args, int> parse(int argc, char** argv) {
  Args a;
  CLI::App app{"gyrolessd_e2e_bench: end-to-end benchmark of gyrolessd on a real (v)CAN "
               "interface (docs/daemon.md, \"Benchmark\"). Writes a configuration with N "
               "clusters, starts the daemon on it, sends sample frames of a rigid body in "
               "constant rotation at each input rate and reports sets sent / outputs received, "
               "the daemon's CPU time per frame and latency p50 / p99.",
               "gyrolessd_e2e_bench"};
  app.footer("Exit status: 0 when it ran (whatever the figures), 1 when the daemon died, 2 on "
             "bad usage or when the interface cannot be opened.");
  app.add_option("--daemon", a.daemon, "The gyrolessd binary to start")
      ->required()
      ->check(CLI::ExistingFile)
      ->type_name("GYROLESSD");
  app.add_option("--iface", a.iface,
                 "CAN interface the samples are sent on and the rate-state frames read from")
      ->capture_default_str()
      ->type_name("IF");
  app.add_option("--clusters", a.clusters,
                 "Clusters in the generated configuration (sample frames per set)")
      ->check(CLI::Range(1, 64))
      ->capture_default_str()
      ->type_name("N");
  app.add_option("--method", a.method, "Estimator method of the generated configuration")
      ->check(CLI::IsMember({"fixed-only", "merhav", "closed-form", "ml", "gls"}))
      ->capture_default_str()
      ->type_name("M");
  app.add_option("--filter", a.filter,
                 "[filter] mode of the generated configuration (live: off or forward)")
      ->check(CLI::IsMember({"off", "forward"}))
      ->capture_default_str()
      ->type_name("MODE");
  app.add_option("--rates", a.rates,
                 "Input rates to run one after the other, in sample frames per second over "
                 "all clusters together, comma-separated positive integers")
      ->delimiter(',')
      ->check(positive<int>("integer"))
      ->capture_default_str()
      ->type_name("R1,R2,...");
  app.add_option("--seconds", a.seconds, "Sending time per rate, in seconds (> 0)")
      ->check(positive<double>("number"))
      ->capture_default_str()
      ->type_name("S");
  app.add_option("--work", a.work,
                 "Existing directory for the generated e2e_bench.toml and the daemon's log "
                 "e2e_bench_daemon.txt")
      ->check(CLI::ExistingDirectory)
      ->capture_default_str()
      ->type_name("DIR");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;  // prints the help or the error
  }
  return a;
}

std::int64_t now_ns(clockid_t c) {
  timespec ts{};
  ::clock_gettime(c, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

std::string config_text(const Args& a) {
  std::string t = "[estimator]\nmethod = \"" + a.method +
                  "\"\nfusion = \"information\"\n[sensor]\nnoise_mps2 = 0.49033\n"
                  "scale_sigma = 0.03\ncross_axis_sigma = 0.01\n[can]\ninterface = \"" +
                  a.iface +
                  "\"\nstale_timeout_s = 1.0\ndeadline_s = 0.05\nadc_bits = 16\n"
                  "sensitivity_v_per_g = 0.0125\nhealth_period_s = 1.0\n[daemon]\n"
                  "stats_period_s = 1000\n[filter]\nmode = \"" + a.filter + "\"\n";
  for (int c = 0; c < a.clusters; ++c) {
    const double ang = 2.0 * kPi * c / a.clusters;
    char buf[512];
    std::snprintf(buf, sizeof buf,
                  "[[cluster]]\nid = %d\nposition_m = [%.3f, %.3f, 0.1]\n"
                  "orientation_deg = [0.0, 0.0, %.1f]\nspacing_m = 0.0508\n"
                  "amplitude_m = 0.00254\nfrequency_hz = 1000.0\n",
                  c + 1, 0.5 * std::cos(ang), 0.5 * std::sin(ang), 360.0 * c / a.clusters);
    t += buf;
  }
  return t;
}

/// The sample frame of cluster c at time t: a rigid body at constant w, no alpha, 1 g.
can::Frame frame_of(const ClusterConfig& c, std::uint16_t counter, double t) {
  const Vec3 w(1.0, -0.5, 2.0);
  const Vec3 f_ref(0.0, 0.0, -9.80665);
  const Mat3 rt = c.mount.body_from_cluster.transpose();
  const Vec3& p = c.mount.position_m;
  const Vec3 f0 = f_ref + w.cross(w.cross(p));
  const Vec3 phase = c.geometry.phase_at(t);
  const Channels y = specific_force(sensor_kinematics(c.geometry, phase), rt * f0, rt * w,
                                    Vec3::Zero());
  can::SamplePayload s;
  s.counter = counter;
  s.timestamp_us = static_cast<std::uint32_t>(std::llround(t * 1e6) & 0xFFFFFFFF);
  for (int j = 0; j < 3; ++j) s.phase[static_cast<std::size_t>(j)] = can::phase_to_fraction(phase[j]);
  for (std::size_t ch = 0; ch < can::kSampleChannels; ++ch) {
    s.counts[ch] = static_cast<std::int16_t>(
        std::lround(y[static_cast<Eigen::Index>(ch)] / c.scale.lsb_mps2[ch]));
  }
  return can::make_sample_frame(c.id, s);
}

/// utime + stime of a process, in seconds.
double cpu_seconds(pid_t pid) {
  const std::string path = "/proc/" + std::to_string(pid) + "/stat";
  std::FILE* f = std::fopen(path.c_str(), "r");
  if (f == nullptr) return -1.0;
  char buf[1024];
  const std::size_t n = std::fread(buf, 1, sizeof buf - 1, f);
  std::fclose(f);
  buf[n] = '\0';
  const char* close = std::strrchr(buf, ')');
  if (close == nullptr) return -1.0;
  // After ") ": state ppid pgrp session tty tpgid flags minflt cminflt majflt cmajflt utime stime
  unsigned long utime = 0, stime = 0;
  if (std::sscanf(close + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %lu %lu", &utime,
                  &stime) != 2) {
    return -1.0;
  }
  return static_cast<double>(utime + stime) / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::min<double>(q * static_cast<double>(v.size()),
                                                           static_cast<double>(v.size() - 1)));
  return v[i];
}

int run(const Args& a) {
  const std::string cfg_path = a.work + "/e2e_bench.toml";
  const std::string log_path = a.work + "/e2e_bench_daemon.txt";
  std::ofstream(cfg_path) << config_text(a);
  const Config cfg = load_config(cfg_path);

  socketcan::Options to;
  to.filters = std::vector<socketcan::Filter>{};
  to.send_buffer_bytes = 1 << 20;
  auto tx_open = socketcan::Socket::open(a.iface, to);
  socketcan::Options ro;
  ro.filters = std::vector<socketcan::Filter>{socketcan::Filter::exact(can::rate_state_id(1), true)};
  ro.receive_buffer_bytes = 8 << 20;
  auto rx_open = socketcan::Socket::open(a.iface, ro);
  if (!tx_open || !rx_open) {
    std::fprintf(stderr, "e2e_bench: %s\n",
                 (!tx_open ? tx_open.error : rx_open.error).message().c_str());
    return 2;
  }
  socketcan::Socket tx = std::move(*tx_open.socket);
  socketcan::Socket rx = std::move(*rx_open.socket);

  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
    }
    ::execl(a.daemon.c_str(), a.daemon.c_str(), "--config", cfg_path.c_str(), "--log-level",
            "warn", static_cast<char*>(nullptr));
    std::_Exit(127);
  }
  ::usleep(1500 * 1000);  // start-up (QEMU is slow)
  int status = 0;
  if (::waitpid(pid, &status, WNOHANG) == pid) {
    std::fprintf(stderr, "e2e_bench: gyrolessd exited at start; see %s\n", log_path.c_str());
    return 1;
  }

  std::printf("gyrolessd e2e on %s: %d clusters, method %s, filter %s, %.1f s per rate\n",
              a.iface.c_str(), a.clusters, a.method.c_str(), a.filter.c_str(), a.seconds);
  std::printf("%10s %10s %10s %8s %10s %12s %12s %12s\n", "frames/s", "sets", "outputs", "lost",
              "core %", "CPU us/frm", "lat p50 us", "lat p99 us");
  double t_sample = 1.0;  // sensor time, continuous over the rates
  std::uint32_t counter = 0;
  std::array<socketcan::ReceivedFrame, 64> batch{};
  for (const int rate : a.rates) {
    const double set_rate = static_cast<double>(rate) / a.clusters;
    const auto sets = static_cast<std::size_t>(set_rate * a.seconds);
    const auto period_ns = static_cast<std::int64_t>(1e9 / set_rate);
    std::map<std::uint32_t, std::int64_t> sent_at;  // sample timestamp (µs) -> send time (ns)
    std::vector<double> latency_us;
    std::size_t outputs = 0, send_fail = 0;
    const auto drain = [&] {
      for (;;) {
        const auto r = rx.receive(batch);
        if (r.count == 0) return;
        for (std::size_t i = 0; i < r.count; ++i) {
          can::RateState s;
          if (can::decode_rate_state(batch[i].frame, s) != can::Reject::kNone) continue;
          const auto it = sent_at.find(s.timestamp_us);
          if (it == sent_at.end()) continue;
          ++outputs;
          latency_us.push_back(static_cast<double>(batch[i].timestamp_ns - it->second) * 1e-3);
          sent_at.erase(it);
        }
      }
    };
    const double cpu0 = cpu_seconds(pid);
    const std::int64_t wall0 = now_ns(CLOCK_MONOTONIC);
    std::int64_t next = wall0;
    for (std::size_t k = 0; k < sets; ++k) {
      next += period_ns;
      timespec ts{static_cast<time_t>(next / 1'000'000'000), static_cast<long>(next % 1'000'000'000)};
      ::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
      t_sample += 1.0 / set_rate;
      const auto ctr = static_cast<std::uint16_t>(counter++);
      for (int c = 0; c < a.clusters; ++c) {
        const can::Frame f = frame_of(cfg.clusters[static_cast<std::size_t>(c)], ctr, t_sample);
        if (c == a.clusters - 1) {
          const auto us = static_cast<std::uint32_t>(std::llround(t_sample * 1e6) & 0xFFFFFFFF);
          sent_at[us] = now_ns(CLOCK_REALTIME);
        }
        if (!tx.send_with_retry(f, std::chrono::milliseconds(5)).ok()) ++send_fail;
      }
      if ((k & 15) == 0) drain();
    }
    ::usleep(300 * 1000);
    drain();
    const double wall = static_cast<double>(now_ns(CLOCK_MONOTONIC) - wall0) * 1e-9;
    const double cpu = cpu_seconds(pid) - cpu0;
    const double frames = static_cast<double>(sets) * a.clusters;
    std::printf("%10d %10zu %10zu %8zu %10.2f %12.2f %12.1f %12.1f%s\n", rate, sets, outputs,
                sets - outputs, 100.0 * cpu / wall, cpu / frames * 1e6,
                percentile(latency_us, 0.5), percentile(latency_us, 0.99),
                send_fail > 0 ? "  (send failures)" : "");
    std::fflush(stdout);
    // A gap between rates: the daemon sees a time jump only in wall time, not sample time.
  }
  ::kill(pid, SIGTERM);
  ::waitpid(pid, &status, 0);
  const bool clean = WIFEXITED(status) && WEXITSTATUS(status) == 0;
  std::printf("gyrolessd exit: %s (log: %s)\n", clean ? "0" : "abnormal", log_path.c_str());
  return clean ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  const auto parsed = parse(argc, argv);
  if (const int* status = std::get_if<int>(&parsed)) return *status;
  return run(std::get<Args>(parsed));
}
