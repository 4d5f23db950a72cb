// gyroless estimators: one cluster sample (or a window of them) -> rate, angular acceleration.
// Pure computation: no I/O, no allocation and no exceptions on the per-sample path.
// Derivations: docs/estimators.md and ../shared/docs/equations.md.
#pragma once

#include "gyroless/core/cluster.hpp"
#include "gyroless/core/sensor_model.hpp"
#include "gyroless/estimator/estimate.hpp"

#include <array>
#include <memory>
#include <optional>
#include <span>
#include <string_view>

namespace gyroless {

enum class Method {
  kFixedOnly,   // Costello & Jitpraphai: fixed sensors only, rate up to a global sign
  kMerhav,      // Merhav: cos-weighted integral over one vibration period (eqs 25-27)
  kClosedForm,  // Costello & Webb: eqs 41-46 (eqs 50-52 at omega t = k pi)
  kML,          // maximum likelihood, white noise, all 21 channels (equations.md s. 11)
  kGLS,         // ML with the error-aware covariance of eq 47 (equations.md s. 11)
};

/// Every method and its configuration name, in documentation order (one table for the whole
/// product: config, logs and reports all use these names).
inline constexpr std::array<Method, 5> kAllMethods = {Method::kFixedOnly, Method::kMerhav,
                                                      Method::kClosedForm, Method::kML, Method::kGLS};
inline constexpr std::array<std::string_view, 5> kMethodNames = {"fixed-only", "merhav",
                                                                 "closed-form", "ml", "gls"};
std::optional<Method> parse_method(std::string_view name) noexcept;  // "fixed-only", "merhav", ...
const char* to_string(Method m) noexcept;

/// Largest Merhav window (samples per vibration period) the estimator keeps.
inline constexpr int kMaxMerhavWindow = 512;

/// One cluster sample as the estimator sees it.
struct ClusterSample {
  double t{0.0};                 // sample time (s)
  Channels y{Channels::Zero()};  // 21 outputs, m/s^2, cluster frame
  Vec3 phase_rad{Vec3::Zero()};  // vibration drive phase theta_j at the sampling instant
  /// Channels the sample itself says are unusable (bit 3 * sensor + axis): a saturated or
  /// self-test-faulted sensor in the frame's status, a count at the ADC rail. The estimator
  /// leaves them out where it can (docs/estimators.md, "Sensor faults").
  std::uint32_t excluded_channels{0};
};

/// Sensor-level fault detection, isolation and recovery inside a cluster (docs/estimators.md,
/// "Sensor faults"; the [fdir] table). Off in a default-constructed EstimatorOptions; the
/// configuration turns it on by default.
struct FdirOptions {
  bool enabled{false};
  /// Probability that the outlier test of one healthy sensor fires on one sample: the level
  /// of the per-sensor tests (chi^2 with 3 degrees of freedom for a sensor, 1 for an axis).
  /// 0: no outlier tests (the frames' status bits and stuck outputs only).
  double false_alarm{1e-7};
  /// A sensor that fails (is the sample's best-explaining faulty sensor) in `isolate_failures`
  /// of the last `isolate_window` samples is isolated: kept out of every sample until it is
  /// readmitted. A single failure excludes it from that sample only.
  int isolate_failures{3};
  int isolate_window{8};
  /// An isolated sensor whose output agrees with the fit of the others (its prediction test,
  /// chi^2 with 3 degrees of freedom, below its 1e-3 point) for this many consecutive samples
  /// is readmitted.
  int readmit_samples{200};
  /// After this many isolations a sensor stays out for good (latched); 0 = never latched.
  int latch_after{3};
  /// A sensor whose three outputs repeat exactly for this many consecutive samples while the
  /// fitted model says they should change by more than 6 noise sigmas is stuck: isolated.
  int stuck_samples{8};
};

/// A change of a sensor's state, for the log (ClusterEstimator::events()).
struct FdirEvent {
  enum class Kind : std::uint8_t {
    kIsolated,       // failed the outlier test repeatedly (or at once when gross): kept out
    kStuck,          // its outputs stopped changing where the model says they change: kept out
    kReadmitted,     // consistent again for readmit_samples: used again
    kLatched,        // isolated latch_after times: kept out for good
    kStatusExcluded, // the frames' status bits exclude it (saturated / self-test fault)
    kStatusCleared,  // ... no longer
  };
  Kind kind{Kind::kIsolated};
  std::uint8_t sensor{0};     // 0..6 (F0 F1 F2 F3 V1 V2 V3)
  std::uint8_t axes{7};       // bit a: axis a (7: the whole sensor)
  double t{0.0};              // sample time (s)
  double statistic{0.0};      // the test statistic that decided (chi^2), 0 where none
};
const char* to_string(FdirEvent::Kind k) noexcept;

struct EstimatorOptions {
  SensorUncertainty sensor;            // what the weights and covariances assume
  int max_iterations{8};               // Newton iteration limit (ML/GLS)
  /// GLS: how many times the weights are re-evaluated at the fitted model h(theta) after the
  /// first pass, which weights at the measurements. Weights taken from the measurements are
  /// correlated with their own errors and bias the spin rate (-0.09 rad/s at the paper's error
  /// levels, 15 standard errors, and common to every cluster so fusion cannot average it
  /// away); one reweighting at h(theta) removes it (docs/estimators.md).
  int gls_reweights{1};
  /// Log-likelihood ratio between +w and -w below which the sign is called ambiguous
  /// (ML/GLS). 4.5 ~ a 3-sigma decision.
  double sign_llr_threshold{4.5};
  /// Closed form: |sin(theta)| above which the sample is flagged off phase lock, and |cos|
  /// below which no rate is produced.
  double closed_form_max_sin{0.1};
  double closed_form_min_cos{0.05};
  /// Merhav: samples per vibration period; 0 = infer from the phase advance between samples.
  int merhav_window{0};
  /// chi^2/dof above which an ML/GLS fit is flagged kFlagPoorFit.
  double poor_fit_ratio{25.0};
  /// ML / GLS: compute Estimate::cov_static, the share of the covariance that the sensors'
  /// static errors make. The filter needs it to tell them from noise; without the filter it is
  /// not used, so it is off by default and then costs nothing (cov_static stays zero).
  bool static_covariance{false};
  /// GLS over a stream (make_estimator): the static part is computed exactly on one sample in
  /// this many at each vibration phase (sooner when the state moved), and on the others the
  /// exact sample's white part is carried: cov_static = cov - white (docs/estimators.md §7,
  /// "Static and white errors"). 1: exact on every sample.
  int static_refresh_samples{16};
  FdirOptions fdir;
};

/// A per-cluster estimator. Stateless methods ignore history; Merhav keeps its window.
/// update() never allocates and never throws.
class ClusterEstimator {
 public:
  virtual ~ClusterEstimator() = default;
  /// hint: a previous rate (cluster frame) used only to choose the sign where the data cannot.
  virtual Estimate update(const ClusterSample& sample, const Vec3* hint) noexcept = 0;
  virtual void reset() noexcept = 0;
  virtual Method method() const noexcept = 0;
  /// The fault-state changes of the last update() (FDIR), oldest first; valid until the next
  /// update() or reset(). Empty without FDIR.
  virtual std::span<const FdirEvent> events() const noexcept { return {}; }
  /// Channels currently kept out by FDIR (isolated, stuck, latched), bit 3 * sensor + axis.
  virtual std::uint32_t isolated_channels() const noexcept { return 0; }
};

std::unique_ptr<ClusterEstimator> make_estimator(Method method, const ClusterGeometry& geometry,
                                                 const EstimatorOptions& options);

// Stateless single-sample forms (the per-cluster estimators wrap these).
Estimate estimate_fixed_only(const ClusterGeometry& g, const ClusterSample& s,
                             const EstimatorOptions& o, const Vec3* hint) noexcept;
Estimate estimate_closed_form(const ClusterGeometry& g, const ClusterSample& s,
                              const EstimatorOptions& o, const Vec3* hint) noexcept;
/// ML (error_aware = false) or GLS (error_aware = true).
Estimate estimate_ml(const ClusterGeometry& g, const ClusterSample& s, const EstimatorOptions& o,
                     bool error_aware, const Vec3* hint) noexcept;

/// Cramer-Rao bound of (w, alpha) for one sample at the true state, f0 marginalised
/// (equations.md s. 12). With error_aware, the effective-covariance bound. excluded_channels
/// (bit 3 * sensor + axis) leaves channels out: the bound of an estimator that cannot use
/// them (a sensor isolated by FDIR). Non-finite where the rest does not determine the state.
Mat6 cramer_rao_bound(const ClusterGeometry& g, const Vec3& phase, const Vec3& f0, const Vec3& w,
                      const Vec3& alpha, const SensorUncertainty& u, bool error_aware,
                      std::uint32_t excluded_channels = 0) noexcept;

}  // namespace gyroless
