// One pass of the calibration fit and the passes to convergence (docs/calibration.md): the
// Ceres problem over the whitened blocks, the solve, the model check and the covariance. Every
// AutoDiff residual is instantiated in this one translation unit (they compile slowly); the
// pass's other parts are fit_*.cpp (fit_pass.hpp).
#include "gyroless/calibration/calibration.hpp"

#include "fit_pass.hpp"
#include "model_check.hpp"

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <optional>

namespace gyroless::calibration {
namespace {

using namespace fit;  // the pass's parts

class Progress final : public ceres::IterationCallback {
 public:
  explicit Progress(const std::function<void(int, double, double)>& f) : f_(f) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (f_) f_(s.iteration, s.cost, s.gradient_max_norm);
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const std::function<void(int, double, double)>& f_;
};

PassOutput fit_pass(const TestPlan& plan, const std::vector<SegmentStatistics>& data,
                    const SolveOptions& options, const Params* warm) {
  PassOutput pass;
  CalibrationResult& out = pass.result;
  out.cluster_id = plan.cluster_id;
  const double lsb = plan.adc.range_v / std::ldexp(1.0, plan.adc.bits) /
                     (plan.adc.sensitivity_v_per_g / kStandardGravity);
  const double sigma = std::sqrt(plan.noise_mps2 * plan.noise_mps2 + lsb * lsb / 12.0);
  const std::vector<BlockData> blocks = whitened_blocks(plan, data, sigma);
  const Layout layout = layout_of(plan);
  pass.params = initial_values(plan, data, blocks, layout, warm);
  Params& p = pass.params;
  const std::size_t nm = plan.mounts.size();
  const std::size_t ns = plan.segments.size();

  // ---- problem --------------------------------------------------------------------------
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  std::vector<ceres::ResidualBlockId> ids(blocks.size());
  for (std::size_t bi = 0; bi < blocks.size(); ++bi) {
    const BlockData& d = blocks[bi];
    const std::size_t s = d.segment;
    const std::size_t m = plan.segments[s].mount;
    const auto i = static_cast<std::size_t>(d.sensor);
    const double dims = 3.0 * d.rank;
    const double a2 = dims + options.huber_sigmas * std::sqrt(2.0 * dims);
    ceres::LossFunction* loss = new ceres::HuberLoss(std::sqrt(a2));
    if (d.sensor < 4) {
      ids[bi] = problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<FixedCost, kResiduals, 9, 3, 4, 3, 1, 1, 3, 1>(
              new FixedCost{&d}),
          loss, p.s[i].data(), p.b[i].data(), p.q[m].data(), p.o[m].data(), &p.theta[s],
          &p.rate[s], p.spacing.data(), &p.tilt[layout.tilt_group[s]]);
    } else {
      ids[bi] = problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<VibratingCost, kResiduals, 9, 3, 4, 3, 1, 1, 3, 1, 1>(
              new VibratingCost{&d}),
          loss, p.s[i].data(), p.b[i].data(), p.q[m].data(), p.o[m].data(), &p.theta[s],
          &p.rate[s], p.spacing.data(), &p.tilt[layout.tilt_group[s]], &p.k[i - 4]);
    }
  }
  std::size_t encoder_rates = 0;
  for (std::size_t s = 0; s < ns; ++s) {
    if (!layout.fit_rate[s] || !data[s].encoder_rate_radps) continue;
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<EncoderRateCost, 1, 1>(new EncoderRateCost{
            *data[s].encoder_rate_radps, data[s].encoder_rate_sigma_radps}),
        nullptr, &p.rate[s]);
    ++encoder_rates;
  }
  for (std::size_t m = 0; m < nm; ++m) {
    problem.SetManifold(p.q[m].data(), new ceres::EigenQuaternionManifold);
    problem.SetManifold(p.o[m].data(), new ceres::SubsetManifold(3, {2}));
  }
  for (std::size_t s = 0; s < ns; ++s) {
    if (layout.held[s]) problem.SetParameterBlockConstant(&p.theta[s]);
    if (!layout.fit_rate[s]) problem.SetParameterBlockConstant(&p.rate[s]);
  }
  for (std::size_t g = 0; g < layout.group_tilt.size(); ++g)
    if (!layout.fit_tilt[g]) problem.SetParameterBlockConstant(&p.tilt[g]);

  const Columns columns = columns_of(plan, p, layout);
  const auto n = static_cast<Eigen::Index>(columns.names.size());
  out.parameters = columns.names.size();
  check_observable(problem, columns, plan, options, "at the initial values");

  auto channel_rms = [&](ChannelRms& rms) {
    std::array<Vec3, kSensors> ssr;
    ssr.fill(Vec3::Zero());
    std::array<double, kSensors> cnt{};
    double chi2 = 0.0;
    for (std::size_t bi = 0; bi < blocks.size(); ++bi) {
      double cost = 0.0;
      double r[kResiduals];
      problem.EvaluateResidualBlock(ids[bi], false, &cost, r, nullptr);
      const BlockData& d = blocks[bi];
      const auto i = static_cast<std::size_t>(d.sensor);
      for (int ch = 0; ch < 3; ++ch) {
        double s = d.perp[ch];
        for (int k = 0; k < kMaxBasis; ++k) s += r[ch * kMaxBasis + k] * r[ch * kMaxBasis + k];
        ssr[i][ch] += s * sigma * sigma;
        chi2 += s;
      }
      cnt[i] += static_cast<double>(d.samples);
    }
    for (std::size_t i = 0; i < kSensors; ++i)
      rms[i] = cnt[i] > 0.0 ? Vec3((ssr[i] / cnt[i]).cwiseSqrt()) : Vec3::Zero();
    return chi2;
  };
  channel_rms(out.rms_before);

  // ---- solve ----------------------------------------------------------------------------
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  Progress progress(options.progress);
  so.callbacks.push_back(&progress);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  out.iterations = static_cast<int>(summary.iterations.size());
  out.termination = ceres::TerminationTypeToString(summary.termination_type);
  if (!summary.IsSolutionUsable() || summary.termination_type != ceres::CONVERGENCE)
    fail(CalibrationError::Kind::kSolve,
         fmt::format("{}: the fit did not converge ({} after {} iterations: {}); no calibration "
                     "was written", plan.file, out.termination, out.iterations, summary.message));
  check_observable(problem, columns, plan, options, "at the solution");

  std::size_t total_samples = 0;
  for (const SegmentStatistics& st : data) total_samples += st.samples;
  out.samples = total_samples;
  out.chi2 = channel_rms(out.rms_after);
  for (std::size_t s = 0; s < ns; ++s)
    if (layout.fit_rate[s] && data[s].encoder_rate_radps) {
      const double z = (p.rate[s] - *data[s].encoder_rate_radps) / data[s].encoder_rate_sigma_radps;
      out.chi2 += z * z;
    }
  out.dof = static_cast<double>(total_samples) * kChannels + static_cast<double>(encoder_rates) -
            static_cast<double>(n);

  // ---- model check: each block's residual on its basis against its channels' own noise ----
  std::vector<BlockResidual> residuals;
  residuals.reserve(blocks.size());
  for (std::size_t bi = 0; bi < blocks.size(); ++bi) {
    const BlockData& d = blocks[bi];
    BlockResidual br;
    br.segment = d.segment;
    br.sensor = d.sensor;
    br.samples = d.samples;
    br.rank = d.rank;
    br.perp = d.perp;
    double cost = 0.0;
    problem.EvaluateResidualBlock(ids[bi], false, &cost, br.r.data(), nullptr);
    residuals.push_back(br);
  }
  out.model = check_model(plan, residuals, out.parameters, options.model_check_level);
  out.sigma_scale = std::sqrt(std::max(1.0, out.chi2_per_dof())) *
                    std::sqrt(std::max(1.0, out.model.ratio()));
  if (out.model.noise_ratio > 1.1)
    out.warnings.push_back(fmt::format(
        "the channels' noise is {:.3f} x the plan's noise_mps2 ({:.4g} m/s^2): correct the plan; "
        "the sigmas are scaled by {:.3f}",
        out.model.noise_ratio, plan.noise_mps2, out.sigma_scale));
  if (!out.model.failures.empty()) {
    std::string list;
    for (std::size_t f = 0; f < out.model.failures.size() && f < 12; ++f)
      list += "\n    " + out.model.failures[f];
    if (out.model.failures.size() > 12)
      list += fmt::format("\n    ... and {} more", out.model.failures.size() - 12);
    out.warnings.push_back(fmt::format(
        "model check: {} of {} tests fail at level {:.0e} (the residual on the table angle's "
        "harmonics, rate terms and drive phase is more than these channels' noise: a lever arm, "
        "tilt, wobble or vibration the model does not have); harmonic chi2/dof {:.3f} on {:.0f} "
        "dof, the sigmas are scaled by {:.3f}:{}",
        out.model.failures.size(), out.model.tests, options.model_check_level,
        out.model.ratio(), out.model.harmonic_dof, out.sigma_scale, list));
  }

  // ---- covariance -----------------------------------------------------------------------
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance cov(co);
  std::vector<std::pair<const double*, const double*>> pairs;
  std::vector<const double*> cvar(columns.blocks.begin(), columns.blocks.end());
  for (std::size_t a = 0; a < cvar.size(); ++a)
    for (std::size_t b = a; b < cvar.size(); ++b) pairs.emplace_back(cvar[a], cvar[b]);
  if (!cov.Compute(pairs, &problem))
    fail(CalibrationError::Kind::kUnobservable,
         fmt::format("{}: the parameter covariance is singular (rank-deficient fit)", plan.file));
  Covariance C(n, n);
  cov.GetCovarianceMatrixInTangentSpace(cvar, C.data());
  C *= out.sigma_scale * out.sigma_scale;

  fill_results(plan, data, layout, C, pass);
  return pass;
}

}  // namespace

CalibrationResult calibrate(const TestPlan& plan, const std::vector<SegmentStatistics>& data,
                            const SolveOptions& options, const StatisticsAtRates& rebuild) {
  const auto t_start = std::chrono::steady_clock::now();
  if (plan.segments.empty() || data.size() != plan.segments.size())
    fail(CalibrationError::Kind::kData, fmt::format("{}: {} segments in the plan, {} with data",
                                                    plan.file, plan.segments.size(), data.size()));
  // Each pass fits the rates to first order about the statistics' rates; while a correction
  // reaches beyond the linear term's accuracy, the statistics are rebuilt at the fitted rates
  // and the fit restarts from its solution (docs/calibration.md, "Table rates from the data").
  std::vector<SegmentStatistics> rebuilt;
  const std::vector<SegmentStatistics>* cur = &data;
  std::optional<Params> warm;
  int passes = 0;
  int iterations = 0;
  for (;;) {
    PassOutput pass = fit_pass(plan, *cur, options, warm ? &*warm : nullptr);
    ++passes;
    iterations += pass.result.iterations;
    const bool beyond = pass.reach > options.rate_linear_reach_rad;
    if (beyond && rebuild && passes < options.max_passes) {
      rebuilt = rebuild(pass.params.rate);
      if (rebuilt.size() != plan.segments.size())
        fail(CalibrationError::Kind::kData, fmt::format("{}: the rebuilt statistics have {} "
                                                        "segments, the plan {}", plan.file,
                                                        rebuilt.size(), plan.segments.size()));
      cur = &rebuilt;
      warm = std::move(pass.params);
      continue;
    }
    CalibrationResult out = std::move(pass.result);
    out.passes = passes;
    out.iterations = iterations;
    if (beyond)
      out.warnings.push_back(fmt::format(
          "{}: the fitted rate {:.6g} rad/s is {:.3g} rad/s from the rate the statistics were "
          "built at ({}); the first-order rate terms are not exact there{}",
          plan.describe_segment(pass.reach_segment), out.segments[pass.reach_segment].rate_radps,
          out.segments[pass.reach_segment].rate_radps - (*cur)[pass.reach_segment].rate_radps,
          rebuild ? fmt::format("after {} passes", passes) : "no rebuild was possible",
          rebuild ? "" : ": check the plan's rates"));
    for (std::size_t s = 0; s < out.segments.size(); ++s) {
      const SegmentFit& f = out.segments[s];
      if (!f.rate_fitted) continue;
      if (f.encoder_rate_radps) {
        const double sd = std::hypot(f.rate_sigma_radps, f.encoder_rate_sigma_radps);
        if (std::abs(f.rate_radps - *f.encoder_rate_radps) > 4.0 * sd)
          out.warnings.push_back(fmt::format(
              "{}: the data say {:.7g} ± {:.2g} rad/s, the table encoder {:.7g} ± {:.2g} rad/s "
              "({:.1f} sigma apart): check the encoder's scale and the plan's segment times",
              plan.describe_segment(s), f.rate_radps, f.rate_sigma_radps, *f.encoder_rate_radps,
              f.encoder_rate_sigma_radps, std::abs(f.rate_radps - *f.encoder_rate_radps) / sd));
      } else if (std::abs(f.rate_radps - f.planned_rate_radps) >
                 std::max(options.rate_warning_fraction * std::abs(f.planned_rate_radps), 0.01)) {
        out.warnings.push_back(fmt::format(
            "{}: the table turned at {:.7g} ± {:.2g} rad/s, the plan says {:.7g} rad/s ({:+.2f} "
            "%): the fitted rate is used",
            plan.describe_segment(s), f.rate_radps, f.rate_sigma_radps, f.planned_rate_radps,
            100.0 * (f.rate_radps / f.planned_rate_radps - 1.0)));
      }
    }
    if (out.model.ratio() > options.model_error_ratio)
      fail(CalibrationError::Kind::kModel,
           fmt::format("{}: the model does not fit the recording: the residual on the segments' "
                       "harmonics is {:.2f} x these channels' noise (harmonic chi2/dof on {:.0f} "
                       "dof; above {:.1f} nothing is written); the failing channels, worst "
                       "first:{}", plan.file, out.model.ratio(), out.model.harmonic_dof,
                       options.model_error_ratio, [&] {
                         std::string l;
                         for (std::size_t f = 0; f < out.model.failures.size() && f < 12; ++f)
                           l += "\n    " + out.model.failures[f];
                         return l;
                       }()));
    out.solve_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
    return out;
  }
}

}  // namespace gyroless::calibration
