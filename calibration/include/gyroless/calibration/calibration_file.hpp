// The per-cluster calibration file (TOML, format_version 1; docs/calibration.md, "Outputs"),
// and what the daemon needs from it: correct(), the corrected geometry and the uncertainty GLS
// should assume after calibration.
#pragma once

#include "gyroless/calibration/calibration.hpp"
#include "gyroless/core/cluster.hpp"
#include "gyroless/core/correction.hpp"
#include "gyroless/core/sensor_model.hpp"

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

namespace gyroless::calibration {

inline constexpr int kCalibrationFormatVersion = 1;

struct ClusterCalibration {
  int format_version{kCalibrationFormatVersion};
  std::uint16_t cluster_id{0};
  std::array<Mat3, kSensors> sensitivity{};          // S_i
  std::array<Mat3, kSensors> sensitivity_inverse{};  // S_i^-1, precomputed at load
  std::array<Vec3, kSensors> bias_mps2{};
  std::array<Vec3, kSensors> scale_factor_sigma{};
  std::array<Vec3, kSensors> cross_axis_sigma{};
  std::array<Vec3, kSensors> misalignment_sigma_rad{};
  std::array<Vec3, kSensors> bias_sigma_mps2{};
  Vec3 vibration_factor{Vec3::Ones()};
  Vec3 vibration_factor_sigma{Vec3::Zero()};
  std::optional<Vec3> spacing_m;        // fitted D_j ([geometry]); nullopt: the configured ones
  Vec3 spacing_sigma_m{Vec3::Zero()};
  std::string recording_sha256;
  std::string created_utc;

  /// Raw m/s^2 -> corrected specific force estimate, per sensor a = S^-1 (y - b). No allocation.
  void correct(Channels& y) const noexcept;
  /// The same correction as a plain value (what a configured cluster carries).
  SensorCorrection sensor_correction() const noexcept;
  /// The nominal geometry with each vibration amplitude scaled by its calibrated
  /// amplitude x frequency factor (the Coriolis term is proportional to n omega), and the
  /// fitted spacings D_j where the file has them.
  ClusterGeometry corrected_geometry(const ClusterGeometry& nominal) const noexcept;
  /// What GLS should assume after calibration: scale and cross-axis sigmas from the fit's
  /// 1 sigma (rms over the sensors; cross-axis includes the misalignment), the bias sigma from
  /// the fit, noise and ADC step unchanged.
  SensorUncertainty residual_uncertainty(const SensorUncertainty& raw) const noexcept;
};

/// Builds the in-memory calibration from a fit (what load_calibration returns for its file).
ClusterCalibration to_cluster_calibration(const CalibrationResult& r,
                                          const std::string& recording_sha256,
                                          const std::string& created_utc);

struct CalibrationFileInfo {
  std::string recording;         // the recording's file name
  std::string recording_sha256;
  std::string plan;              // the plan file
  std::string plan_sha256;
  std::string created_utc;       // "2026-12-14T22:00:00Z"
  std::string tool_version;
};

/// The calibration file's text: every parameter with its 1 sigma.
std::string format_calibration_file(const CalibrationResult& r, const CalibrationFileInfo& info);

/// Loads and checks a calibration file. Throws CalibrationError (kInput: cannot open; kFile:
/// "file:line: reason" for a wrong cluster id, an unsupported format_version, a missing or
/// non-finite key, a singular sensitivity matrix).
ClusterCalibration load_calibration(const std::filesystem::path& file,
                                    std::uint16_t expected_cluster_id);
ClusterCalibration load_calibration_text(const std::string& text, const std::string& name,
                                         std::uint16_t expected_cluster_id);

/// Current UTC time as "YYYY-MM-DDTHH:MM:SSZ".
std::string utc_now();

}  // namespace gyroless::calibration
