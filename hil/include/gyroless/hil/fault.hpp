// Fault scenarios of `gyroless-hil simulate --fault KIND` and their expected outcome
// (DIR/expect.toml), which `gyroless-hil run` checks (docs/hil.md, "Fault scenarios").
#pragma once

#include "gyroless/can/candump.hpp"
#include "gyroless/core/types.hpp"

#include <array>
#include <cstdint>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

namespace gyroless::hil {

enum class FaultKind {
  kNone,
  kStuck,      // one sensor's output frozen from start to the end of the flight (CSV and log)
  kSaturated,  // one sensor beyond its ADC range in [start, end): clipped, status bit (log)
  kSilent,     // one cluster sends nothing in [start, end) (CSV and log)
  kCorrupt,    // `count` frames of one cluster from start: a data byte flipped (bad CRC)
  kRepeat,     // `count` frames of one cluster from start sent twice (counter repeat)
  kReorder,    // `count` pairs of one cluster's consecutive frames swapped (counter jump)
  kBurst,      // [start, end): foreign CAN FD frames at a full bus's 7000 frames/s on top
  kLinkDown,   // run takes the interface down at start and up at end (no change to the log)
  // Sensor faults in [start, end) (CSV and log), which the daemon's FDIR isolates:
  kBias,       // one axis (--fault-axis, default y) offset by `size` g (default 2)
  kNoisy,      // one sensor's white noise `size` times larger (default 20)
  kDead,       // one sensor reads 0 on every axis
  kScale,      // one sensor's outputs `size` times too large (default 1.3)
};
/// Every fault kind's name, in enum order (the one table behind parse, to_string and --help).
inline constexpr std::array<std::string_view, 13> kFaultNames = {
    "none",   "stuck", "saturated", "silent", "corrupt", "repeat", "reorder",
    "burst",  "link-down", "bias", "noisy", "dead", "scale"};
std::optional<FaultKind> parse_fault(std::string_view name) noexcept;
const char* to_string(FaultKind k) noexcept;  // "stuck", ..., "scale"
/// stuck, bias, noisy, dead, scale: a fault of one sensor's outputs.
bool is_sensor_fault(FaultKind k) noexcept;

struct FaultOptions {
  FaultKind kind{FaultKind::kNone};
  int cluster{1};        // cluster id the fault hits
  int sensor{1};         // sensor faults, saturated: sensor index 0..6 (F0 F1 F2 F3 V1 V2 V3)
  double start_s{0.1};
  double end_s{0.15};
  int count{10};         // corrupt / repeat / reorder: frames (pairs) affected
  int axis{1};           // bias: the axis (0 x, 1 y, 2 z)
  double size{0.0};      // bias (g), noisy, scale (factors); 0: the kind's default
  /// size, or the kind's default (bias 2 g, noisy 20, scale 1.3).
  double magnitude() const noexcept;
};

/// Applies a sensor fault (is_sensor_fault) to the faulty cluster's measured outputs.
class SensorFaultInjector {
 public:
  /// `noise_mps2`: the simulation's white noise (what `noisy` multiplies); `seed`: its draws.
  SensorFaultInjector(const FaultOptions& f, double noise_mps2, std::uint64_t seed);
  /// y: the faulty cluster's 21 outputs at flight time t (m/s^2), changed in place while the
  /// fault is on (stuck: from start to the end of the flight, frozen at its value at start).
  void apply(double t, Channels& y);

 private:
  FaultOptions f_;
  double extra_noise_;
  std::mt19937_64 rng_;
  std::optional<Vec3> stuck_;
};

/// Foreign frames per second that fill a CAN FD bus (64-byte frames, 1 Mbit/s arbitration,
/// 5 Mbit/s data: ~143 us per frame), as in docs/protocol.md's bus budget.
inline constexpr double kFullBusFramesPerSecond = 7000.0;
/// The foreign frame id of a burst: extended, a kind no gyroless frame uses, lowest priority.
inline constexpr std::uint32_t kBurstId = 0x1FFFFF00u;

/// Applies the log-level faults (corrupt, repeat, reorder, burst) to one sample instant's
/// frames. Affected instants are spaced 5 apart from `start_s`, so that no two faults touch.
class LogFaultInjector {
 public:
  explicit LogFaultInjector(const FaultOptions& f) : f_(f) {}
  /// `frames`: this instant's records, in cluster order, at time t; changed in place into what
  /// goes into the log.
  void apply(double t, std::vector<can::LogRecord>& frames);
  std::uint64_t corrupted() const noexcept { return corrupted_; }
  std::uint64_t repeated() const noexcept { return repeated_; }
  std::uint64_t reordered() const noexcept { return reordered_; }
  std::uint64_t burst_frames() const noexcept { return burst_; }

 private:
  FaultOptions f_;
  std::uint64_t corrupted_{0}, repeated_{0}, reordered_{0}, burst_{0};
  std::uint64_t instants_{0};  // instants since start, for spacing
  double burst_credit_{0.0};
  double last_t_{0.0};
  std::optional<can::LogRecord> held_;
};

/// What `run` must see (written as DIR/expect.toml; docs/hil.md lists every key).
struct Expectation {
  std::string scenario;
  FaultOptions fault;
  int clusters{0};
  double duration_s{0.0};
  double rate_hz{0.0};
  // Frames the daemon must reject, by reject kind name (exact), and in all (exact).
  std::vector<std::pair<std::string, std::uint64_t>> rejected;
  std::uint64_t rejected_total{0};
  std::uint64_t rejected_slack{0};  // more rejections allowed (timing-dependent faults)
  // Samples the daemon must count as lost (counter gaps), exactly; unset: not checked (a link
  // outage loses what the timing makes it lose).
  std::optional<std::uint64_t> samples_missing;
  // Windows of sample time with the number of fused clusters that most estimates must show.
  struct FusedWindow {
    double from_s, to_s;
    int clusters;      // expected clusters fused
    double min_share;  // at least this share of the window's estimates show exactly that
  };
  std::vector<FusedWindow> fused;
  struct Gap {
    double from_s, to_s;
    double max_share;  // at most this share of the instants in the window have an estimate
  };
  std::vector<Gap> gaps;
  // Windows where at least min_share of the estimates carry sensor-isolated (bit 11).
  struct IsolatedWindow {
    double from_s, to_s;
    double min_share;
  };
  std::vector<IsolatedWindow> isolated;
  // RMS limits (rad/s, rad/s^2) over estimates in [from, to).
  struct Accuracy {
    double from_s, to_s;
    std::vector<std::pair<std::string, double>> max_rms;
  };
  std::vector<Accuracy> accuracy;
  double min_estimates_share{0.9};  // estimates / sample instants over the whole flight
  struct Action {
    double at_s;
    std::string what;  // "link-down", "link-up"
  };
  std::vector<Action> actions;
  std::vector<std::string> notes;
};

/// The expectation of a (possibly faulty) scenario: clusters, stale timeout, etc. from simulate.
/// fault_bound: for a sensor fault, the RMS Cramer-Rao bound of (p, q, r) with the sensor
/// removed over [start + 20 ms, end) (FaultBound); the limit there is 1.5 x it.
Expectation make_expectation(const std::string& scenario, const FaultOptions& f, int clusters,
                             double duration_s, double rate_hz, std::uint64_t corrupted,
                             std::uint64_t repeated, std::uint64_t reordered,
                             std::uint64_t saturated_frames, std::uint64_t silent_instants,
                             double stale_timeout_s,
                             const std::optional<Vec3>& fault_bound = std::nullopt);
/// From the fault start to this many seconds after it, FDIR may still be isolating the sensor.
inline constexpr double kIsolationAllowanceS = 0.02;
/// The RMS error allowed after isolation, as a multiple of the bound without the sensor.
inline constexpr double kFaultBoundFactor = 1.5;
std::string expectation_toml(const Expectation& e);
/// Reads expect.toml; throws std::runtime_error naming file:line for a bad file.
Expectation load_expectation(const std::string& path);

}  // namespace gyroless::hil
