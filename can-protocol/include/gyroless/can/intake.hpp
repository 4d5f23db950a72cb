// Sample intake: received CAN frames in, checked cluster samples in m/s^2 out.
//
// The one object the daemon and the candump replay feed with every received frame. It does,
// per frame (docs/protocol.md, "Receiving"):
//   identifier -> not a sample frame: ignored (counted, never an error)
//   CAN FD sample:     format, length, version, CRC, cluster
//   classic segment:   format, length, cluster, reassembly; on completion version, CRC
//   then per cluster:  counter / timestamp sequence, drive lock, phase plausibility,
//                      ADC range, sensor faults, saturation
//   then counts -> m/s^2 with the cluster's per-channel scale.
// Every rejection is counted by kind (overall and per cluster) and returned, so the caller can
// report it; a rejected frame never produces a sample and never disturbs the good frames
// around it. All storage is allocated in the constructor: push() neither allocates nor throws.
#pragma once

#include "gyroless/can/frame.hpp"
#include "gyroless/can/reassembly.hpp"
#include "gyroless/can/reject.hpp"
#include "gyroless/can/sample.hpp"
#include "gyroless/can/sequence.hpp"
#include "gyroless/core/types.hpp"
#include "gyroless/estimator/estimator.hpp"

#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace gyroless::can {

/// m/s^2 per ADC count of a sensor with a `bits`-bit ADC spanning `range_v` volts and a
/// nominal sensitivity of `sensitivity_v_per_g` V/g (g = 9.80665 m/s^2):
///   lsb = range_v / 2^bits / (sensitivity_v_per_g / g).
/// The paper: 12 bit, 10 V (+-5 V), 0.2 V/g -> 0.11971 m/s^2.
double adc_lsb_mps2(int bits, double range_v, double sensitivity_v_per_g) noexcept;

/// How a cluster's counts become m/s^2: y[c] = counts[c] * lsb_mps2[c]. Counts outside
/// [min_count[c], max_count[c]] are impossible (kCountOutOfRange); a count at either limit is
/// the ADC rail (saturated).
struct ChannelScale {
  std::array<double, kSampleChannels> lsb_mps2{};
  std::array<std::int16_t, kSampleChannels> min_count{};
  std::array<std::int16_t, kSampleChannels> max_count{};

  /// Every channel the same: a signed `bits`-bit ADC (counts -2^(bits-1) .. 2^(bits-1) - 1,
  /// zero at 0 g) with the given span and sensitivity. bits 2..16.
  static ChannelScale uniform(int bits, double range_v, double sensitivity_v_per_g) noexcept;
  /// Sets the 3 channels of `sensor` (0..6) to its own ADC and sensitivity.
  void set_sensor(std::size_t sensor, int bits, double range_v,
                  double sensitivity_v_per_g) noexcept;
  /// The paper's sensors: 12 bit, 10 V, 0.2 V/g on every channel.
  static ChannelScale paper() noexcept { return uniform(12, 10.0, 0.2); }
};

struct ClusterSpec {
  std::uint16_t id{0};
  ChannelScale scale{ChannelScale::paper()};
  /// Drive frequency per axis (Hz) for the phase plausibility check; 0 = do not check.
  std::array<double, 3> frequency_hz{0.0, 0.0, 0.0};
};

struct IntakeOptions {
  std::uint16_t max_counter_gap{100};  // see SequenceOptions::max_gap (1..32767)
  double phase_tolerance_rad{0.1};     // see SequenceOptions::phase_tolerance_rad
  bool require_drive_lock{true};       // reject frames whose drive is not phase locked
  bool reject_saturated{true};         // reject frames with a saturated sensor
  bool reject_sensor_fault{true};      // reject frames with a self-test fault
  /// With sensor fault isolation ([fdir]): a saturated or faulted sensor (as the two options
  /// above select) excludes that sensor, or the axis at the ADC rail, from the sample
  /// (Sample::excluded_channels) instead of rejecting the frame; the frame is rejected only
  /// when every sensor is excluded.
  bool exclude_flagged_sensors{false};
};

/// A sample that passed every check, in the estimator's units.
struct Sample {
  std::uint16_t cluster_id{0};
  std::size_t cluster_index{0};   // position in the ClusterSpec list
  std::uint16_t counter{0};
  std::uint64_t timestamp_us{0};  // sensor clock, extended to 64 bits
  double t{0.0};                  // timestamp_us * 1e-6 (s)
  Channels y{Channels::Zero()};   // m/s^2, cluster frame, F0x..V3z
  Vec3 phase_rad{Vec3::Zero()};   // drive phase at the sampling instant, [0, 2 pi)
  std::uint16_t status{0};
  std::uint32_t missing_before{0};  // samples of this cluster lost just before this one
  std::array<std::int16_t, kSampleChannels> counts{};
  /// IntakeOptions::exclude_flagged_sensors: the channels to leave out (bit 3 * sensor + axis):
  /// a whole sensor for a status bit, one axis for a count at the rail. 0 otherwise.
  std::uint32_t excluded_channels{0};

  /// What the estimator takes.
  ClusterSample cluster_sample() const { return ClusterSample{t, y, phase_rad, excluded_channels}; }
};

enum class Disposition : std::uint8_t {
  kSample,    // `out` holds a good sample
  kPending,   // a classic segment was stored; the sample is not complete yet
  kIgnored,   // not a sample frame (foreign traffic, our own output frames, error frames)
  kRejected,  // malformed or out of sequence: see `reject`
};

struct IntakeResult {
  Disposition disposition{Disposition::kIgnored};
  Reject reject{Reject::kNone};
  std::uint16_t cluster_id{0};  // from the identifier (sample and segment frames)
  bool known_cluster{false};
  /// This frame (a segment 0) abandoned the cluster's partly received classic payload: that
  /// sample is lost, and counted as one `segment-missing` rejection besides this frame's own
  /// disposition (a stream of segment-0 frames that never complete is counted, not dropped
  /// unseen).
  bool abandoned_partial{false};
};

struct ClusterIntakeCounters {
  std::uint16_t id{0};
  std::uint64_t frames{0};      // sample frames / segments received for this cluster
  std::uint64_t samples{0};     // samples accepted
  std::uint64_t rejected{0};    // frames rejected (all kinds)
  std::uint64_t missing{0};     // samples lost (counter gaps)
  std::uint64_t abandoned{0};   // classic payloads abandoned part-way
  std::uint64_t resyncs{0};     // sequences restarted after a jump
  std::uint16_t last_status{0}; // status word of the last sample that passed its CRC
  std::uint8_t problem_mask{0}; // sensors saturated or faulty in that status word (bit i)
  Reject last_reject{Reject::kNone};
  RejectCounters by_kind;
};

struct IntakeCounters {
  std::uint64_t frames{0};       // every frame pushed
  std::uint64_t ignored{0};      // not sample frames
  std::uint64_t error_frames{0}; // SocketCAN error frames (also counted in ignored)
  std::uint64_t samples{0};      // good samples out
  std::uint64_t missing{0};      // samples lost (counter gaps, all clusters)
  std::uint64_t abandoned{0};    // classic payloads abandoned part-way (also rejections)
  RejectCounters rejected;       // by kind

  std::uint64_t rejected_total() const noexcept { return rejected.total(); }
};

class SampleIntake {
 public:
  /// Throws std::invalid_argument for an empty list, duplicate ids, more than 4096 clusters,
  /// a non-positive or non-finite lsb, min_count > max_count, or options out of range.
  SampleIntake(std::span<const ClusterSpec> clusters, const IntakeOptions& options = {});

  /// Feeds one received frame. On kSample, `out` holds the sample (otherwise it is left in an
  /// unspecified but valid state).
  IntakeResult push(const Frame& frame, Sample& out) noexcept;

  /// Forgets sequence and reassembly state (e.g. when a replay restarts); counters and the
  /// clock extension are kept (SequenceChecker::reset).
  void reset() noexcept;
  /// Abandons partly received classic payloads only (after a bus-off or an interface outage:
  /// their other segments are lost). The sequences carry on, so the samples lost meanwhile are
  /// counted from the counter and timestamp of the next frame.
  void reset_reassembly() noexcept;

  /// Index of a configured cluster id, or -1.
  int cluster_index(std::uint16_t id) const noexcept;
  std::size_t cluster_count() const noexcept { return slots_.size(); }
  const IntakeCounters& counters() const noexcept { return counters_; }
  std::span<const ClusterIntakeCounters> cluster_counters() const noexcept {
    return cluster_counters_;
  }
  const IntakeOptions& options() const noexcept { return options_; }

 private:
  struct Slot {
    std::uint16_t id{0};
    ChannelScale scale;
    SequenceChecker sequence;
    SegmentReassembler reassembler;
  };
  IntakeResult finish(std::size_t index, const SamplePayload& p, Sample& out) noexcept;
  IntakeResult reject(std::size_t index, std::uint16_t id, Reject r) noexcept;

  IntakeOptions options_;
  std::vector<Slot> slots_;
  std::vector<std::uint16_t> index_of_;  // 65536 entries: cluster id -> index + 1, 0 = unknown
  IntakeCounters counters_;
  std::vector<ClusterIntakeCounters> cluster_counters_;
};

}  // namespace gyroless::can
