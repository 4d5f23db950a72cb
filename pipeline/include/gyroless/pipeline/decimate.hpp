// Output decimation ([can] output_every): one published estimate per N fused estimates, their
// average. No allocation, no exceptions.
//
// Of the N estimates, the usable ones (quality good or degraded) are averaged: t, w and alpha
// are their means and the covariance is the mean of their covariances. That is the covariance
// of the mean when the errors of consecutive estimates are fully correlated, an upper bound
// otherwise: the output never claims the 1/N noise reduction that only independent errors
// would give. The flags are the OR of all N; the quality is the worst of the usable ones, and
// degraded when some of the N were invalid; clusters is the smallest count. With no usable
// estimate among the N, the output is invalid (the last estimate's time, the OR of the flags).
// N = 1 passes every estimate through unchanged.
#pragma once

#include "gyroless/estimator/estimate.hpp"

namespace gyroless {

class EstimateAverager {
 public:
  /// every >= 1 (values below are taken as 1).
  explicit EstimateAverager(int every) noexcept : every_(every < 1 ? 1 : every) {}

  /// Adds one estimate; returns the average once `every` have been added since the last
  /// output (valid until the next add() / reset()), otherwise nullptr.
  const Estimate* add(const Estimate& e) noexcept;
  /// Drops the partial group.
  void reset() noexcept;

  int every() const noexcept { return every_; }
  int pending() const noexcept { return count_; }

 private:
  int every_;
  int count_{0};
  int usable_{0};
  Estimate sum_;
  std::uint32_t flags_{0};
  Quality worst_{Quality::kGood};
  int clusters_{0};
  double last_t_{0.0};
  Estimate out_;
};

}  // namespace gyroless
