// Helpers of the calibration's acceptance tests (fit_test.cpp, real_table_test.cpp): the
// standard plan as a file, the normalised errors of a fit against its truth, the limits.
#pragma once

#include "gyroless/calibration/calibration.hpp"
#include "gyroless/calibration/simulate.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace gyroless::calibration::test {

#ifdef GYROLESS_CAL_LIGHT
constexpr bool kLight = true;
#else
constexpr bool kLight = false;
#endif

inline const sim::ErrorModel kPaper = sim::ErrorModel::with(
    sim::ErrorSwitches::paper().with(sim::ErrorSource::kBias));

/// The standard plan written out and parsed back (so segments carry real file lines).
inline TestPlan make_plan(double segment_s, std::uint16_t id = 1, int mounts = 3,
                   double tilt = kPi / 2.0, std::vector<double> rates = {12.0, 25.0}) {
  StandardPlanOptions o;
  o.cluster_id = id;
  o.segment_s = segment_s;
  o.mounts = mounts;
  o.tilt_rad = tilt;
  o.rates_radps = std::move(rates);
  return parse_plan_text(format_plan(standard_plan(o)), "plan.toml");
}

/// Normalised errors (estimate - truth) / sigma of every reported sensor parameter.
struct Errors {
  std::vector<double> z;                      // all kinds together
  double max_scale_err{0}, max_cross_err{0}, max_mis_err{0}, max_bias_err{0};
  double max_scale_sigma{0}, max_cross_sigma{0}, max_mis_sigma{0}, max_bias_sigma{0};
  double max_abs_z{0};
};

inline Errors compare(const CalibrationResult& r, const TableTruth& t) {
  Errors e;
  auto add = [&](double est, double truth, double sigma, double& max_err, double& max_sigma) {
    const double z = (est - truth) / sigma;
    e.z.push_back(z);
    e.max_abs_z = std::max(e.max_abs_z, std::abs(z));
    max_err = std::max(max_err, std::abs(est - truth));
    max_sigma = std::max(max_sigma, sigma);
  };
  const int pr[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  for (std::size_t i = 0; i < kSensors; ++i) {
    const SensorCalibration& c = r.sensors[i];
    const Mat3& T = t.sensitivity[i];
    const Vec3 mis = vee(T);
    for (int a = 0; a < 3; ++a) {
      add(c.scale_factor[a], T(a, a), c.scale_factor_sigma[a], e.max_scale_err, e.max_scale_sigma);
      add(c.cross_axis[a], 0.5 * (T(pr[a][0], pr[a][1]) + T(pr[a][1], pr[a][0])),
          c.cross_axis_sigma[a], e.max_cross_err, e.max_cross_sigma);
      add(c.misalignment_rad[a], mis[a], c.misalignment_sigma_rad[a], e.max_mis_err,
          e.max_mis_sigma);
      add(c.bias_mps2[a], t.bias_mps2[i][a], c.bias_sigma_mps2[a], e.max_bias_err,
          e.max_bias_sigma);
    }
  }
  double dummy = 0;
  for (int j = 0; j < 3; ++j)
    add(r.vibration_factor[j], t.vibration_factor[j], r.vibration_factor_sigma[j], dummy, dummy);
  return e;
}

// Precision the issue asks for.
constexpr double kScaleLimit = 5e-4;   // 0.05 %
constexpr double kAngleLimit = 5e-4;   // 0.5 mrad
constexpr double kBiasLimit = 1e-3 * kStandardGravity;  // 1 mg

}  // namespace gyroless::calibration::test
