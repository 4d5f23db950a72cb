// The live daemon's processing, without any I/O (docs/daemon.md): received frames in, output
// frames out through an OutputSink. The event loop (live.hpp) owns the sockets, the timers and
// the signals and calls on_frame() / on_tick(); tests call them directly.
//
//   frame -> can::SampleIntake (every [can] check) -> sample assembly -> Pipeline
//         -> EstimateAverager ([can] output_every) -> can::RateOutput -> OutputSink
//   tick  -> assembly deadline, stale clusters, health frames (HealthTracker, HealthOutput)
//
// Sample assembly: the frames of one sample instant share the sample counter (and the
// timestamp). A set is fused as soon as every configured cluster that is not stale has
// delivered its sample, or when [can] deadline_s has passed since the set's first frame, or
// when a frame of a later set arrives; then from the clusters present (the Fuser flags the
// estimate degraded when fewer than configured took part). A cluster is stale when it has
// not delivered a good sample for [can] stale_timeout_s, counted from the later of its last
// good sample and the moment the traffic (re)started (the first good sample of any cluster at
// start or after every cluster had fallen silent); stale clusters are not waited for, and a
// cluster is no longer stale as soon as a good sample arrives.
//
// Everything is allocated in the constructor: on_frame() and on_tick() neither allocate nor
// throw. Times are CLOCK_MONOTONIC seconds.
#pragma once

#include "gyroless/can/intake.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/config/config.hpp"
#include "gyroless/pipeline/decimate.hpp"
#include "gyroless/pipeline/health.hpp"
#include "gyroless/pipeline/period_grid.hpp"
#include "gyroless/pipeline/pipeline.hpp"

#include <cstdint>
#include <span>
#include <vector>

namespace gyroless {

/// Counters of the live daemon, cumulative over configuration reloads.
struct LiveCounters {
  // Receive side.
  std::uint64_t frames_in{0};       // data frames received (all interfaces)
  std::uint64_t ignored{0};         // ... not sample frames (foreign traffic)
  std::uint64_t samples{0};         // good samples out of the intake
  can::RejectCounters rejected;     // frames rejected by the intake, by kind
  std::uint64_t missing{0};         // samples lost (counter gaps)
  std::uint64_t late{0};            // good samples of a set already fused (arrived too late)
  std::uint64_t duplicates{0};      // a second sample of a cluster in one set
  std::uint64_t clock_mismatch{0};  // a set member whose timestamp differs from the set's
  std::uint64_t error_frames{0};    // SocketCAN error frames
  std::uint64_t bus_off{0};         // ... with CAN_ERR_BUSOFF
  std::uint64_t controller{0};      // ... with CAN_ERR_CRTL (controller problems)
  std::uint64_t restarted{0};       // ... with CAN_ERR_RESTARTED
  std::uint64_t rx_overflow{0};     // frames the kernel dropped (SO_RXQ_OVFL)
  std::uint64_t link_down{0};       // interfaces that went down (or failed)
  std::uint64_t reopened{0};        // interfaces reopened after coming back
  // Assembly and estimation.
  std::uint64_t sets_complete{0};   // fused because every waited-for cluster was in
  std::uint64_t sets_deadline{0};   // fused at the deadline
  std::uint64_t sets_superseded{0}; // fused because a later set began
  std::uint64_t estimates{0};       // fused estimates
  std::uint64_t warming_up{0};      // ... of which not published (estimators warming up)
  std::uint64_t estimation_ns{0};   // CPU-side time spent estimating (sum, ns)
  std::uint64_t estimation_max_ns{0};
  // Send side.
  std::uint64_t published{0};       // outputs published (after output_every averaging)
  std::uint64_t frames_out{0};      // frames handed to the kernel
  std::uint64_t frames_dropped{0};  // frames dropped after the ENOBUFS retry budget
  std::uint64_t send_errors{0};     // frames lost to other send errors (interface down, ...)
  std::uint64_t health_frames{0};
  std::uint64_t reloads{0};         // successful SIGHUP reloads
  std::uint64_t reload_failures{0};
};

/// Where output frames go.
class OutputSink {
 public:
  virtual ~OutputSink() = default;
  /// A burst of frames for one output begins (the send-retry budget starts over).
  virtual void begin_burst() noexcept {}
  /// Sends one frame; counts it in `counters` (frames_out / frames_dropped / send_errors).
  virtual void send(const can::Frame& frame) noexcept = 0;
  /// The frames of one output, in order, as one burst (a sink may send them with one system
  /// call); counted like send(). By default begin_burst() and send() of each.
  virtual void send_burst(std::span<const can::Frame> frames) noexcept {
    begin_burst();
    for (const can::Frame& f : frames) send(f);
  }
};

/// Told about state changes, for logging (called from on_frame / on_tick).
class EngineObserver {
 public:
  virtual ~EngineObserver() = default;
  virtual void cluster_stale(std::size_t /*index*/, std::uint16_t /*id*/, bool /*stale*/) noexcept {}
  virtual void rejected(std::uint16_t /*cluster*/, can::Reject /*why*/) noexcept {}
  virtual void state_changed(can::DaemonState /*state*/) noexcept {}
  /// A sensor fault state change (FDIR), once per change.
  virtual void fdir_event(const Pipeline::ClusterFdirEvent& /*event*/) noexcept {}
};

class Engine {
 public:
  /// Builds the intake, the pipeline and the encoders for `config`; throws
  /// std::invalid_argument as they do (never for a configuration load_config accepted).
  /// With `previous` (a reload), the output encoders continue its message counters when the
  /// output settings (node id, identifiers, switches, cluster count) are unchanged, so that
  /// receivers see no counter jump.
  Engine(const Config& config, LiveCounters& counters, OutputSink& sink,
         EngineObserver* observer, double now, const Engine* previous = nullptr);

  /// One received data frame at time `now`. Error frames are the caller's (they are not
  /// sample frames and only counted as ignored here).
  can::IntakeResult on_frame(const can::Frame& frame, double now) noexcept;
  /// Timer: fuses a set whose deadline passed, tracks stale clusters (a set may become
  /// complete when a cluster goes stale), sends a health frame when one is due.
  void on_tick(double now) noexcept;
  /// Fuses the pending set, if any (shutdown).
  void flush(double now) noexcept;
  /// Sends one health frame now, with `state` (e.g. kStopping) instead of the computed one.
  void send_health(double now, const can::DaemonState* state = nullptr) noexcept;
  /// Abandons the intake's partly received classic payloads (after an interface outage or a
  /// bus-off). The sequence checks carry on, so the samples lost meanwhile are counted.
  void abandon_partial_payloads() noexcept { intake_.reset_reassembly(); }

  /// When the pending set's deadline passes (monotonic s); < 0 when no set is pending.
  double deadline() const noexcept { return pipeline_.pending() ? deadline_ : -1.0; }
  /// When the next health frame is due.
  double next_health() const noexcept { return health_grid_.next(); }
  /// The state the health frame would report now.
  can::DaemonState state(double now) const noexcept;
  bool stale(std::size_t index) const noexcept { return stale_[index] != 0; }
  std::size_t cluster_count() const noexcept { return config_.clusters.size(); }
  const Config& config() const noexcept { return config_; }
  const can::SampleIntake& intake() const noexcept { return intake_; }
  const Pipeline& pipeline() const noexcept { return pipeline_; }

 private:
  void assemble(const can::Sample& s, double now) noexcept;
  bool complete(double now) const noexcept;
  void estimated(const Estimate* e, double now, std::int64_t started_ns) noexcept;
  /// roll: the filter's roll angle for the published estimate (nullptr without the filter).
  void publish(const Estimate& e, double now, const can::RollValue* roll) noexcept;
  void update_stale(double now) noexcept;
  bool is_stale(std::size_t index, double now) const noexcept;

  Config config_;
  LiveCounters& counters_;
  OutputSink& sink_;
  EngineObserver* observer_;
  can::SampleIntake intake_;
  Pipeline pipeline_;
  EstimateAverager averager_;
  // The filter's roll angle over the averager's group: the mean over its usable estimates,
  // as the averaged estimate's t is their mean time, and the mean of their sigmas (the roll
  // errors of neighbouring samples are nearly fully correlated: the integrated rate error).
  double roll_sum_{0.0};
  double roll_sigma_sum_{0.0};
  int roll_count_{0};
  can::RateOutput rates_;
  can::HealthOutput health_out_;
  HealthTracker health_;
  std::vector<unsigned char> stale_;
  double started_;
  double traffic_start_{-1.0};  // first good sample since start or since all were stale (< 0: none)
  double last_sample_{-1.0};    // the latest good sample of any cluster
  std::uint16_t pending_counter_{0};
  double deadline_{0.0};
  PeriodGrid health_grid_;
  bool have_published_{false};
  Quality last_quality_{Quality::kInvalid};
  double last_publish_{0.0};
  can::DaemonState last_state_{can::DaemonState::kStarting};
};

/// CLOCK_MONOTONIC in seconds / nanoseconds.
double monotonic_s() noexcept;
std::int64_t monotonic_ns() noexcept;

}  // namespace gyroless
