// Simulated spin-table recordings with known true sensor errors (docs/calibration.md,
// "Simulated recordings"). The table motion is gyroless::sim's SpinTableTrajectory, the
// cluster outputs sim::exact_outputs, the sample frames can::make_sample_frame, and the log is
// written as candump -l writes it: exactly what the daemon or gyroless-cal receives.
#pragma once

#include "gyroless/calibration/plan.hpp"
#include "gyroless/calibration/recording.hpp"
#include "gyroless/sim/error_model.hpp"

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace gyroless::calibration {

/// The truth a simulated recording is made from.
struct TableTruth {
  std::uint16_t cluster_id{1};
  std::array<Mat3, kSensors> sensitivity{};  // y = S f + b + nu
  std::array<Vec3, kSensors> bias_mps2{};
  Vec3 vibration_factor{Vec3::Ones()};       // true n_j omega_j / nominal
  std::vector<Mat3> mount_rotation;          // true table_from_cluster per plan mount
  std::vector<Vec3> mount_offset_m;          // true F0 offset from the axis, table frame
  /// True F0 -> Fj spacings D_j (the lever arms; each V_j vibrates about D_j / 2); nullopt:
  /// the plan's geometry.
  std::optional<Vec3> spacing_m;
  double noise_mps2{0.49033};
};

struct TruthOptions {
  double mount_sigma_rad{0.005};      // true mount = nominal * small rotation (each axis)
  double offset_sigma_m{0.003};       // true offset = plan offset + N(0, sigma^2) in x, y
  double vibration_sigma{0.0};        // k_j = 1 + N(0, sigma^2)
  /// F0's misalignment (rad, about x, y, z): S_F0 = S_F0 * exp([m]x), so F0 is not symmetric.
  Vec3 f0_misalignment_rad{Vec3::Zero()};
  /// True spacing = plan spacing + this (m, per axis): a lever arm that is not as drawn.
  Vec3 spacing_error_m{Vec3::Zero()};
};

/// S_i and b_i come from sim::draw_cluster_errors(model, cluster plan.cluster_id, seed, trial),
/// so a sim::simulate() run with the same (model, seed, trial, id) flies the same sensors.
/// The noise sigma is model.noise_mps2 when noise is on (else 1e-9).
TableTruth draw_table_truth(const TestPlan& plan, const sim::ErrorModel& model,
                            std::uint64_t seed, std::uint64_t trial,
                            const TruthOptions& options = {});

struct TableSimOptions {
  double rate_hz{2000.0};          // samples per second (2000: omega t = k pi at 1 kHz)
  std::uint64_t seed{1};           // noise and table angles
  std::uint64_t trial{0};
  std::string iface{"can0"};
  bool encoder{false};             // also write table-encoder frames
  double encoder_rate_hz{100.0};
  /// The real table turns at plan rate * (1 + rate_error) (to test the encoder path).
  double rate_error{0.0};
};

/// One simulated sample as the intake would deliver it (counts * lsb).
struct SimulatedSample {
  double t{0.0};
  Channels y{Channels::Zero()};
  Vec3 phase_rad{Vec3::Zero()};
  bool saturated{false};
  std::uint16_t status{0};
  std::array<std::int16_t, kChannels> counts{};
  double table_angle_rad{0.0};
  double table_rate_radps{0.0};
};

/// Simulates the whole recording in time order: from t = 0 to the last segment's end. Between
/// segments (the gaps) the table ramps linearly to the next segment's rate, already on the
/// next segment's mount and tilt.
void simulate_table(const TestPlan& plan, const TableTruth& truth, const TableSimOptions& options,
                    const std::function<void(const SimulatedSample&)>& sink);

/// The recording as candump -l text (sample frames, and encoder frames when asked).
std::string simulate_recording(const TestPlan& plan, const TableTruth& truth,
                               const TableSimOptions& options);

/// The segment statistics straight from the simulation, without the CAN log (fast path for
/// studies; the same numbers read_recording() builds from simulate_recording()'s text).
std::vector<SegmentStatistics> simulate_statistics(const TestPlan& plan, const TableTruth& truth,
                                                   const TableSimOptions& options);

/// Simulates once (without saturated samples) and keeps the samples, so that the statistics can
/// be rebuilt at any rates: what calibrate() is given to fit the table rates from the data.
StatisticsAtRates simulated_statistics_source(const TestPlan& plan, const TableTruth& truth,
                                              const TableSimOptions& options);

/// The truth as TOML (what `gyroless-cal simulate` writes next to the recording).
std::string format_truth(const TableTruth& truth, const TestPlan& plan);

}  // namespace gyroless::calibration
