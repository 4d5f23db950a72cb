// A spin-table recording: the candump log of the cluster's sample frames (and, optionally, the
// table encoder's frames), reduced per plan segment to the least-squares sufficient statistics
// the fit needs (docs/calibration.md, "Recording" and "Sufficient statistics").
#pragma once

#include "gyroless/calibration/plan.hpp"
#include "gyroless/can/frame.hpp"

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace gyroless::calibration {

// ------------------------------------------------------------------------------------------
// Table-encoder frame (docs/calibration.md, "The encoder frame")
//   id 0x0340_0000 | table (29-bit, table 0..255), CAN FD with BRS, 12 bytes, little-endian:
//   0 version (1) | 1 flags: bit 0 angle valid, bit 1 rate valid, others 0 |
//   2..3 counter u16 | 4..7 table angle, u32 fraction of a turn | 8..11 rate, i32 urad/s
// ------------------------------------------------------------------------------------------
inline constexpr std::uint32_t kKindTableEncoder = 0x0340;
inline constexpr std::size_t kEncoderPayloadSize = 12;
inline constexpr std::uint8_t kEncoderAngleValid = 0x01;
inline constexpr std::uint8_t kEncoderRateValid = 0x02;

constexpr std::uint32_t encoder_id(std::uint8_t table) noexcept {
  return (kKindTableEncoder << 16) | table;
}

struct EncoderReading {
  std::uint16_t counter{0};
  bool angle_valid{false};
  bool rate_valid{false};
  double angle_rad{0.0};   // [0, 2 pi)
  double rate_radps{0.0};
};

can::Frame make_encoder_frame(std::uint8_t table, const EncoderReading& r) noexcept;
/// nullopt if the frame is not this table's encoder frame; a CalibrationError-free reason in
/// *why when it is but its content is bad (then also nullopt).
std::optional<EncoderReading> decode_encoder_frame(const can::Frame& f, std::uint8_t table,
                                                   std::string* why);

// ------------------------------------------------------------------------------------------
// Sufficient statistics
// ------------------------------------------------------------------------------------------

/// Basis functions of one segment at tau = t - t_mid, a = w tau (w: the rate the statistics are
/// built with): 1, cos a, sin a, tau cos a, tau sin a for every sensor (the tau terms carry a
/// rate correction to first order: docs/calibration.md, "Table rates from the data"), plus
/// cos(theta_j), sin(theta_j) of the drive phase for vibrating sensor V_j.
inline constexpr int kMaxBasis = 7;
inline constexpr int kFixedBasis = 5;
using BasisMatrix = Eigen::Matrix<double, kMaxBasis, kMaxBasis>;
using MomentMatrix = Eigen::Matrix<double, kMaxBasis, 3>;

struct SensorStatistics {
  int basis{kFixedBasis};                 // kFixedBasis fixed, kMaxBasis vibrating
  BasisMatrix gram{BasisMatrix::Zero()};  // sum phi phi^T
  MomentMatrix moment{MomentMatrix::Zero()};  // sum phi y^T
  Vec3 sum_sq{Vec3::Zero()};              // sum y^2 per axis
};

struct SegmentStatistics {
  std::size_t segment{0};    // index into the plan
  double rate_radps{0.0};    // the rate the statistics were built with
  double t_mid{0.0};         // tau = t - t_mid
  double half_length_s{0.0}; // max |tau| of the segment's samples
  std::size_t samples{0};
  std::array<SensorStatistics, kSensors> sensors{};
  std::optional<double> encoder_angle_rad;  // table angle at t_mid from the encoder, if any
  /// The encoder's mean rate over the segment and the standard error of that mean (floored at
  /// the frame's 1 urad/s resolution): a measurement of the segment's rate.
  std::optional<double> encoder_rate_radps;
  double encoder_rate_sigma_radps{0.0};
};

/// Rebuilds every plan segment's statistics at the given table rates (one per plan segment).
/// calibrate() calls it with the fitted rates until the first-order rate terms are negligible.
using StatisticsAtRates =
    std::function<std::vector<SegmentStatistics>(const std::vector<double>& rates_radps)>;

/// Accumulates one segment's samples (time order not required).
class SegmentAccumulator {
 public:
  SegmentAccumulator(std::size_t segment, double rate_radps, double t_mid);
  void add(double t, const Channels& y, const Vec3& phase_rad) noexcept;
  const SegmentStatistics& statistics() const noexcept { return s_; }
  SegmentStatistics& statistics() noexcept { return s_; }

 private:
  SegmentStatistics s_;
};

// ------------------------------------------------------------------------------------------
// Reading a recording
// ------------------------------------------------------------------------------------------

struct SegmentReport {
  std::size_t samples{0};          // accepted samples inside the segment
  std::size_t rejected{0};         // frames of the cluster inside it the intake rejected
  std::size_t saturated{0};        // ... of which saturated
  std::uint8_t saturated_sensors{0};  // bit i: sensor i was saturated
  std::uint64_t first_rejected_line{0};
  std::size_t encoder_frames{0};
  std::optional<double> encoder_rate_radps;  // mean encoder rate, when it was used
  double rate_radps{0.0};          // the rate used
  std::string rate_source{"plan"}; // "plan" or "encoder"
};

struct RecordingReport {
  std::string file;
  std::string sha256;
  std::uint64_t lines{0};
  std::uint64_t bad_lines{0};
  std::uint64_t frames_of_cluster{0};
  std::uint64_t accepted{0};
  std::uint64_t rejected{0};
  std::uint64_t outside_segments{0};
  std::uint64_t encoder_frames{0};
  std::vector<std::uint16_t> other_clusters;  // sample frames of other clusters seen
  std::vector<SegmentReport> segments;
  std::vector<std::string> warnings;
};

struct RecordingOptions {
  /// A segment whose rejected fraction is above this is an error (saturation included).
  double max_rejected_fraction{0.01};
  /// Fewer accepted samples than this in a segment is an error.
  std::size_t min_samples{50};
  /// Encoder and plan rate differ by more than this fraction (or 0.01 rad/s): warning.
  double rate_warning_fraction{0.01};
};

/// One accepted sample of a segment, kept so the statistics can be rebuilt at a fitted rate.
struct RecordedSample {
  double t{0.0};
  Channels y{Channels::Zero()};
  Vec3 phase_rad{Vec3::Zero()};
};

/// One table-encoder reading on the sensor clock.
struct EncoderAtTime {
  double t{0.0};
  EncoderReading reading;
};

struct Recording {
  RecordingReport report;
  std::vector<SegmentStatistics> segments;  // one per plan segment, plan order, at report rates
  std::vector<std::vector<RecordedSample>> samples;   // per plan segment
  std::vector<std::vector<EncoderAtTime>> encoder;    // per plan segment
};

/// The statistics of every segment of a recording at the given rates (one per plan segment).
std::vector<SegmentStatistics> statistics_at(const TestPlan& plan, const Recording& recording,
                                             const std::vector<double>& rates_radps);
/// What calibrate() rebuilds the recording's statistics with (holds a reference: the recording
/// must outlive it).
StatisticsAtRates statistics_source(const TestPlan& plan, const Recording& recording);

/// Largest recording read_recording() accepts (512 MiB: a 150 s recording at 2000 samples/s is
/// about 45 MB).
inline constexpr std::size_t kMaxRecordingBytes = std::size_t{512} << 20;

/// Reads a candump log for plan.cluster_id (a regular file of at most kMaxRecordingBytes).
/// Throws CalibrationError: kInput (cannot open/read, not a regular file, too large),
/// kData (no frames of the cluster, frames of other clusters only, segments with too few
/// samples or too many rejected / saturated frames; the message names them by plan file:line
/// and the first candump line). Warnings (some rejected frames, encoder and plan rates
/// disagree, bad lines) go to report.warnings.
Recording read_recording(const std::filesystem::path& file, const TestPlan& plan,
                         const RecordingOptions& options = {});

/// The same from text already in memory (tests); `name` is used in messages.
Recording read_recording_text(const std::string& text, const std::string& name,
                              const TestPlan& plan, const RecordingOptions& options = {});

}  // namespace gyroless::calibration
