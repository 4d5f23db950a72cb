// Files written by gyroless-hil: atomic replacement, CSV rows, config.toml (pinned schema).
#pragma once

#include "gyroless/can/candump.hpp"
#include "gyroless/can/intake.hpp"
#include "gyroless/core/sensor_model.hpp"
#include "gyroless/core/types.hpp"
#include "gyroless/fileio/atomic_file.hpp"
#include "gyroless/sim/cluster_layout.hpp"

#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace gyroless::hil {

/// Outputs are written atomically and never over an input or a special file
/// (gyroless/fileio/atomic_file.hpp); a write failure or refusal is a WriteError.
using OutputError = fileio::WriteError;
using fileio::AtomicFile;

/// Shortest decimal text that parses back to exactly v (std::to_chars).
void append_number(std::string& out, double v);
/// Shortest fixed-notation text that parses back to exactly t ("0.0005").
void append_time(std::string& out, double t);
/// Same as append_number, but always a TOML float (has '.', 'e', "inf" or "nan").
void append_toml_float(std::string& out, double v);

inline constexpr std::string_view kSamplesHeader =
    "t,cluster,f0x,f0y,f0z,f1x,f1y,f1z,f2x,f2y,f2z,f3x,f3y,f3z,v1x,v1y,v1z,v2x,v2y,v2z,v3x,v3y,v3z";
inline constexpr std::string_view kTruthHeader = "t,p,q,r,pdot,qdot,rdot";

/// One samples.csv row (with newline).
void append_sample_row(std::string& out, double t, int cluster_id, const Channels& y);
/// One truth.csv row (with newline).
void append_truth_row(std::string& out, double t, const Vec3& w, const Vec3& alpha);

/// The [can] values config.toml states for samples.log: its interface and the ADC that
/// quantised it (the simulator's ADC, in the configuration's datasheet units).
struct CanToml {
  std::string interface{"vcan0"};
  int adc_bits{12};
  double adc_range_v{10.0};
  double sensitivity_v_per_g{0.2};
};

/// config.toml in the pinned schema: [estimator], [sensor], [can] (when `can` is given), one
/// [[cluster]] per cluster. `comment` lines are written first, each prefixed by "# ".
std::string config_toml(const std::vector<sim::SimCluster>& clusters, const SensorUncertainty& u,
                        const std::vector<std::string>& comment, const CanToml* can = nullptr);

/// Appends the candump line of `r` (with newline).
void append_record(std::string& out, const can::LogRecord& r);

/// samples.log lines: one CAN FD sample frame per cluster sample (docs/simulator.md).
/// Counts = round(y / lsb) with the ADC of `can`; a value beyond the ADC range (or not finite)
/// is clipped to the rail and its sensor's saturation status bit is set.
class SampleLogEncoder {
 public:
  explicit SampleLogEncoder(const CanToml& can);
  /// Appends the candump line (with newline) of cluster `id`'s k-th sample at stamp t, with the
  /// drive phase `phase_rad` (V1 V2 V3) and the outputs y (m/s^2).
  void append(std::string& out, std::size_t k, double t, std::uint16_t id, const Vec3& phase_rad,
              const Channels& y);
  /// The same frame as a record (counted like append()).
  can::LogRecord record(std::size_t k, double t, std::uint16_t id, const Vec3& phase_rad,
                        const Channels& y);
  std::uint64_t frames() const noexcept { return frames_; }
  std::uint64_t saturated_frames() const noexcept { return saturated_frames_; }
  std::uint64_t clipped_counts() const noexcept { return clipped_; }

 private:
  std::string iface_;
  can::ChannelScale scale_;
  std::uint64_t frames_{0};
  std::uint64_t saturated_frames_{0};
  std::uint64_t clipped_{0};
};

}  // namespace gyroless::hil
