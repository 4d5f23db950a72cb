// A periodic schedule t0 + k * period whose k-th time is computed from k, never accumulated
// (adding the period k times drifts by k ulps: 0.01 added three times is 0.030000000000000002,
// which put the health frame of t = 0.03 one sample late). A time within a billionth of a
// period before a grid time counts as on it.
#pragma once

#include <cmath>

namespace gyroless {

class PeriodGrid {
 public:
  explicit PeriodGrid(double period_s) noexcept : period_(period_s) {}

  /// The grid starts at t0: the first time due is t0 itself.
  void start(double t0) noexcept {
    t0_ = t0;
    k_ = 0;
    started_ = true;
  }
  bool started() const noexcept { return started_; }
  /// Whether the next grid time has come at t (always, before start()).
  bool due(double t) const noexcept { return !started_ || t >= next() - kSlack * period_; }
  /// After an event at t (on or after a due time): the next grid time strictly after t
  /// (periods without an event are skipped). Starts the grid at t if it was not started.
  void advance(double t) noexcept {
    if (!started_) start(t);
    const double k = std::floor((t - t0_) / period_ + kSlack) + 1.0;
    if (k > k_) k_ = k;
  }
  double next() const noexcept { return t0_ + k_ * period_; }
  double period() const noexcept { return period_; }

 private:
  static constexpr double kSlack = 1e-9;
  double period_;
  double t0_{0.0};
  double k_{0.0};
  bool started_{false};
};

}  // namespace gyroless
