// One pass of the calibration fit, in its parts (solver.cpp runs them): the whitened blocks of
// the statistics (fit_blocks.cpp), the parameters and their initial values (fit_start.cpp),
// the parameters' tangent coordinates by name (fit_columns.cpp), the observability check
// (fit_observability.cpp) and the result with its sigmas (fit_results.cpp). Internal to
// gyroless::calibration.
#pragma once

#include "block_model.hpp"

#include "gyroless/calibration/calibration.hpp"

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace ceres {
class Problem;
}  // namespace ceres

namespace gyroless::calibration::fit {

[[noreturn]] inline void fail(CalibrationError::Kind k, const std::string& s) { throw CalibrationError(k, s); }

/// Every parameter of the fit, in the storage Ceres works on.
struct Params {
  std::array<std::array<double, 9>, kSensors> s{};
  std::array<std::array<double, 3>, kSensors> b{};
  std::array<double, 3> k{1.0, 1.0, 1.0};
  std::vector<std::array<double, 4>> q;   // x y z w (Eigen storage)
  std::vector<std::array<double, 3>> o;
  std::vector<double> theta;
  std::vector<double> rate;               // per segment (held: the statistics' rate)
  std::array<double, 3> spacing{};        // D_x, D_y, D_z: F0 -> F_j (V_j's centre at D_j / 2)
  std::vector<double> tilt;               // per group of segments with the same planned tilt
};

inline Mat3 s_matrix(const Params& p, int i) { return full_s(p.s[static_cast<std::size_t>(i)].data()); }

/// Which parameters the plan lets the fit move: the plan alone decides.
struct Layout {
  std::vector<bool> held;       // per segment: its angle is held (the first of its mount)
  std::vector<bool> fit_rate;   // per segment: its rate is fitted (rotating, tilted axis)
  std::vector<std::size_t> tilt_group;  // per segment: its group of equal planned tilts
  std::vector<double> group_tilt;       // per group: the planned tilt
  std::vector<bool> fit_tilt;           // per group: its tilt is fitted
};
Layout layout_of(const TestPlan& plan);

/// One (segment, sensor) block per sensor of each segment, whitened by the channels' noise
/// sigma (m/s^2). Throws CalibrationError (data) for a segment with too few samples.
std::vector<BlockData> whitened_blocks(const TestPlan& plan, const std::vector<SegmentStatistics>& data,
                                       double sigma);

/// The initial values: the nominal sensors and the plan's mounts and angles, refined on a grid
/// with the fixed sensors (a mount's rotation about the table axis, each segment's angle); or
/// `warm`, a previous pass's solution, at the rates the statistics were rebuilt at.
Params initial_values(const TestPlan& plan, const std::vector<SegmentStatistics>& data,
                      const std::vector<BlockData>& blocks, const Layout& layout, const Params* warm);

/// Parameter naming in the tangent space, and advice for an unobservable one.
struct Column {
  std::string name;
  std::string advice;
};
/// The variable parameter blocks in a fixed order (the covariance's and the results' order),
/// with the names of their tangent coordinates.
struct Columns {
  std::vector<double*> blocks;
  std::vector<Column> names;
};
Columns columns_of(const TestPlan& plan, Params& p, const Layout& layout);

/// Throws CalibrationError (unobservable) where the fit's information over `columns` has a null
/// space, naming the parameters it involves and what would fix the plan; `when` says at which
/// values ("at the initial values", "at the solution").
void check_observable(ceres::Problem& problem, const Columns& columns, const TestPlan& plan,
                      const SolveOptions& options, const char* when);

/// One fit of the statistics as they are (rates linearised about the statistics' rates).
struct PassOutput {
  CalibrationResult result;
  Params params;
  double reach{0.0};  // max over fitted segments of |rate - statistics' rate| * half length
  std::size_t reach_segment{0};
};

using Covariance = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
/// The fitted values and their sigmas (from C, the covariance in the order of columns_of) into
/// pass.result: sensors, vibration factors, spacing, tilts, mounts and segments; and the pass's
/// reach (how far a fitted rate moved from the statistics').
void fill_results(const TestPlan& plan, const std::vector<SegmentStatistics>& data, const Layout& layout,
                  const Covariance& c, PassOutput& pass);

}  // namespace gyroless::calibration::fit
