#include "gyroless/pipeline/calibrations.hpp"

#include "gyroless/calibration/calibration_file.hpp"
#include "gyroless/fileio/read.hpp"

#include <sys/stat.h>

#include <exception>
#include <string>

namespace gyroless {

std::vector<ConfigDiagnostic> apply_calibrations(Config& config) {
  std::vector<ConfigDiagnostic> problems;
  std::vector<ClusterConfig> updated = config.clusters;
  for (std::size_t i = 0; i < updated.size(); ++i) {
    ClusterConfig& c = updated[i];
    if (c.calibration_file.empty()) continue;
    ConfigDiagnostic d;
    d.file = config.source;
    // Where the `calibration` key is: FILE:LINE:COLUMN (the [[cluster]] header if unknown).
    d.line = c.calibration_line > 0 ? c.calibration_line : c.line;
    d.column = c.calibration_line > 0 ? c.calibration_column : 0;
    d.key_path = "cluster[" + std::to_string(i) + "].calibration";
    if (struct stat info {}; ::stat(c.calibration_file.c_str(), &info) == 0) {
      if (const std::string why = fileio::permission_warning(info); !why.empty()) {
        ConfigDiagnostic w = d;
        w.message = std::string("cluster ") + std::to_string(c.id) + ": calibration file " +
                    c.calibration_file.string() + " is " + why;
        config.warnings.push_back(std::move(w));
      }
    }
    try {
      const calibration::ClusterCalibration cal =
          calibration::load_calibration(c.calibration_file, c.id);
      c.correction = cal.sensor_correction();
      c.calibrated_sensor = cal.residual_uncertainty(config.estimator.sensor);
      c.geometry = cal.corrected_geometry(c.geometry);
    } catch (const calibration::CalibrationError& e) {
      d.message = std::string("cluster ") + std::to_string(c.id) + ": calibration rejected: " +
                  e.what();
      problems.push_back(std::move(d));
    } catch (const std::exception& e) {
      d.message = std::string("cluster ") + std::to_string(c.id) + ": calibration " +
                  c.calibration_file.string() + ": " + e.what();
      problems.push_back(std::move(d));
    }
  }
  if (problems.empty()) config.clusters = std::move(updated);
  return problems;
}

std::size_t calibrated_clusters(const Config& config) noexcept {
  std::size_t n = 0;
  for (const auto& c : config.clusters) n += c.correction ? 1U : 0U;
  return n;
}

}  // namespace gyroless
