// The calibration's model check (docs/calibration.md, "Model check"): what the fit leaves in
// each (segment, sensor, axis) on the segment's basis, against that channel's own noise.
#pragma once

#include "gyroless/calibration/calibration.hpp"

#include <array>
#include <cstddef>
#include <vector>

namespace gyroless::calibration {

/// One (segment, sensor) block after the fit, in whitened units (the plan's noise = 1).
struct BlockResidual {
  std::size_t segment{0};
  int sensor{0};
  std::size_t samples{0};
  int rank{0};                                 // basis rows in r per axis
  Vec3 perp{Vec3::Zero()};                     // sum of squares outside the basis, per axis
  std::array<double, 3 * kMaxBasis> r{};       // residual on the basis rows, axis-major
};

/// Per (sensor, axis) over every segment and per (segment, sensor) over its axes: the sum of
/// the basis residuals^2 divided by the channel's noise variance measured outside the basis
/// (perp / (samples - rank)), against chi^2 with as many dof as rows, at level / tests each.
/// The global sum, less the fit's parameters, is ModelCheck::harmonic_chi2 / harmonic_dof.
ModelCheck check_model(const TestPlan& plan, const std::vector<BlockResidual>& blocks,
                       std::size_t parameters, double level);

}  // namespace gyroless::calibration
