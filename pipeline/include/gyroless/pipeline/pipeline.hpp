// The estimation pipeline: cluster samples in, fused body-frame estimates out.
//
// The same object serves the offline replay (replay.hpp) and the live daemon: it does
// no I/O, and everything it needs is allocated in the constructor, so push() and flush()
// neither allocate nor throw.
//
// Assembly: samples whose times agree within kInstantTolerance (measured from the first sample
// of the instant) form one sample instant. The instant is complete when a sample with a later
// time arrives, or on flush() (end of input; the live daemon flushes as soon as pending_has()
// says every cluster it waits for is in, or when its assembly deadline passes). Completing it runs, for every configured cluster
// present in the instant, in configuration order:
//   ClusterEstimator::update(sample with its phase, hint)
// where the phase is the measured one (push with phase_rad: CAN frames) or, without it,
// geometry.phase_at(t) from the configuration (SAMPLES.csv)
//   -> to_body(estimate, mount)
// and then Fuser::fuse(estimates, rejected, expected = configured cluster count). Clusters
// missing from the instant are simply absent (the fused estimate is then flagged
// kFlagDegraded). The hint is the most recent usable fused body rate rotated into the cluster
// frame (R^T w); there is none before the first usable estimate. The fused estimate carries the
// instant's time (its first sample's t), shifted by the mean offset between the cluster
// estimates' times and their samples' times: zero for the single-sample methods, the
// cos^2-weighted window time for Merhav. With [filter] mode = "forward" the fused estimate then
// goes through the motion-model filter (gyroless::RateFilter): the emitted estimate, the hint
// and roll() are the filter's. "smoother" is not run here (the replay runs it over the whole
// recording).
#pragma once

#include "gyroless/config/config.hpp"
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/filter.hpp"
#include "gyroless/estimator/fusion.hpp"

#include <cmath>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace gyroless {

/// What push() did with a sample.
enum class PushStatus : std::uint8_t {
  kAccepted,        // stored in the current instant
  kUnknownCluster,  // the cluster id is not configured: dropped
  kTimeNotFinite,   // t is NaN or infinite: dropped
  kTimeBackwards,   // t is before the current instant, or belongs to one already emitted: dropped
  kDuplicate,       // the cluster already has a sample in the current instant: dropped
};
const char* to_string(PushStatus s) noexcept;

/// Per-cluster counters (for logs and, later, the health frame).
struct ClusterCounters {
  std::uint16_t id{0};
  std::uint64_t samples{0};   // samples accepted into an instant
  std::uint64_t invalid{0};   // estimates the cluster estimator returned as unusable
  std::uint64_t rejected{0};  // usable estimates fusion rejected as outliers
  std::uint64_t missing{0};   // completed instants the cluster had no sample in
};

/// The integrated roll angle of the forward filter and its 1 sigma (rad); NaN without it.
struct RollAngle {
  double rad{std::nan("")};
  double sigma_rad{std::nan("")};
};

/// Overall counters.
struct PipelineCounters {
  std::uint64_t samples{0};           // accepted
  std::uint64_t unknown_cluster{0};   // dropped, by reason
  std::uint64_t time_not_finite{0};
  std::uint64_t time_backwards{0};
  std::uint64_t duplicates{0};
  std::uint64_t outputs{0};           // fused estimates emitted (= completed instants)
  std::uint64_t outputs_good{0};      // ... by quality
  std::uint64_t outputs_degraded{0};
  std::uint64_t outputs_invalid{0};
  // The forward filter ([filter] mode = "forward", or the smoother's forward pass in a
  // replay; zero without either).
  std::uint64_t filter_fused{0};     // estimates it fused
  std::uint64_t filter_opened{0};    // ... with the process noise opened (the motion left the model)
  std::uint64_t filter_restarts{0};  // (re)starts: the first, after a long gap, on a wrong sign,
                                     // where not even its widest opening explains an estimate

  std::uint64_t dropped() const noexcept {
    return unknown_cluster + time_not_finite + time_backwards + duplicates;
  }
};

/// What the forward filter did between two readings of the counters (a stats period, a whole
/// replay). On a motion the model explains, its process noise opens on a few steps per event
/// (and on ~10^-3 of the others, false alarms); opened on more than half of them, the model
/// does not explain the estimates (uncalibrated sensors, a [sensor] noise below the real one,
/// a failing sensor), and the output is then the per-sample estimates' rather than a filtered
/// one (docs/estimators.md, section 7).
struct FilterActivity {
  std::uint64_t fused{0}, opened{0}, restarts{0};

  /// At least this many fused estimates before the share is judged.
  static constexpr std::uint64_t kMinFused = 100;
  double opened_share() const noexcept {
    return fused > 0 ? static_cast<double>(opened) / static_cast<double>(fused) : 0.0;
  }
  bool model_unexplained() const noexcept { return fused >= kMinFused && 2 * opened > fused; }
};
/// Counts one output of the forward filter (fused: whether it fused the estimate) into c's
/// filter_* counters.
void count_filter_step(PipelineCounters& c, const FilteredEstimate& f, bool fused) noexcept;
/// The activity from `before` to `now`, two readings of one pipeline's counters (all of `now`
/// where a counter went down: they started again).
FilterActivity filter_activity(const PipelineCounters& now, const PipelineCounters& before) noexcept;

class Pipeline {
 public:
  /// Samples within this time of an instant's first sample belong to that instant (s).
  static constexpr double kInstantTolerance = 1e-9;

  /// Builds one estimator per configured cluster and the fuser. Throws std::invalid_argument
  /// for a configuration without clusters (load_config never produces one).
  explicit Pipeline(const Config& config);
  ~Pipeline();
  Pipeline(Pipeline&&) noexcept;
  Pipeline& operator=(Pipeline&&) noexcept;

  struct PushResult {
    PushStatus status{PushStatus::kAccepted};
    /// The fused estimate of the instant this sample completed, or nullptr. It stays valid
    /// until the next push() / flush() / reset().
    const Estimate* emitted{nullptr};
  };

  /// Feeds one cluster sample: t (s), the 21 raw outputs (m/s^2, cluster frame; a calibrated
  /// cluster's ClusterConfig::correction is applied here). The drive phase is computed from
  /// the configuration, geometry.phase_at(t) (SAMPLES.csv replay).
  PushResult push(std::uint16_t cluster_id, double t, const Channels& y) noexcept;
  /// The same with the drive phase measured at the sampling instant (rad, V1 V2 V3), as a
  /// CAN sample frame carries it (can::Sample::phase_rad), or as the replay computes it from
  /// an exact time; the configured phase is not used. excluded_channels: the channels the
  /// frame's status bits leave out (can::Sample::excluded_channels).
  PushResult push(std::uint16_t cluster_id, double t, const Channels& y, const Vec3& phase_rad,
                  std::uint32_t excluded_channels = 0) noexcept;
  /// Completes the pending instant, if any (end of input). nullptr when there was none.
  const Estimate* flush() noexcept;
  /// Forgets the pending instant, the estimators' history and the hint (counters are kept).
  void reset() noexcept;

  /// An instant is pending (has samples, not yet completed).
  bool pending() const noexcept { return pending_; }
  /// The pending instant's time (its first sample's t); meaningless when !pending().
  double pending_time() const noexcept { return instant_t_; }
  /// Cluster i (configuration order) has a sample in the pending instant.
  bool pending_has(std::size_t i) const noexcept { return pending_ && clusters_[i].present; }
  /// Whether t would fall into the pending instant (within kInstantTolerance of its time).
  bool in_pending(double t) const noexcept;

  /// Index of a configured cluster id (configuration order), or -1.
  int cluster_index(std::uint16_t id) const noexcept;
  std::size_t cluster_count() const noexcept { return clusters_.size(); }

  /// Body-frame estimate of each cluster in the last emitted instant (configuration order);
  /// present(i) says whether cluster i took part, rejected(i) whether fusion excluded it.
  const Estimate& cluster_estimate(std::size_t i) const noexcept { return body_[i]; }
  bool present(std::size_t i) const noexcept { return last_present_[i]; }
  bool rejected(std::size_t i) const noexcept { return last_rejected_[i]; }

  /// Sensors of cluster i (bit k: sensor k, F0..V3) kept out of its estimates now: isolated
  /// by FDIR, or excluded by the last instant's status bits.
  std::uint8_t isolated_sensors(std::size_t i) const noexcept;
  /// A sensor fault state change of one cluster (the estimators' FdirEvent).
  struct ClusterFdirEvent {
    std::uint16_t cluster{0};
    FdirEvent event;
  };
  /// The fault state changes of the last completed instant (valid until the next one).
  std::span<const ClusterFdirEvent> fdir_events() const noexcept {
    return {events_.data(), n_events_};
  }

  /// The forward filter runs ([filter] mode = "forward").
  bool filtering() const noexcept { return filter_.has_value(); }
  /// Its roll angle at the last emitted estimate (NaN when not filtering).
  const RollAngle& roll() const noexcept { return roll_; }

  const PipelineCounters& counters() const noexcept { return counters_; }
  std::span<const ClusterCounters> cluster_counters() const noexcept { return cluster_counters_; }

 private:
  struct ClusterSlot {
    std::uint16_t id{0};
    ClusterGeometry geometry;
    Mount mount;
    Mat3 cluster_from_body{Mat3::Identity()};  // R^T
    std::unique_ptr<ClusterEstimator> estimator;
    std::optional<SensorCorrection> correction;  // the cluster's calibration, if any
    bool present{false};  // has a sample in the pending instant
    ClusterSample sample;
  };
  const Estimate* complete() noexcept;
  PushResult push_impl(std::uint16_t cluster_id, double t, const Channels& y,
                       const Vec3* phase_rad, std::uint32_t excluded_channels) noexcept;

  std::vector<ClusterSlot> clusters_;
  std::vector<std::int32_t> index_of_;  // 65536 entries: cluster id -> index or -1
  Fuser fuser_;
  int expected_{0};

  // Current (pending) instant.
  bool pending_{false};
  double instant_t_{0.0};
  bool have_last_{false};  // an instant was emitted; instant_t_ is its time when !pending_

  // Scratch for completing an instant (all sized at construction).
  std::vector<Estimate> body_;       // per cluster, body frame
  std::vector<Estimate> fuse_in_;    // present clusters, packed
  std::vector<std::size_t> fuse_index_;
  std::unique_ptr<bool[]> fuse_rejected_;
  std::unique_ptr<bool[]> last_present_;
  std::unique_ptr<bool[]> last_rejected_;
  Estimate fused_;
  std::optional<RateFilter> filter_;  // [filter] mode = "forward"
  RollAngle roll_;
  Vec3 hint_body_{Vec3::Zero()};
  bool have_hint_{false};

  PipelineCounters counters_;
  std::vector<ClusterCounters> cluster_counters_;
  std::vector<ClusterFdirEvent> events_;  // sized at construction
  std::size_t n_events_{0};
};

/// One line for the log about a sensor fault state change, e.g. "cluster 1: V1 isolated at
/// t = 0.050500 s (outlier statistic 15064): left out of its estimates until it agrees with
/// the others again". `warning`: whether it deserves a warning (isolated, stuck, latched, status
/// exclusion) rather than information (readmitted, status cleared).
std::string describe_fdir_event(std::uint16_t cluster, const FdirEvent& e, bool* warning = nullptr);

}  // namespace gyroless
