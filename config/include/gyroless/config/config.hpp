// gyroless configuration: the TOML file (docs/configuration.md) parsed into plain structs.
//
// Parsing happens once at start-up, so it favours complete diagnostics over speed: every
// problem in the file (unknown keys, missing keys, wrong types, out-of-range values, duplicate
// cluster ids, bad enum strings) is collected and reported at once, each with its file, line,
// column and key path. Angles are converted from degrees to radians here, at the edge; every
// value in the structs below is SI.
#pragma once

#include "gyroless/can/intake.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/core/cluster.hpp"
#include "gyroless/core/correction.hpp"
#include "gyroless/core/mount.hpp"
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/filter.hpp"
#include "gyroless/estimator/fusion.hpp"

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace gyroless {

/// The ADC of each sensor (F0 F1 F2 F3 V1 V2 V3), as written in the file: counts on the bus
/// become m/s^2 through ChannelScale (the datasheet units V and V/g stop here).
struct AdcConfig {
  std::array<int, 7> bits{12, 12, 12, 12, 12, 12, 12};                  // 2..16
  std::array<double, 7> range_v{10, 10, 10, 10, 10, 10, 10};            // full span, V
  std::array<double, 7> sensitivity_v_per_g{0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2};  // V/g

  /// m/s^2 per count and the count range of every channel (docs/protocol.md).
  can::ChannelScale scale() const noexcept;
};

/// The [can] table (docs/configuration.md): bus, identifiers, intake checks, ADC defaults.
struct CanConfig {
  std::string interface{"can0"};   // sample frames in (the first of `interfaces`)
  /// Every input interface (live mode reads them all); `interface` alone when the file gives
  /// `interface` or neither key. Never empty after parsing.
  std::vector<std::string> interfaces{"can0"};
  std::string output_interface;    // output frames; empty = interface
  can::RateOutputOptions output;   // node_id, CANaerospace ids, canaerospace / rate_state
  can::IntakeOptions intake;       // max_counter_gap, phase_tolerance_rad, reject_* ...
  bool phase_check{true};          // check phase advance against frequency_hz
  double health_period_s{1.0};     // s, > 0
  double stale_timeout_s{0.05};    // s, > 0
  /// Live mode: a sample set is fused from the clusters present this long after its first
  /// frame arrived, if it is not complete before (s, > 0).
  double deadline_s{0.005};
  /// Publish one output per this many fused estimates, their average (1 = every estimate).
  int output_every{1};
  /// Live mode: the receive buffer asked for on each input socket (bytes, 4 KiB .. 64 MiB). The
  /// daemon reads back what the kernel granted and warns when it is less (net.core.rmem_max
  /// caps it without CAP_NET_ADMIN: systemd/60-gyroless.conf raises it).
  int receive_buffer_bytes{4 << 20};
  AdcConfig adc;                   // default of every [[cluster]]

  /// The interface the output frames go to.
  const std::string& output_iface() const noexcept {
    return output_interface.empty() ? interface : output_interface;
  }
};

/// The [daemon] table: how the live daemon runs (docs/daemon.md).
struct DaemonConfig {
  int sched_fifo_priority{0};     // SCHED_FIFO priority 1..99; 0 = normal scheduling
  bool mlockall{false};           // lock all current and future memory (mlockall)
  std::vector<int> cpu_affinity;  // CPUs the daemon may run on; empty = all
  double stats_period_s{10.0};    // period of the counters log line, s (> 0)
};

/// One [[cluster]] table.
struct ClusterConfig {
  std::uint16_t id{0};       // cluster id on the bus and in SAMPLES.csv
  ClusterGeometry geometry;  // spacing, amplitude, frequency, phase (m, m, Hz, rad)
  Mount mount;               // position (m) and orientation body <- cluster
  Vec3 orientation_rad{Vec3::Zero()};  // roll, pitch, yaw the mount was built from (rad)
  AdcConfig adc;             // [can] defaults, overridden per cluster
  can::ChannelScale scale{can::ChannelScale::paper()};  // adc.scale(): counts -> m/s^2
  /// `calibration = "path"`, resolved against the configuration file's directory; empty when
  /// not given. load_config only resolves it; apply_calibrations (pipeline/calibrations.hpp)
  /// reads and checks the file and fills the two members below.
  std::filesystem::path calibration_file;
  int calibration_line{0};    // where the `calibration` key is (for messages)
  int calibration_column{0};
  /// From the calibration file: raw outputs -> corrected specific force (Pipeline applies it
  /// to every sample of this cluster), and the sensor uncertainty left after calibration,
  /// which this cluster's estimator assumes instead of Config::estimator.sensor. Empty when
  /// the cluster is not calibrated.
  std::optional<SensorCorrection> correction;
  std::optional<SensorUncertainty> calibrated_sensor;
  int line{0};               // line of the [[cluster]] header (for messages)
};

/// One problem found in a configuration file.
struct ConfigDiagnostic {
  std::string file;      // the path as given
  int line{0};           // 1-based; 0 when the problem is not tied to a line (file unreadable)
  int column{0};         // 1-based; 0 when unknown
  std::string key_path;  // "cluster[2].spacing_m" (0-based array index); empty if none
  std::string message;   // "must be > 0"

  /// "config.toml:14:1: cluster[2].spacing_m: must be > 0"
  std::string to_string() const;
};

/// The whole configuration file.
struct Config {
  std::string source;             // the file it was read from (as given), for messages
  Method method{Method::kGLS};    // [estimator] method
  EstimatorOptions estimator;     // [estimator] limits + [sensor] uncertainties
  FusionOptions fusion;           // [estimator] fusion, outlier_chi2
  FilterOptions filter;           // [filter] (optional: mode "off")
  CanConfig can;                  // [can] (optional: all defaults)
  DaemonConfig daemon;            // [daemon] (optional: all defaults)
  std::vector<ClusterConfig> clusters;  // in file order; at least one, ids unique
  /// Things worth a warning that do not make the file invalid: the file (or a calibration file
  /// it names, apply_calibrations) is writable by others than its owner, or owned by neither
  /// root nor this process's user (sshd's StrictModes). The daemon logs them.
  std::vector<ConfigDiagnostic> warnings;

  /// The cluster with this id, or nullptr.
  const ClusterConfig* find_cluster(std::uint16_t id) const noexcept;
  /// What can::SampleIntake needs per cluster (configuration order): id, scale, and the drive
  /// frequencies for the phase check (0 when [can] phase_check is false).
  std::vector<can::ClusterSpec> intake_specs() const;
  /// RateOutput options with clusters_configured filled in.
  can::RateOutputOptions rate_output_options() const noexcept;
};

/// Thrown by load_config / parse_config with every diagnostic found (never empty).
class ConfigError : public std::runtime_error {
 public:
  enum class Kind {
    kInvalid,     // the file was read but its content is wrong (syntax, schema, values)
    kCannotOpen,  // the file could not be opened or read
  };
  ConfigError(Kind kind, std::vector<ConfigDiagnostic> diagnostics);

  Kind kind() const noexcept { return kind_; }
  const std::vector<ConfigDiagnostic>& diagnostics() const noexcept { return diagnostics_; }

 private:
  Kind kind_;
  std::vector<ConfigDiagnostic> diagnostics_;
};

/// Reads and validates a configuration file. Throws ConfigError: kCannotOpen when the file
/// cannot be opened or read, is not a regular file (a FIFO, a device: it is opened without
/// blocking and refused) or is larger than fileio::kMaxTextFileBytes (1 MiB).
Config load_config(const std::filesystem::path& file);

/// Parses configuration text; `source_name` is used in diagnostics. Throws ConfigError.
Config parse_config(std::string_view text, std::string_view source_name);


}  // namespace gyroless
