// The calibration fit's observability check: the null space of its information, named by
// parameter, with what would fix the plan (docs/calibration.md, "Observability").
#include "fit_pass.hpp"

#include <ceres/ceres.h>
#include <spdlog/fmt/fmt.h>

#include <Eigen/Eigenvalues>

#include <cmath>
#include <map>

namespace gyroless::calibration::fit {

namespace {

/// J^T J of the residuals (no loss function) over the variable blocks, in their tangent spaces.
Eigen::MatrixXd information(ceres::Problem& problem, const std::vector<double*>& var, Eigen::Index n) {
  ceres::Problem::EvaluateOptions eo;
  eo.parameter_blocks = var;
  eo.apply_loss_function = false;
  ceres::CRSMatrix J;
  problem.Evaluate(eo, nullptr, nullptr, nullptr, &J);
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
  for (int r = 0; r < J.num_rows; ++r) {
    const auto b0 = static_cast<std::size_t>(J.rows[static_cast<std::size_t>(r)]);
    const auto b1 = static_cast<std::size_t>(J.rows[static_cast<std::size_t>(r) + 1]);
    for (std::size_t x = b0; x < b1; ++x)
      for (std::size_t y = b0; y < b1; ++y)
        H(J.cols[x], J.cols[y]) += J.values[x] * J.values[y];
  }
  return H;
}

}  // namespace

void check_observable(ceres::Problem& problem, const Columns& columns, const TestPlan& plan,
                      const SolveOptions& options, const char* when) {
  const std::vector<Column>& cols = columns.names;
  const auto n = static_cast<Eigen::Index>(cols.size());
  const Eigen::MatrixXd H = information(problem, columns.blocks, n);
  Eigen::VectorXd dsc(n);
  for (Eigen::Index c = 0; c < n; ++c) dsc[c] = H(c, c) > 0.0 ? 1.0 / std::sqrt(H(c, c)) : 0.0;
  Eigen::MatrixXd Hs = dsc.asDiagonal() * H * dsc.asDiagonal();
  for (Eigen::Index c = 0; c < n; ++c)
    if (H(c, c) <= 0.0) Hs(c, c) = 0.0;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Hs);
  const double tol = options.null_space_tolerance * static_cast<double>(n);
  std::map<std::string, std::string> found;  // name -> advice
  int nulls = 0;
  for (Eigen::Index k = 0; k < n; ++k) {
    if (eig.eigenvalues()[k] > tol) continue;
    ++nulls;
    const Eigen::VectorXd v = eig.eigenvectors().col(k);
    for (Eigen::Index c = 0; c < n; ++c)
      if (std::abs(v[c]) > 0.1) found[cols[static_cast<std::size_t>(c)].name] = cols[static_cast<std::size_t>(c)].advice;
  }
  if (nulls == 0) return;
  std::string names;
  std::map<std::string, int> advice;
  int listed = 0;
  for (const auto& [name, adv] : found) {
    if (listed++ < 120) names += "\n    " + name;
    ++advice[adv];
  }
  if (found.size() > 120) names += fmt::format("\n    ... and {} more", found.size() - 120);
  std::string fixes;
  for (const auto& [adv, count] : advice) fixes += "\n    " + adv;
  fail(CalibrationError::Kind::kUnobservable,
       fmt::format("{}: the plan leaves {} direction(s) of the {} parameters unobservable "
                   "({}); they involve:{}\n  to fix it:{}",
                   plan.file, nulls, n, when, names, fixes));
}

}  // namespace gyroless::calibration::fit
