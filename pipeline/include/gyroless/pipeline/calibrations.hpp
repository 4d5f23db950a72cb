// Applying the clusters' spin-table calibration files (docs/calibration.md) to a configuration.
#pragma once

#include "gyroless/config/config.hpp"

#include <vector>

namespace gyroless {

/// For every cluster whose [[cluster]] table names `calibration = "FILE"`: reads and checks the
/// file (gyroless::calibration::load_calibration: format version, cluster id, every key finite,
/// an invertible sensitivity), then fills the cluster's
///   correction         raw outputs -> corrected specific force (S_i^-1 (y_i - b_i)),
///   calibrated_sensor  the uncertainty left after calibration (what its GLS weights assume),
///   geometry           the vibration amplitudes scaled by the calibrated n*omega factors.
/// Returns one diagnostic per bad file, naming the configuration line of the cluster and the
/// calibration file's own "file:line: reason". The configuration is changed only when every
/// file is good: on any problem it is left exactly as it was (the daemon then keeps running
/// with the previous configuration on SIGHUP, or refuses to start).
std::vector<ConfigDiagnostic> apply_calibrations(Config& config);

/// The number of calibrated clusters in `config` (clusters with a correction).
std::size_t calibrated_clusters(const Config& config) noexcept;

}  // namespace gyroless
