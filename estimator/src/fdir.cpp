// Sensor-level fault detection, isolation and recovery inside one cluster, around ML / GLS
// (docs/estimators.md, "Sensor faults").
//
// Every sample is first fitted without the sensors currently kept out (isolated, stuck,
// latched) and without the channels the frame's status bits exclude. Healthy data cost one
// comparison more: the fit's chi^2 against the threshold of the single-axis test (no sensor's
// statistic can exceed the whole chi^2). Above it, every sensor in the fit gets its
// deleted-residual statistic (fdir_tests.hpp); the failing sensor that has failed most often
// lately (then the largest statistic) is the candidate, as one axis when its other two axes
// are consistent, else as the whole sensor. The sample is refitted without it and the refit
// is taken when it is consistent (chi^2 below its threshold at its own degrees of freedom):
// one bad sample costs that sensor that sample only. A sensor that is the candidate in
// isolate_failures of the last isolate_window samples is isolated; it is readmitted after
// readmit_samples consecutive samples in which it agrees with the fit of the others, and
// latched out after latch_after isolations. Stuck outputs are caught apart from the residuals.
#include "fdir_tests.hpp"
#include "internal.hpp"
#include "static_share.hpp"

#include "gyroless/core/chi2.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>

namespace gyroless {

const char* to_string(FdirEvent::Kind k) noexcept {
  switch (k) {
    case FdirEvent::Kind::kIsolated: return "isolated";
    case FdirEvent::Kind::kStuck: return "stuck";
    case FdirEvent::Kind::kReadmitted: return "readmitted";
    case FdirEvent::Kind::kLatched: return "latched out";
    case FdirEvent::Kind::kStatusExcluded: return "excluded by the frame's status";
    case FdirEvent::Kind::kStatusCleared: return "no longer excluded by the frame's status";
  }
  return "?";
}

namespace detail {

class FdirEstimator final : public ClusterEstimator {
 public:
  FdirEstimator(Method m, const ClusterGeometry& g, const EstimatorOptions& o)
      : method_(m),
        g_(g),
        o_(o),
        error_aware_(m == Method::kGLS),
        share_(o.static_refresh_samples, g.spacing_m.minCoeff(),
               std::sqrt(o.sensor.uncorrelated_variance())) {
    const FdirOptions& f = o.fdir;
    // false_alarm 0: no outlier tests (status bits and stuck outputs only).
    const auto threshold = [&f](int k) {
      return f.false_alarm > 0.0 ? chi2_threshold(k, f.false_alarm)
                                 : std::numeric_limits<double>::infinity();
    };
    axis_threshold_ = threshold(1);
    sensor_threshold_ = threshold(3);
    rest_threshold_ = threshold(2);
    for (int k = 1; k <= kChannels - 9; ++k) consistent_[static_cast<std::size_t>(k)] = threshold(k);
    for (int k = 1; k <= 3; ++k) readmit_[static_cast<std::size_t>(k)] = chi2_threshold(k, 1e-3);
    window_mask_ = static_cast<std::uint32_t>((std::uint64_t{1} << std::clamp(f.isolate_window, 1, 32)) - 1u);
    stuck_change_ = 6.0 * std::sqrt(o.sensor.white_variance());
  }

  Method method() const noexcept override { return method_; }
  void reset() noexcept override {
    have_prior_ = false;
    share_.reset();
    any_status_out_ = false;
    any_history_ = false;
    for (Sensor& s : sensors_) s = Sensor{};
    n_events_ = 0;
  }
  std::span<const FdirEvent> events() const noexcept override {
    return {events_.data(), n_events_};
  }
  std::uint32_t isolated_channels() const noexcept override { return kept_out(); }

  Estimate update(const ClusterSample& s, const Vec3* hint) noexcept override {
    n_events_ = 0;
    note_status(s);
    const double age = s.t - prior_t_;
    const bool use_prior = error_aware_ && have_prior_ && age > 0.0 && age <= kPriorMaxAge;
    MlRequest req;
    req.hint = hint;
    req.prior = use_prior ? &prior_ : nullptr;
    req.excluded = kept_out() | s.excluded_channels;
    // GLS's static part: carried from a recent exact one where it may be (static_share.hpp).
    int slot = -1;
    req.share = &share_;
    req.static_slot = &slot;
    // A masked fit starts from a recent fit's rate (the direct start uses every sensor).
    Vec3 start = Vec3::Zero();
    if (req.excluded != 0) {
      if (have_prior_ && age > 0.0 && age <= kPriorMaxAge) {
        start = prior_.tail<3>();
      } else {
        MlRequest direct{hint, req.prior, 0, nullptr};
        direct.static_part = false;  // only its rate is wanted
        start = estimate_ml_masked(g_, s, o_, error_aware_, direct, nullptr, nullptr).w;
      }
      req.start = &start;
    }
    FitInfo info;
    Vec9 fitted;
    Estimate e = estimate_ml_masked(g_, s, o_, error_aware_, req, &fitted, &info);
    std::uint32_t failed = 0;  // sensors that were this sample's candidate
    std::uint32_t mask = req.excluded;
    SensorTests tests;
    bool have_tests = false;
    if (e.usable() && e.dof >= 1 && e.chi2 > axis_threshold_) {
      tests = sensor_tests(g_, s, o_.sensor, error_aware_, mask, info.theta);
      have_tests = tests.ok;
      if (have_tests) {
        const Candidate c = candidate(tests, mask);
        if (c.sensor >= 0) {
          // Refit without it; take the refit only when it explains the rest.
          MlRequest again = req;
          again.excluded = mask | (c.axes << (3 * c.sensor));
          const Vec3 w0 = e.w;
          again.start = &w0;
          int again_slot = -1;
          again.static_slot = &again_slot;
          FitInfo info2;
          Vec9 fitted2;
          const Estimate e2 = estimate_ml_masked(g_, s, o_, error_aware_, again, &fitted2, &info2);
          if (e2.usable() && e2.dof >= 1 &&
              e2.chi2 <= consistent_[static_cast<std::size_t>(e2.dof)]) {
            e = e2;
            info = info2;
            fitted = fitted2;
            mask = again.excluded;
            slot = again_slot;
            failed |= 1u << c.sensor;
            candidate_axes_[static_cast<std::size_t>(c.sensor)] = c.axes;
            candidate_stat_[static_cast<std::size_t>(c.sensor)] = c.statistic;
            have_tests = false;  // they were for the fit before the exclusion
          }
        }
      }
    }
    if (o_.static_covariance && error_aware_) share_.finish(slot, s.phase_rad, fitted, e);
    have_prior_ = e.usable();
    if (have_prior_) {
      prior_ = fitted;
      prior_t_ = s.t;
    }
    if (e.usable()) {
      track_stuck(s, info, mask);
      if (kept_out() != 0) {
        if (!have_tests) tests = sensor_tests(g_, s, o_.sensor, error_aware_, mask, info.theta);
        if (tests.ok) track_readmission(s, tests);
      }
    }
    track_failures(s.t, failed);
    return e;
  }

 private:
  static constexpr double kPriorMaxAge = 0.005;  // as GlsEstimator
  static constexpr std::size_t kMaxEvents = 32;

  enum class Mode : std::uint8_t { kIn, kIsolated, kStuck, kLatched };
  struct Sensor {
    Mode mode{Mode::kIn};
    std::uint32_t axes{0};        // axes kept out (mode != kIn)
    std::uint32_t history{0};     // bit k: was the candidate k samples ago
    int consistent{0};            // consecutive consistent samples while out
    int isolations{0};
    int stuck_run{0};
    bool have_last{false};
    Vec3 last_y{Vec3::Zero()};
    Vec3 last_prediction{Vec3::Zero()};
    bool status_out{false};
  };
  struct Candidate {
    int sensor{-1};
    std::uint32_t axes{0};
    double statistic{0.0};
  };

  std::uint32_t kept_out() const noexcept {
    std::uint32_t m = 0;
    for (int i = 0; i < kSensors; ++i) {
      const Sensor& s = sensors_[static_cast<std::size_t>(i)];
      if (s.mode != Mode::kIn) m |= s.axes << (3 * i);
    }
    return m;
  }

  void event(FdirEvent::Kind k, int sensor, std::uint32_t axes, double t, double stat) noexcept {
    if (n_events_ >= kMaxEvents) return;
    events_[n_events_++] = FdirEvent{k, static_cast<std::uint8_t>(sensor),
                                     static_cast<std::uint8_t>(axes), t, stat};
  }

  void note_status(const ClusterSample& s) noexcept {
    if (s.excluded_channels == 0 && !any_status_out_) return;  // the healthy case
    any_status_out_ = s.excluded_channels != 0;
    for (int i = 0; i < kSensors; ++i) {
      Sensor& x = sensors_[static_cast<std::size_t>(i)];
      const std::uint32_t axes = (s.excluded_channels >> (3 * i)) & 7u;
      if ((axes != 0) == x.status_out) continue;
      x.status_out = axes != 0;
      event(x.status_out ? FdirEvent::Kind::kStatusExcluded : FdirEvent::Kind::kStatusCleared, i,
            axes != 0 ? axes : 7u, s.t, 0.0);
    }
  }

  /// The failing sensor to exclude from this sample: failing = its sensor test above the
  /// sensor threshold or an axis test above the axis threshold; among those, the one that
  /// failed most often in the window, then the largest statistic. One axis when the sensor's
  /// other axes are consistent once it is removed (or only the axis test fails).
  Candidate candidate(const SensorTests& t, std::uint32_t mask) const noexcept {
    Candidate best;
    int best_count = -1;
    for (int i = 0; i < kSensors; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      if (((mask >> (3 * i)) & 7u) != 0) continue;  // already (partly) out
      Eigen::Index a = 0;
      const double worst_axis = t.axis[ui].maxCoeff(&a);
      const bool sensor_fails = t.triad[ui] > sensor_threshold_;
      if (!sensor_fails && !(worst_axis > axis_threshold_)) continue;
      Candidate c;
      c.sensor = i;
      if (!sensor_fails || t.triad[ui] - worst_axis <= rest_threshold_) {
        c.axes = 1u << a;
        c.statistic = worst_axis;
      } else {
        c.axes = 7u;
        c.statistic = t.triad[ui];
      }
      const int count = std::popcount(sensors_[ui].history & window_mask_);
      if (count > best_count || (count == best_count && c.statistic > best.statistic)) {
        best = c;
        best_count = count;
      }
    }
    return best;
  }

  void track_failures(double t, std::uint32_t failed) noexcept {
    if (failed == 0 && !any_history_) return;  // the healthy case
    const FdirOptions& f = o_.fdir;
    any_history_ = false;
    for (int i = 0; i < kSensors; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      Sensor& x = sensors_[ui];
      x.history = ((x.history << 1) | ((failed >> i) & 1u)) & window_mask_;
      any_history_ = any_history_ || x.history != 0;
      if (x.mode != Mode::kIn || (failed & (1u << i)) == 0) continue;
      if (std::popcount(x.history & window_mask_) < f.isolate_failures) continue;
      x.axes = candidate_axes_[ui];
      x.history = 0;
      x.consistent = 0;
      ++x.isolations;
      const bool latch = f.latch_after > 0 && x.isolations >= f.latch_after;
      x.mode = latch ? Mode::kLatched : Mode::kIsolated;
      event(latch ? FdirEvent::Kind::kLatched : FdirEvent::Kind::kIsolated, i, x.axes, t,
            candidate_stat_[ui]);
    }
  }

  void track_stuck(const ClusterSample& s, const FitInfo& info, std::uint32_t mask) noexcept {
    const FdirOptions& f = o_.fdir;
    for (int i = 0; i < kSensors; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      Sensor& x = sensors_[ui];
      const Vec3 y = sensor_of(s.y, i);
      const Vec3 pred = info.prediction.segment<3>(3 * i);
      const bool same = x.have_last && y == x.last_y;
      if (x.mode == Mode::kStuck) {
        x.stuck_run = same ? 1 : 0;  // while out: does it move again?
      } else if (!same) {
        x.stuck_run = 0;  // the healthy case: one comparison
      } else if (x.mode == Mode::kIn && ((mask >> (3 * i)) & 7u) == 0) {
        const bool should_change = (pred - x.last_prediction).cwiseAbs().maxCoeff() > stuck_change_;
        x.stuck_run = should_change ? x.stuck_run + 1 : 0;
        if (f.stuck_samples > 0 && x.stuck_run >= f.stuck_samples) {
          x.mode = Mode::kStuck;
          x.axes = 7u;
          x.consistent = 0;
          x.stuck_run = 1;
          ++x.isolations;
          const bool latch = f.latch_after > 0 && x.isolations >= f.latch_after;
          if (latch) x.mode = Mode::kLatched;
          event(latch ? FdirEvent::Kind::kLatched : FdirEvent::Kind::kStuck, i, 7u, s.t, 0.0);
        }
      }
      x.have_last = true;
      x.last_y = y;
      x.last_prediction = pred;
    }
  }

  void track_readmission(const ClusterSample& s, const SensorTests& t) noexcept {
    const FdirOptions& f = o_.fdir;
    for (int i = 0; i < kSensors; ++i) {
      const auto ui = static_cast<std::size_t>(i);
      Sensor& x = sensors_[ui];
      if (x.mode != Mode::kIsolated && x.mode != Mode::kStuck) continue;
      const auto axes = static_cast<std::size_t>(std::popcount(x.axes));
      // Consistent with the others; a stuck sensor must also move again.
      const bool ok = t.triad[ui] <= readmit_[axes] && !(x.mode == Mode::kStuck && x.stuck_run > 0);
      x.consistent = ok ? x.consistent + 1 : 0;
      if (x.consistent >= f.readmit_samples) {
        x.mode = Mode::kIn;
        x.consistent = 0;
        x.stuck_run = 0;
        event(FdirEvent::Kind::kReadmitted, i, x.axes, s.t, t.triad[ui]);
        x.axes = 0;
      }
    }
  }

  Method method_;
  ClusterGeometry g_;
  EstimatorOptions o_;
  bool error_aware_;
  double axis_threshold_{0}, sensor_threshold_{0}, rest_threshold_{0}, stuck_change_{0};
  std::array<double, kChannels - 9 + 1> consistent_{};
  std::array<double, 4> readmit_{};
  std::uint32_t window_mask_{0xFF};
  std::array<Sensor, kSensors> sensors_{};
  std::array<std::uint32_t, kSensors> candidate_axes_{};
  std::array<double, kSensors> candidate_stat_{};
  Vec9 prior_{Vec9::Zero()};
  StaticShare share_;
  double prior_t_{0.0};
  bool have_prior_{false};
  bool any_status_out_{false};  // some sensor excluded by the last frame's status
  bool any_history_{false};     // some sensor was a candidate within the window
  std::array<FdirEvent, kMaxEvents> events_{};
  std::size_t n_events_{0};
};

std::unique_ptr<ClusterEstimator> make_fdir_estimator(Method m, const ClusterGeometry& g,
                                                      const EstimatorOptions& o) {
  return std::make_unique<FdirEstimator>(m, g, o);
}

}  // namespace detail
}  // namespace gyroless
