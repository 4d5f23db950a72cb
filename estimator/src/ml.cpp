// Maximum likelihood on all 21 channels of one sample (equations.md s.11-12).
//
// Model, for each sensor i at its position r_i, body-relative velocity v_i and acceleration a~_i:
//   h_i(theta) = f0 + alpha x r_i + w x (w x r_i) + 2 w x v_i + a~_i,  theta = (f0, alpha, w).
// It is exactly linear in 15 parameters (the linear stage):
//   y_i - a~_i = A_i x,  x = (f0, alpha, s, c),  A_i = [ I, -[r_i]x, B(r_i), -2 [v_i]x ],
//   s = (W11, W22, W33, W12, W13, W23) of W2 = w w^T - |w|^2 I, c = w (the Coriolis part).
// For fixed weights W the likelihood therefore factors without approximation:
//   |y - a~ - A x(theta)|^2_W = |y - a~ - A x^|^2_W + |x^ - x(theta)|^2_N,   N = A^T W A,
// and f0, alpha (which map to x one to one) are profiled out by a Schur complement, leaving a
// 3-unknown problem in w alone:
//   q(w) = v(w)^T S v(w) - 2 v(w)^T b_S + const,  v(w) = (s(w), w),
//   S = N_vv - N_vu N_uu^-1 N_uv,  b_S = b_v - N_vu N_uu^-1 b_u.
// Newton on q (the exact ML, not a linearisation; solve_rate) starts from the better of
// w_sym = +-sqrt(lambda_max(P)) u_max (P = W2 - tr(W2)/2 I = w w^T, signed by c) and c itself.
// A is sparse (every row has at most 4 entries: all sensors lie on the cluster axes), so the
// whole estimate costs a few thousand flops. ML weights every channel by the white variance;
// GLS by the error-aware covariance of eq 47, first at the measurements, then re-evaluated at
// h_i(theta) `gls_reweights` times. The global sign is a likelihood-ratio test of w against
// -w: q(-w) - q(w), which only the Coriolis terms make non-zero.
// The pieces, one translation unit: ml_design.hpp (the weights, the sparse design, the normal
// equations), ml_reduced.hpp (the reduced problem, Newton, the covariance),
// ml_static_covariance.hpp (GLS's static share); this file is the fit that strings them.
#include "ml_reduced.hpp"
#include "ml_static_covariance.hpp"
#include "static_share.hpp"

#include <algorithm>
#include <bit>

namespace gyroless {

using namespace detail::ml;

namespace {

void set_weights_at(Weights& wt, const Design& d, const Vec15& x, const SensorUncertainty& u,
                    const SensorKinematics& k, std::uint32_t excluded) noexcept {
  Forces f;
  for_each_prediction(d, x, [&](int i, const Vec3& ax) {
    f.set(i, ax + k.a_rel[static_cast<std::size_t>(i)]);
  });
  set_weights(wt, u, f);
  apply_exclusions(wt, u, &f, excluded);
}

/// The weighted residual sum of squares; with `info`, also each sensor's share and every
/// sensor's model prediction (excluded ones too: their weight is 0, their prediction is not).
double chi_square(const Design& d, const Weights& wt, const Vec15& x, const SensorKinematics& k,
                  detail::FitInfo* info) noexcept {
  double chi2 = 0.0;
  for_each_prediction(d, x, [&](int i, const Vec3& ax) {
    const Vec3 r = d.rhs.segment<3>(3 * i) - ax;
    const double q = r.dot(wt.times(i, r));
    chi2 += q;
    if (info != nullptr) {
      info->chi2_sensor[static_cast<std::size_t>(i)] = q;
      info->prediction.segment<3>(3 * i) = ax + k.a_rel[static_cast<std::size_t>(i)];
    }
  });
  return chi2;
}

}  // namespace

Estimate estimate_ml(const ClusterGeometry& g, const ClusterSample& s, const EstimatorOptions& o,
                     bool error_aware, const Vec3* hint) noexcept {
  return detail::estimate_ml_with_prior(g, s, o, error_aware, hint, nullptr, nullptr);
}

Estimate detail::estimate_ml_with_prior(const ClusterGeometry& g, const ClusterSample& s,
                                        const EstimatorOptions& o, bool error_aware,
                                        const Vec3* hint, const Vec9* prior,
                                        Vec9* fitted) noexcept {
  MlRequest req;
  req.hint = hint;
  req.prior = prior;
  return estimate_ml_masked(g, s, o, error_aware, req, fitted, nullptr);
}

Estimate detail::estimate_ml_masked(const ClusterGeometry& g, const ClusterSample& s,
                                    const EstimatorOptions& o, bool error_aware,
                                    const MlRequest& req, Vec9* fitted, FitInfo* info) noexcept {
  if (!detail::plausible(s)) return detail::invalid_estimate(s.t, kFlagInvalidInput);
  const std::uint32_t excluded = (req.excluded | s.excluded_channels) & kAllChannels;
  const int included = excluded == 0 ? kChannels : kChannels - std::popcount(excluded);
  // f0, alpha and w need at least 9 channels; fewer cannot determine them.
  if (included < 9) return detail::invalid_estimate(s.t, kFlagIllConditioned | kFlagNoRate);
  const SensorKinematics k = sensor_kinematics(g, s.phase_rad);
  const Design d = make_design(k, s.y);

  Weights wt;
  bool weights_from_model = false;
  if (error_aware && req.prior != nullptr) {
    // GLS weights from the model of a recent fit, evaluated at this sample's kinematics: they
    // do not depend on this sample's errors, so one pass is as unbiased as a reweighting.
    Vec15 xp;
    xp.head<6>() = req.prior->head<6>();
    xp.tail<9>() = v_of(req.prior->tail<3>());
    set_weights_at(wt, d, xp, o.sensor, k, excluded);
    weights_from_model = true;
  } else if (error_aware) {
    Forces f;
    for (int i = 0; i < kSensors; ++i) f.set(i, sensor_of(s.y, i));
    set_weights(wt, o.sensor, f);
    apply_exclusions(wt, o.sensor, &f, excluded);
  } else {
    wt.set_isotropic(1.0 / o.sensor.white_variance());
    apply_exclusions(wt, o.sensor, nullptr, excluded);
  }

  Reduced red;
  WSolution sol;
  const int passes = error_aware && !weights_from_model ? 1 + std::max(0, o.gls_reweights) : 1;
  CostPair cost;
  for (int pass = 0; pass < passes; ++pass) {
    if (pass > 0) set_weights_at(wt, d, full_state(red, sol.w), o.sensor, k, excluded);
    reduce(d, wt, red, excluded != 0);
    if (!red.ok) return detail::invalid_estimate(s.t, kFlagIllConditioned | kFlagNoRate);
    // Start from the previous pass, else from the direct solution of this sample's linear
    // stage. (The previous sample's fit is a worse start: its distance to this optimum holds
    // both samples' noise, and it takes 3 Newton iterations where this takes 2.) The direct
    // solution uses every sensor: with some excluded, the caller's start (a recent fit) is
    // used instead.
    const Vec3 w_start =
        pass > 0 ? sol.w
        : req.start != nullptr
            ? *req.start
            : starting_rate(red, k, s.y, weights_from_model ? req.prior : nullptr);
    sol = solve_rate(red, w_start, o.max_iterations);
    cost = reduced_cost_pair(red, sol.w);
    // Newton may settle in the mirrored basin when the start was signed wrongly.
    if (cost.minus < cost.plus) {
      const WSolution alt = solve_rate(red, -sol.w, o.max_iterations);
      const CostPair alt_cost = reduced_cost_pair(red, alt.w);
      if (alt_cost.plus < cost.plus) {
        sol = alt;
        cost = alt_cost;
      }
    }
  }

  std::uint32_t flags = excluded != 0 ? kFlagSensorIsolated : 0u;
  if (sol.singular) {
    // Not even the magnitude is determined (w ~ 0 with no vibrator moving): no rate.
    return detail::invalid_estimate(s.t, flags | kFlagIllConditioned | kFlagNoRate);
  }
  const Vec15 x = full_state(red, sol.w);
  Estimate e;
  e.t = s.t;
  e.alpha = x.segment<3>(3);
  e.w = sol.w;
  e.chi2 = chi_square(d, wt, x, k, info);
  e.dof = included - 9;
  e.iterations = sol.iterations;
  e.excluded_channels = excluded;
  if (!sol.converged) flags |= kFlagNotConverged;
  if (e.chi2 > o.poor_fit_ratio * std::max(e.dof, 1)) flags |= kFlagPoorFit;

  e.cov = reduced_covariance(red, sol);
  if (!e.cov.allFinite() || !e.w.allFinite() || !e.alpha.allFinite()) {
    return detail::invalid_estimate(s.t, flags | kFlagIllConditioned | kFlagNoRate);
  }
  if (o.static_covariance) {
    // ML's weights are isotropic, so its static part is the bias's share of the white variance.
    const double uncorrelated = o.sensor.uncorrelated_variance();
    if (error_aware) {
      if (req.static_part) {
        int slot = -1;
        if (req.share != nullptr) {
          Vec9 theta;
          theta << x.head<6>(), sol.w;
          slot = req.share->find(s.t, s.phase_rad, excluded, theta);
        }
        if (req.static_slot != nullptr) *req.static_slot = slot;
        if (slot < 0) {
          e.cov_static = gls_static_covariance(d, wt, red, e.cov, sol.w_lin, uncorrelated);
          e.static_exact = true;
        }
      }
    } else if (o.sensor.white_variance() > uncorrelated) {
      e.cov_static = e.cov * (1.0 - uncorrelated / o.sensor.white_variance());
      e.static_exact = true;
    }
  }
  const double llr = 0.5 * (cost.minus - cost.plus);
  if (!(llr >= o.sign_llr_threshold) && e.w.squaredNorm() > e.cov.topLeftCorner<3, 3>().trace()) {
    // The data cannot tell w from -w well enough (cos ~ 0 on the vibrators that matter, or a
    // Coriolis signal small against the expected cross-axis leak). The magnitude is still
    // right; the sign follows the hint if there is one, else the better fit, and says so.
    flags |= detail::resolve_ambiguous_sign(e.w, req.hint, true);
  }
  e.flags = flags;
  e.quality = detail::quality_from_flags(flags);
  if (fitted != nullptr) *fitted << x.head<6>(), sol.w;
  if (info != nullptr) {
    info->theta << x.head<6>(), e.w;
    info->dof = e.dof;
  }
  return e;
}

}  // namespace gyroless
