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
};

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
/// (equations.md s. 12). With error_aware, the effective-covariance bound.
Mat6 cramer_rao_bound(const ClusterGeometry& g, const Vec3& phase, const Vec3& f0, const Vec3& w,
                      const Vec3& alpha, const SensorUncertainty& u, bool error_aware) noexcept;

}  // namespace gyroless
