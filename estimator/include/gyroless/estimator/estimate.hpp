// What every estimator returns: rate, angular acceleration, covariance and quality.
#pragma once

#include "gyroless/core/types.hpp"

#include <cstdint>
#include <string>

namespace gyroless {

/// Quality flags (bit set). Stable values: they go on the wire and into RATES.csv.
enum EstimateFlag : std::uint32_t {
  kFlagNone = 0,
  kFlagSignAmbiguous = 1u << 0,   // global sign of w not determined by the data (fixed-only, cos ~ 0)
  kFlagSignFromHint = 1u << 1,    // sign chosen to agree with the caller's hint (continuity)
  kFlagOffPhaseLock = 1u << 2,    // closed form used away from omega t = k pi
  kFlagIllConditioned = 1u << 3,  // information matrix close to singular
  kFlagNotConverged = 1u << 4,    // Gauss-Newton hit its iteration limit
  kFlagWarmingUp = 1u << 5,       // window estimator still filling its window
  kFlagInvalidInput = 1u << 6,    // NaN/Inf or absurd input: no estimate
  kFlagNoRate = 1u << 7,          // the data carry no rate information at this sample
  kFlagDegraded = 1u << 8,        // fused from fewer clusters than configured
  kFlagOutlierRejected = 1u << 9, // fusion rejected at least one cluster
  kFlagPoorFit = 1u << 10,        // chi^2 of the fit far above its degrees of freedom
  kFlagSensorIsolated = 1u << 11, // a sensor (triad or axis) of a contributing cluster was
                                  // excluded from this estimate (FDIR, the frame's status bits)
  kFlagFilterReset = 1u << 12,    // the motion-model filter started again at this estimate (its
                                  // first, after a long gap, or its rate's sign was wrong)
};

enum class Quality : std::uint8_t {
  kGood = 0,      // use it
  kDegraded = 1,  // usable, read the flags
  kInvalid = 2,   // do not use: w/alpha are not an estimate
};

struct Estimate {
  double t{0.0};                    // time the estimate belongs to (s)
  Vec3 w{Vec3::Zero()};             // angular rate (rad/s)
  Vec3 alpha{Vec3::Zero()};         // angular acceleration (rad/s^2)
  Mat6 cov{Mat6::Identity() * 1e12};  // covariance of (w, alpha)
  /// The part of `cov` that the sensors' static errors (scale factor, cross-axis, bias) make:
  /// the same from one sample to the next, so no averaging over time reduces it
  /// (docs/estimators.md, "Static and white errors"). cov - cov_static is the part that is new
  /// at every sample (noise, quantisation). Zero where the estimator does not separate them.
  Mat6 cov_static{Mat6::Zero()};
  /// Whether cov_static was computed exactly for this sample; false where it was carried from a
  /// recent exact one (a GLS stream, docs/estimators.md §7) or there is none. Fusion recomputes
  /// its own static part when an input's is exact, and carries it in between.
  bool static_exact{false};
  /// Whether there is a static part: its variances are not all zero (cheap: the diagonal).
  bool has_static() const noexcept { return !cov_static.diagonal().isZero(0.0); }
  std::uint32_t flags{kFlagNone};
  Quality quality{Quality::kInvalid};
  double chi2{0.0};                 // weighted residual sum of squares (where defined)
  int dof{0};                       // its degrees of freedom
  int iterations{0};                // Gauss-Newton iterations (ML/GLS)
  int clusters{1};                  // clusters that contributed (fusion)
  /// Cluster estimates: the channels left out of this estimate, bit 3 * sensor + axis (FDIR,
  /// status bits). Fused estimates: 0 (the clusters' own say which; kFlagSensorIsolated says
  /// that some were).
  std::uint32_t excluded_channels{0};

  bool usable() const noexcept { return quality != Quality::kInvalid; }
  Vec3 w_sigma() const noexcept { return cov.diagonal().head<3>().cwiseSqrt(); }
  Vec3 alpha_sigma() const noexcept { return cov.diagonal().tail<3>().cwiseSqrt(); }
};

/// "sign-ambiguous|warming-up" etc., for logs and reports.
std::string describe_flags(std::uint32_t flags);
const char* to_string(Quality q) noexcept;

}  // namespace gyroless
