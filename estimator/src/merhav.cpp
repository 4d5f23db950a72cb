// Merhav's integrating estimator (eqs 24-27; equations.md s.3-4).
//
// For vibrator j and cross axis k, d_jk(t) = (y_Vj - y_Fj)_k = M_kj (n_j s_j - L_j)
//   + 2 n_j om_j c_j (w x e_j)_k. Over one full period with w and alpha constant,
//   sum_t c_j d_jk = 2 n_j om_j (w x e_j)_k sum_t c_j^2, because sum c = sum c s = 0.
// So (w x e_j)_k = sum c d / (2 n om sum c^2). For N uniform samples per period sum c^2 = N/2 and
// this is exactly the paper's p = 1/(n om N) sum cos d (the quadrature is exact for N >= 3).
// Each rate comes from two channels (e.g. p from V2 z and -V3 y) and is their mean. A constant
// bias cancels exactly. The estimate belongs to the cos^2-weighted mean time of the window.
// alpha is the window mean of vee(M) from the fixed sensors (eqs 44-46).
#include "internal.hpp"
#include "static_share.hpp"

#include <algorithm>
#include <cmath>

namespace gyroless {

namespace {

constexpr int kMaxWindow = kMaxMerhavWindow;

double wrap_positive(double a) noexcept {
  a = std::fmod(a, 2.0 * kPi);
  return a < 0.0 ? a + 2.0 * kPi : a;
}

class MerhavEstimator final : public ClusterEstimator {
 public:
  MerhavEstimator(const ClusterGeometry& g, const EstimatorOptions& o) : g_(g), o_(o) {
    buf_ = std::make_unique<std::array<ClusterSample, kMaxWindow>>();
    if (o.merhav_window > 0) window_ = std::min(o.merhav_window, kMaxWindow);
  }

  Method method() const noexcept override { return Method::kMerhav; }

  void reset() noexcept override {
    count_ = 0;
    head_ = 0;
    step_.setZero();
    if (o_.merhav_window <= 0) window_ = 0;
  }

  Estimate update(const ClusterSample& s, const Vec3* /*hint*/) noexcept override {
    if (!detail::plausible(s)) return detail::invalid_estimate(s.t, kFlagInvalidInput);
    // A window averages every channel over one period: a sample with a sensor excluded
    // (status bits) cannot be part of one. The window starts again after it.
    if (s.excluded_channels != 0) {
      reset();
      return detail::invalid_estimate(s.t, kFlagNoRate | kFlagSensorIsolated);
    }
    if (count_ > 0) {
      const ClusterSample& prev = at(count_ - 1);
      const Vec3 step = (s.phase_rad - prev.phase_rad).unaryExpr(&wrap_positive);
      if (count_ == 1 && o_.merhav_window <= 0) {
        // Infer the window (samples per period) from the phase advance.
        const double n = 2.0 * kPi / step.x();
        window_ = static_cast<int>(std::lround(n));
        step_ = step;
        // Unusable: not an integer number of samples per period, fewer than 3, or vibrators
        // at different frequencies (one window cannot span a full period of each).
        if (window_ < 3 || window_ > kMaxWindow || std::abs(n - window_) > 1e-3 * n ||
            (step.array() - step.x()).abs().maxCoeff() > 1e-6) {
          window_ = 0;
        }
      } else if (count_ >= 2 && (step - step_).cwiseAbs().maxCoeff() > 1e-6) {
        reset();  // a gap or a phase jump: the window no longer spans one clean period
      }
      if (count_ == 1) step_ = step;
    }
    push(s);
    if (window_ == 0 && count_ >= 2) return detail::invalid_estimate(s.t, kFlagNoRate);
    if (window_ == 0 || count_ < window_) return detail::invalid_estimate(s.t, kFlagWarmingUp);
    return estimate();
  }

 private:
  const ClusterSample& at(int i) const noexcept {  // i-th oldest retained sample
    const int start = (head_ - count_ + kMaxWindow) % kMaxWindow;
    return (*buf_)[static_cast<std::size_t>((start + i) % kMaxWindow)];
  }
  void push(const ClusterSample& s) noexcept {
    (*buf_)[static_cast<std::size_t>(head_)] = s;
    head_ = (head_ + 1) % kMaxWindow;
    count_ = std::min(count_ + 1, kMaxWindow);
  }

  Estimate estimate() const noexcept {
    const int first = count_ - window_;
    const Vec3 om = g_.omega();
    // u(j, k) = (w x e_j)_k
    Mat3 num = Mat3::Zero();
    Vec3 c2 = Vec3::Zero();
    Vec3 tw = Vec3::Zero();
    Mat3 m_sum = Mat3::Zero();
    Channels y_mean = Channels::Zero();
    for (int i = first; i < count_; ++i) {
      const ClusterSample& s = at(i);
      for (int j = 0; j < 3; ++j) {
        const double c = std::cos(s.phase_rad[j]);
        const Vec3 d = sensor_of(s.y, vibrating_sensor(j)) - sensor_of(s.y, fixed_sensor(j));
        num.row(j) += c * d.transpose();
        c2[j] += c * c;
        tw[j] += c * c * s.t;
      }
      m_sum += detail::fixed_sensor_matrix(g_, s.y);
      y_mean += s.y;
    }
    const double nwin = static_cast<double>(window_);
    y_mean /= nwin;
    Mat3 u;
    Vec3 scale;
    for (int j = 0; j < 3; ++j) {
      scale[j] = 1.0 / (2.0 * g_.amplitude_m[j] * om[j] * c2[j]);
      u.row(j) = num.row(j) * scale[j];
    }
    Estimate e;
    e.t = (tw.array() / c2.array()).mean();
    e.w = Vec3(0.5 * (u(1, 2) - u(2, 1)), 0.5 * (u(2, 0) - u(0, 2)), 0.5 * (u(0, 1) - u(1, 0)));
    e.alpha = vee(m_sum / nwin);

    // Covariance. White noise: var = 2 sigma^2 scale^2 sum c^2 (V and F channels). The static
    // errors mostly cancel (a constant and the sin-modulated leak of n om^2 sin both vanish in
    // sum c), except where they act on the cos-modulated Coriolis signal itself: the channel's
    // own scale factor (S u_jk) and the cross-axis leak of the vibrator's other Coriolis
    // component (C u_jk'), e.g. 1 % of the spin rate into the pitch channel.
    const SensorUncertainty& su = o_.sensor;
    const double s2 = su.scale_sigma * su.scale_sigma;
    const double cx2 = su.cross_axis_sigma * su.cross_axis_sigma;
    Mat3 var_u;
    for (int j = 0; j < 3; ++j)
      for (int kk = 0; kk < 3; ++kk) {
        if (kk == j) {  // the along-axis channel carries no rate
          var_u(j, kk) = 0.0;
          continue;
        }
        const int other = 3 - j - kk;  // the vibrator's other cross axis
        var_u(j, kk) = 2.0 * su.white_variance() * scale[j] * scale[j] * c2[j] +
                       s2 * u(j, kk) * u(j, kk) + cx2 * u(j, other) * u(j, other);
      }
    e.cov.setZero();
    e.cov(0, 0) = 0.25 * (var_u(1, 2) + var_u(2, 1));
    e.cov(1, 1) = 0.25 * (var_u(2, 0) + var_u(0, 2));
    e.cov(2, 2) = 0.25 * (var_u(0, 1) + var_u(1, 0));
    Eigen::Matrix<double, 6, kChannels> k = Eigen::Matrix<double, 6, kChannels>::Zero();
    const Eigen::Matrix<double, 9, kChannels> km = detail::fixed_sensor_matrix_map(g_);
    for (int i = 0; i < 3; ++i) {
      const int a = (i + 1) % 3;
      const int b = (i + 2) % 3;
      k.row(3 + i) = 0.5 * (km.row(detail::vec_index(b, a)) - km.row(detail::vec_index(a, b)));
    }
    e.cov.bottomRightCorner<3, 3>() =
        detail::propagate<6>(k, y_mean, su, 1.0 / nwin).bottomRightCorner<3, 3>();
    e.flags = kFlagNone;
    e.quality = Quality::kGood;
    return e;
  }

  ClusterGeometry g_;
  EstimatorOptions o_;
  std::unique_ptr<std::array<ClusterSample, kMaxWindow>> buf_;
  int window_{0};
  int count_{0};
  int head_{0};
  Vec3 step_{Vec3::Zero()};
};

/// Single-sample methods behind the common interface.
class StatelessEstimator final : public ClusterEstimator {
 public:
  StatelessEstimator(Method m, const ClusterGeometry& g, const EstimatorOptions& o)
      : m_(m), g_(g), o_(o) {}
  Method method() const noexcept override { return m_; }
  void reset() noexcept override {}
  Estimate update(const ClusterSample& s, const Vec3* hint) noexcept override {
    switch (m_) {
      case Method::kFixedOnly: return estimate_fixed_only(g_, s, o_, hint);
      case Method::kClosedForm: return estimate_closed_form(g_, s, o_, hint);
      case Method::kML: return estimate_ml(g_, s, o_, false, hint);
      case Method::kGLS: return estimate_ml(g_, s, o_, true, hint);
      case Method::kMerhav: break;
    }
    return detail::invalid_estimate(s.t, kFlagInvalidInput);
  }

 private:
  Method m_;
  ClusterGeometry g_;
  EstimatorOptions o_;
};

}  // namespace

/// GLS over a stream: each sample is weighted with the previous sample's fitted model (at this
/// sample's vibration phase), which costs one pass instead of two and keeps the weights
/// independent of this sample's errors. A prior older than kPriorMaxAge (a gap, or the first
/// sample) falls back to the two-pass form.
class GlsEstimator final : public ClusterEstimator {
 public:
  GlsEstimator(const ClusterGeometry& g, const EstimatorOptions& o)
      : g_(g),
        o_(o),
        share_(o.static_refresh_samples, g.spacing_m.minCoeff(),
               std::sqrt(o.sensor.uncorrelated_variance())) {}
  Method method() const noexcept override { return Method::kGLS; }
  void reset() noexcept override {
    have_prior_ = false;
    share_.reset();
  }
  Estimate update(const ClusterSample& s, const Vec3* hint) noexcept override {
    const double age = s.t - prior_t_;
    const bool use = have_prior_ && age > 0.0 && age <= kPriorMaxAge;
    detail::MlRequest req;
    req.hint = hint;
    req.prior = use ? &prior_ : nullptr;
    // The static part: carried from a recent exact one where it may be (static_share.hpp).
    int slot = -1;
    req.share = &share_;
    req.static_slot = &slot;
    detail::Vec9 fitted;
    Estimate e = detail::estimate_ml_masked(g_, s, o_, true, req, &fitted, nullptr);
    if (o_.static_covariance) share_.finish(slot, s.phase_rad, fitted, e);
    have_prior_ = e.usable();
    if (have_prior_) {
      prior_ = fitted;
      prior_t_ = s.t;
    }
    return e;
  }

 private:
  static constexpr double kPriorMaxAge = 0.005;  // s: 10 samples at 2 kHz
  ClusterGeometry g_;
  EstimatorOptions o_;
  detail::StaticShare share_;
  detail::Vec9 prior_{detail::Vec9::Zero()};
  double prior_t_{0.0};
  bool have_prior_{false};
};

std::unique_ptr<ClusterEstimator> make_estimator(Method method, const ClusterGeometry& geometry,
                                                 const EstimatorOptions& options) {
  // Fault detection and isolation need the residuals of a fit: ML and GLS. The other methods
  // take the frames' status exclusions where their formulas allow (docs/estimators.md).
  if (options.fdir.enabled && (method == Method::kML || method == Method::kGLS)) {
    return detail::make_fdir_estimator(method, geometry, options);
  }
  if (method == Method::kMerhav) return std::make_unique<MerhavEstimator>(geometry, options);
  if (method == Method::kGLS) return std::make_unique<GlsEstimator>(geometry, options);
  return std::make_unique<StatelessEstimator>(method, geometry, options);
}

}  // namespace gyroless
