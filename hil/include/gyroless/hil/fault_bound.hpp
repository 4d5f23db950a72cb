// The accuracy an ideal estimator reaches while a sensor fault lasts: the Cramer-Rao bound of
// the fused rate with the faulty sensor's three rows removed (docs/hil.md, "Fault scenarios").
// `gyroless-hil simulate` accumulates it over the flight and writes 1.5 x it into expect.toml.
#pragma once

#include "gyroless/core/types.hpp"
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/hil/fault.hpp"
#include "gyroless/sim/cluster_layout.hpp"
#include "gyroless/sim/trajectory.hpp"

#include <cstddef>
#include <optional>
#include <span>

namespace gyroless::hil {

/// Mean over the samples of [from, to) of the information-fused rate CRB (body axes), every
/// cluster at its own state, the faulty cluster without the faulty sensor.
class FaultBound {
 public:
  FaultBound(std::span<const sim::SimCluster> clusters, std::size_t fault_index,
             const FaultOptions& fault, const SensorUncertainty& u, double from_s, double to_s);
  void add(const sim::BodyState& b);
  /// RMS bound of (p, q, r), rad/s; nullopt without samples in the window or where the
  /// remaining sensors do not determine the rate.
  std::optional<Vec3> rms() const;

 private:
  std::span<const sim::SimCluster> clusters_;
  std::size_t fault_index_;
  std::uint32_t excluded_;
  SensorUncertainty u_;
  double from_s_, to_s_;
  Vec3 sum_var_{Vec3::Zero()};
  std::size_t n_{0};
  bool determined_{true};
};

}  // namespace gyroless::hil
