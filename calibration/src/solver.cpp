// The Ceres problem: residuals, parameter blocks, manifolds, initialisation, observability and
// covariance. Every AutoDiff residual lives in this one translation unit (it compiles slowly).
#include "gyroless/calibration/calibration.hpp"

#include "model_check.hpp"

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <spdlog/fmt/fmt.h>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <optional>

namespace gyroless::calibration {
namespace {

using Mat5 = Eigen::Matrix<double, kMaxBasis, kMaxBasis>;
using Mat53 = Eigen::Matrix<double, kMaxBasis, 3>;

const char* const kSensorNames[kSensors] = {"F0", "F1", "F2", "F3", "V1", "V2", "V3"};
const char kAxis[3] = {'x', 'y', 'z'};

/// One (segment, sensor) block: whitened r = A beta - c per channel (rows past the rank are 0).
struct BlockData {
  Mat5 a{Mat5::Zero()};
  Mat53 c{Mat53::Zero()};
  int rank{0};
  int basis{kFixedBasis};
  int sensor{0};
  double omega{0.0};      // the rate the statistics were built with (tau terms: the correction)
  double g{kStandardGravity};
  int axis{-1};           // the spacing D_axis the sensor's position is on (-1: F0, the origin)
  double lever{0.0};      // position = lever * D_axis * e_axis (F_j: 1, V_j's centre: 1/2)
  Vec3 e{Vec3::Zero()};   // V: vibration axis
  double n{0.0};          // V: nominal amplitude (m)
  double wv{0.0};         // V: nominal angular frequency (rad/s)
  Vec3 perp{Vec3::Zero()};  // per channel: y^T y / sigma^2 - |c|^2 (the part no model explains)
  std::size_t samples{0};
  std::size_t segment{0};
};

template <typename T>
using V3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using M3 = Eigen::Matrix<T, 3, 3>;

/// Whitened residuals (3 * kMaxBasis, channel-major) of one block. `rate` is the segment's
/// rate; the statistics were built at d.omega, and gravity's first-order change with the rate
/// difference lands on the tau cos / tau sin basis (docs/calibration.md, "Table rates").
template <typename T>
void block_residual(const BlockData& d, const M3<T>& S, const T* b, const T* q, const T* o,
                    const T* theta, const T& rate, const T* spacing, const T& tilt, const T& k,
                    T* res) {
  Eigen::Quaternion<T> qq(q[3], q[0], q[1], q[2]);
  qq.normalize();
  const M3<T> R = qq.toRotationMatrix();  // table <- cluster
  const M3<T> SRt = S * R.transpose();
  const V3<T> w(T(0.0), T(0.0), rate);
  const T delta = rate - T(d.omega);
  V3<T> r0 = V3<T>::Zero();
  if (d.axis >= 0) r0[d.axis] = T(d.lever) * spacing[d.axis];
  const V3<T> pos = V3<T>(o[0], o[1], o[2]) + R * r0;
  const V3<T> cen = w.cross(w.cross(pos));
  const T gs = T(d.g) * sin(tilt);
  const V3<T> gz(T(0.0), T(0.0), T(d.g) * cos(tilt));
  const T c0 = cos(theta[0]);
  const T s0 = sin(theta[0]);
  Eigen::Matrix<T, kMaxBasis, 3> beta;
  beta.setZero();
  beta.row(0) = (SRt * (cen - gz) + V3<T>(b[0], b[1], b[2])).transpose();
  const V3<T> g1 = SRt * V3<T>(gs * c0, -gs * s0, T(0.0));   // on cos(omega tau)
  const V3<T> g2 = SRt * V3<T>(-gs * s0, -gs * c0, T(0.0));  // on sin(omega tau)
  beta.row(1) = g1.transpose();
  beta.row(2) = g2.transpose();
  beta.row(3) = (delta * g2).transpose();   // on tau cos: d/d(omega) of the rows above
  beta.row(4) = (-delta * g1).transpose();  // on tau sin
  if (d.basis == kMaxBasis) {
    const V3<T> e_t = R * d.e.cast<T>();
    const T kn = k * T(d.n);
    beta.row(5) = (SRt * (T(2.0 * d.wv) * kn * w.cross(e_t))).transpose();
    beta.row(6) = (SRt * (kn * w.cross(w.cross(e_t))) - S * d.e.cast<T>() * (kn * T(d.wv * d.wv)))
                      .transpose();
  }
  for (int ch = 0; ch < 3; ++ch) {
    for (int r = 0; r < kMaxBasis; ++r) {
      T acc = T(-d.c(r, ch));
      for (int j = 0; j < d.basis; ++j) acc += T(d.a(r, j)) * beta(j, ch);
      res[ch * kMaxBasis + r] = acc;
    }
  }
}

template <typename T>
M3<T> full_s(const T* p) {
  M3<T> S;
  S << p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8];
  return S;
}

constexpr int kResiduals = 3 * kMaxBasis;

struct FixedCost {
  const BlockData* d;
  template <typename T>
  bool operator()(const T* s, const T* b, const T* q, const T* o, const T* th, const T* w,
                  const T* sp, const T* tilt, T* r) const {
    block_residual(*d, full_s(s), b, q, o, th, w[0], sp, tilt[0], T(1.0), r);
    return true;
  }
};
struct VibratingCost {
  const BlockData* d;
  template <typename T>
  bool operator()(const T* s, const T* b, const T* q, const T* o, const T* th, const T* w,
                  const T* sp, const T* tilt, const T* k, T* r) const {
    block_residual(*d, full_s(s), b, q, o, th, w[0], sp, tilt[0], k[0], r);
    return true;
  }
};
/// The encoder's mean rate over a segment, a measurement of the segment's rate.
struct EncoderRateCost {
  double value;
  double sigma;
  template <typename T>
  bool operator()(const T* w, T* r) const {
    r[0] = (w[0] - T(value)) / T(sigma);
    return true;
  }
};

/// Plain double evaluation of a block's squared residual norm (initialisation grid).
double block_cost(const BlockData& d, const Mat3& S, const double* b, const double* q,
                  const double* o, const double* spacing, double tilt, double theta, double k) {
  double r[kResiduals];
  block_residual(d, S, b, q, o, &theta, d.omega, spacing, tilt, k, r);
  double s = 0.0;
  for (const double x : r) s += x * x;
  return s;
}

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

struct Params {
  std::array<std::array<double, 9>, kSensors> s{};
  std::array<std::array<double, 3>, kSensors> b{};
  std::array<double, 3> k{1.0, 1.0, 1.0};
  std::vector<std::array<double, 4>> q;   // x y z w (Eigen storage)
  std::vector<std::array<double, 3>> o;
  std::vector<double> theta;
  std::vector<double> rate;               // per segment (held: the statistics' rate)
  std::array<double, 3> spacing{};        // D_x, D_y, D_z: F0 -> F_j (V_j's centre at D_j / 2)
  std::vector<double> tilt;               // per group of segments with the same planned tilt
};

Mat3 s_matrix(const Params& p, int i) { return full_s(p.s[static_cast<std::size_t>(i)].data()); }

/// Parameter naming in the tangent space, and advice for an unobservable one.
struct Column {
  std::string name;
  std::string advice;
};

[[noreturn]] void fail(CalibrationError::Kind k, const std::string& s) { throw CalibrationError(k, s); }

/// One fit of the statistics as they are (rates linearised about the statistics' rates).
struct PassOutput {
  CalibrationResult result;
  Params params;
  double reach{0.0};  // max over fitted segments of |rate - statistics' rate| * half length
  std::size_t reach_segment{0};
};

PassOutput fit_pass(const TestPlan& plan, const std::vector<SegmentStatistics>& data,
                    const SolveOptions& options, const Params* warm) {
  PassOutput pass;
  CalibrationResult& out = pass.result;
  out.cluster_id = plan.cluster_id;
  const double lsb = plan.adc.range_v / std::ldexp(1.0, plan.adc.bits) /
                     (plan.adc.sensitivity_v_per_g / kStandardGravity);
  const double sigma = std::sqrt(plan.noise_mps2 * plan.noise_mps2 + lsb * lsb / 12.0);
  const ClusterGeometry& geo = plan.geometry;

  // ---- blocks ---------------------------------------------------------------------------
  std::vector<BlockData> blocks;
  blocks.reserve(data.size() * kSensors);
  for (const SegmentStatistics& st : data) {
    if (st.samples < 10)
      fail(CalibrationError::Kind::kData,
           fmt::format("{} has {} samples: too few to fit", plan.describe_segment(st.segment),
                       st.samples));
    for (int i = 0; i < kSensors; ++i) {
      const SensorStatistics& ss = st.sensors[static_cast<std::size_t>(i)];
      BlockData d;
      d.sensor = i;
      d.segment = st.segment;
      d.samples = st.samples;
      d.basis = ss.basis;
      d.omega = st.rate_radps;
      d.g = plan.local_g_mps2;
      if (i >= 1 && i <= 3) {
        d.axis = i - 1;
        d.lever = 1.0;
      }
      if (i >= 4) {
        const int j = i - 4;
        d.e = Vec3::Unit(j);
        d.axis = j;
        d.lever = 0.5;
        d.n = geo.amplitude_m[j];
        d.wv = 2.0 * kPi * geo.frequency_hz[j];
      }
      const int k = ss.basis;
      Eigen::MatrixXd gram = ss.gram.topLeftCorner(k, k);
      Eigen::MatrixXd moment = ss.moment.topRows(k);
      if (k == kMaxBasis && st.samples > 0) {
        // Phase-locked sampling (sin theta_j ~ 0): the sin basis carries only the phase
        // quantisation. Below 5 % of the noise it is dropped, so it cannot pose as information
        // on k_j (docs/calibration.md, "Sufficient statistics").
        const double rms_sin = std::sqrt(std::max(0.0, gram(6, 6)) / static_cast<double>(st.samples));
        if (d.n * d.wv * d.wv * rms_sin < 0.05 * sigma) {
          gram.row(6).setZero();
          gram.col(6).setZero();
          moment.row(6).setZero();
        }
      }
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(gram);
      const Eigen::VectorXd lam = eig.eigenvalues();
      const double lmax = lam.maxCoeff();
      int row = 0;
      d.perp = ss.sum_sq / (sigma * sigma);
      for (int j = k - 1; j >= 0; --j) {
        if (!(lam[j] > 1e-9 * lmax) || lmax <= 0.0) continue;
        const Eigen::VectorXd v = eig.eigenvectors().col(j);
        const double sl = std::sqrt(lam[j]);
        d.a.row(row).head(k) = (sl / sigma) * v.transpose();
        const Eigen::RowVector3d cm = v.transpose() * moment / (sl * sigma);
        d.c.row(row) = cm;
        d.perp -= cm.transpose().cwiseAbs2();
        ++row;
      }
      d.rank = row;
      blocks.push_back(d);
    }
  }

  // ---- initial values -------------------------------------------------------------------
  Params& p = pass.params;
  for (int i = 0; i < kSensors; ++i) {
    auto& s = p.s[static_cast<std::size_t>(i)];
    s.fill(0.0);
    s[0] = s[4] = s[8] = 1.0;
    p.b[static_cast<std::size_t>(i)].fill(0.0);
  }
  for (int j = 0; j < 3; ++j) p.spacing[static_cast<std::size_t>(j)] = geo.spacing_m[j];
  const std::size_t nm = plan.mounts.size();
  p.q.resize(nm);
  p.o.resize(nm);
  for (std::size_t m = 0; m < nm; ++m) {
    const Eigen::Quaterniond q(plan.mounts[m].table_from_cluster);
    p.q[m] = {q.x(), q.y(), q.z(), q.w()};
    const Vec3& o = plan.mounts[m].offset_m;
    p.o[m] = {o.x(), o.y(), o.z()};
  }
  const std::size_t ns = plan.segments.size();
  p.theta.assign(ns, 0.0);
  p.rate.assign(ns, 0.0);
  std::vector<bool> held(ns, false);
  std::vector<bool> mount_seen(nm, false);
  // A rotating segment's rate is fitted where gravity turns in the cluster frame (tilted axis);
  // elsewhere it is held at the statistics' rate (the encoder's, else the plan's).
  std::vector<bool> fit_rate(ns, false);
  for (std::size_t s = 0; s < ns; ++s) {
    const PlanSegment& ps = plan.segments[s];
    if (data[s].encoder_angle_rad)
      p.theta[s] = *data[s].encoder_angle_rad;
    else if (ps.angle_rad)
      p.theta[s] = *ps.angle_rad;
    p.rate[s] = data[s].rate_radps;
    fit_rate[s] = !ps.is_static() && std::abs(std::sin(ps.tilt_rad)) >= 0.2;
    if (!mount_seen[ps.mount]) {
      held[s] = true;
      mount_seen[ps.mount] = true;
    }
  }
  // The table axis' tilt: one parameter per planned tilt (a table has one axis, however often
  // the cluster is re-mounted), fitted where gravity has both an axial and a turning part.
  std::vector<std::size_t> tilt_group(ns, 0);
  std::vector<double> group_tilt;
  for (std::size_t s = 0; s < ns; ++s) {
    const double t = plan.segments[s].tilt_rad;
    std::size_t g = 0;
    while (g < group_tilt.size() && group_tilt[g] != t) ++g;
    if (g == group_tilt.size()) group_tilt.push_back(t);
    tilt_group[s] = g;
  }
  p.tilt = group_tilt;
  if (warm) {  // a later pass: the previous solution, the rates the statistics were rebuilt at
    p = *warm;
    for (std::size_t s = 0; s < ns; ++s) p.rate[s] = data[s].rate_radps;
  }
  // Grid initialisation with the nominal sensors (fixed sensors only): the mount rotation about
  // the table axis from its held segment, then every other segment's angle.
  const Mat3 I3 = Mat3::Identity();
  const double zero3[3] = {0.0, 0.0, 0.0};
  auto fixed_cost = [&](std::size_t s, const double* q, const double* o, double th) {
    double c = 0.0;
    for (int i = 0; i < 4; ++i)
      c += block_cost(blocks[s * kSensors + static_cast<std::size_t>(i)], I3, zero3, q, o,
                      p.spacing.data(), p.tilt[tilt_group[s]], th, 1.0);
    return c;
  };
  constexpr int kGrid = 72;
  for (std::size_t m = 0; m < nm && !warm; ++m) {
    std::size_t hs = ns;
    for (std::size_t s = 0; s < ns; ++s)
      if (held[s] && plan.segments[s].mount == m) hs = s;
    if (hs == ns || std::abs(std::sin(plan.segments[hs].tilt_rad)) < 0.2) continue;
    const Mat3 r_nom = plan.mounts[m].table_from_cluster;
    double best = HUGE_VAL;
    std::array<double, 4> best_q = p.q[m];
    for (int k = 0; k < kGrid; ++k) {
      const double psi = 2.0 * kPi * k / kGrid;
      const Eigen::Quaterniond q(Eigen::AngleAxisd(psi, Vec3::UnitZ()).toRotationMatrix() * r_nom);
      const std::array<double, 4> qa = {q.x(), q.y(), q.z(), q.w()};
      const double c = fixed_cost(hs, qa.data(), p.o[m].data(), p.theta[hs]);
      if (c < best) {
        best = c;
        best_q = qa;
      }
    }
    p.q[m] = best_q;
  }
  for (std::size_t s = 0; s < ns; ++s) {
    const PlanSegment& ps = plan.segments[s];
    if (warm || held[s] || data[s].encoder_angle_rad || std::abs(std::sin(ps.tilt_rad)) < 0.2)
      continue;
    double best = HUGE_VAL;
    double best_th = p.theta[s];
    for (int k = 0; k < kGrid; ++k) {
      const double th = 2.0 * kPi * k / kGrid;
      const double c = fixed_cost(s, p.q[ps.mount].data(), p.o[ps.mount].data(), th);
      if (c < best) {
        best = c;
        best_th = th;
      }
    }
    p.theta[s] = best_th;
  }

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
          &p.rate[s], p.spacing.data(), &p.tilt[tilt_group[s]]);
    } else {
      ids[bi] = problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<VibratingCost, kResiduals, 9, 3, 4, 3, 1, 1, 3, 1, 1>(
              new VibratingCost{&d}),
          loss, p.s[i].data(), p.b[i].data(), p.q[m].data(), p.o[m].data(), &p.theta[s],
          &p.rate[s], p.spacing.data(), &p.tilt[tilt_group[s]], &p.k[i - 4]);
    }
  }
  std::size_t encoder_rates = 0;
  for (std::size_t s = 0; s < ns; ++s) {
    if (!fit_rate[s] || !data[s].encoder_rate_radps) continue;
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
    if (held[s]) problem.SetParameterBlockConstant(&p.theta[s]);
    if (!fit_rate[s]) problem.SetParameterBlockConstant(&p.rate[s]);
  }
  std::vector<bool> fit_tilt(group_tilt.size());
  for (std::size_t g = 0; g < group_tilt.size(); ++g) {
    fit_tilt[g] = std::abs(std::sin(group_tilt[g])) >= 0.2;
    if (!fit_tilt[g]) problem.SetParameterBlockConstant(&p.tilt[g]);
  }

  // Variable blocks in a fixed order, with the names of their tangent coordinates.
  std::vector<double*> var;
  std::vector<Column> cols;
  for (int i = 0; i < kSensors; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    var.push_back(p.s[ui].data());
    const std::string nm_i = kSensorNames[i];
    auto col_advice = [&](int c) {
      return fmt::format("add a mount that puts the cluster {} axis across the table axis, "
                         "with the axis horizontal or tilted", kAxis[c]);
    };
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        cols.push_back({fmt::format("{} sensitivity S[{}{}]", nm_i, kAxis[r], kAxis[c]),
                        col_advice(c)});
    var.push_back(p.b[ui].data());
    for (int a = 0; a < 3; ++a)
      cols.push_back({fmt::format("{} bias {}", nm_i, kAxis[a]),
                      "add static positions at more table angles (gravity both ways on "
                      "every axis)"});
  }
  for (int j = 0; j < 3; ++j) {
    var.push_back(&p.k[static_cast<std::size_t>(j)]);
    cols.push_back({fmt::format("V{} vibration amplitude x frequency", j + 1),
                    fmt::format("add rotating segments (both directions) on a mount whose table "
                                "axis is not the cluster {} axis", kAxis[j])});
  }
  var.push_back(p.spacing.data());
  for (int j = 0; j < 3; ++j)
    cols.push_back({fmt::format("spacing D_{} (F0 to F{}, V{} at its middle)", kAxis[j], j + 1,
                                j + 1),
                    fmt::format("add rotating segments on a mount whose table axis is across the "
                                "cluster {} axis", kAxis[j])});
  for (std::size_t g = 0; g < group_tilt.size(); ++g) {
    if (!fit_tilt[g]) continue;
    var.push_back(&p.tilt[g]);
    cols.push_back({fmt::format("table axis tilt (planned {:.6g} deg)", group_tilt[g] * 180.0 / kPi),
                    "add static positions with the axis tilted, at several table angles"});
  }
  for (std::size_t m = 0; m < nm; ++m) {
    var.push_back(p.q[m].data());
    for (int a = 0; a < 3; ++a)
      cols.push_back({fmt::format("mount \"{}\" rotation about {}", plan.mounts[m].name, kAxis[a]),
                      "tilt the table axis away from the vertical on this mount (gravity fixes "
                      "the mount)"});
    var.push_back(p.o[m].data());
    for (int a = 0; a < 2; ++a)
      cols.push_back({fmt::format("mount \"{}\" offset {}", plan.mounts[m].name, kAxis[a]),
                      "add rotating segments (rate != 0) on this mount"});
  }
  for (std::size_t s = 0; s < ns; ++s) {
    if (held[s]) continue;
    var.push_back(&p.theta[s]);
    cols.push_back({fmt::format("table angle of {}", plan.describe_segment(s)),
                    "tilt the table axis (gravity along the axis leaves the table angle "
                    "unobservable)"});
  }
  for (std::size_t s = 0; s < ns; ++s) {
    if (!fit_rate[s]) continue;
    var.push_back(&p.rate[s]);
    cols.push_back({fmt::format("table rate of {}", plan.describe_segment(s)),
                    "make the segment longer, or record the table encoder"});
  }
  const auto n = static_cast<Eigen::Index>(cols.size());
  out.parameters = cols.size();

  auto information = [&]() {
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
  };
  auto check_observable = [&](const char* when) {
    const Eigen::MatrixXd H = information();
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
  };
  check_observable("at the initial values");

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
  check_observable("at the solution");

  std::size_t total_samples = 0;
  for (const SegmentStatistics& st : data) total_samples += st.samples;
  out.samples = total_samples;
  out.chi2 = channel_rms(out.rms_after);
  for (std::size_t s = 0; s < ns; ++s)
    if (fit_rate[s] && data[s].encoder_rate_radps) {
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
  std::vector<const double*> cvar(var.begin(), var.end());
  for (std::size_t a = 0; a < cvar.size(); ++a)
    for (std::size_t b = a; b < cvar.size(); ++b) pairs.emplace_back(cvar[a], cvar[b]);
  if (!cov.Compute(pairs, &problem))
    fail(CalibrationError::Kind::kUnobservable,
         fmt::format("{}: the parameter covariance is singular (rank-deficient fit)", plan.file));
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> C(n, n);
  cov.GetCovarianceMatrixInTangentSpace(cvar, C.data());
  C *= out.sigma_scale * out.sigma_scale;

  // ---- results --------------------------------------------------------------------------
  Eigen::Index col = 0;
  for (int i = 0; i < kSensors; ++i) {
    SensorCalibration& sc = out.sensors[static_cast<std::size_t>(i)];
    const Mat3 S = s_matrix(p, i);
    sc.sensitivity = S;
    const Eigen::Matrix<double, 9, 9> cs = C.block(col, col, 9, 9);  // cov of S row-major
    col += 9;
    for (int a = 0; a < 9; ++a) sc.sensitivity_sigma(a / 3, a % 3) = std::sqrt(std::max(0.0, cs(a, a)));
    sc.bias_mps2 = Vec3(p.b[static_cast<std::size_t>(i)][0], p.b[static_cast<std::size_t>(i)][1], p.b[static_cast<std::size_t>(i)][2]);
    for (int a = 0; a < 3; ++a) sc.bias_sigma_mps2[a] = std::sqrt(std::max(0.0, C(col + a, col + a)));
    col += 3;
    auto idx = [](int r, int c) { return 3 * r + c; };
    auto var_comb = [&](int x, int y, double sy) {  // var((S_x + sy S_y) / 2)
      return 0.25 * (cs(x, x) + cs(y, y) + 2.0 * sy * cs(x, y));
    };
    const int pr[3][2] = {{0, 1}, {0, 2}, {1, 2}};
    for (int a = 0; a < 3; ++a) {
      sc.scale_factor[a] = S(a, a);
      sc.scale_factor_sigma[a] = sc.sensitivity_sigma(a, a);
      const int r = pr[a][0];
      const int c = pr[a][1];
      sc.cross_axis[a] = 0.5 * (S(r, c) + S(c, r));
      sc.cross_axis_sigma[a] = std::sqrt(std::max(0.0, var_comb(idx(r, c), idx(c, r), 1.0)));
    }
    const Vec3 mis = vee(S);
    sc.misalignment_rad = mis;
    // vee: x = (S21 - S12)/2, y = (S02 - S20)/2, z = (S10 - S01)/2
    const int vi[3][2] = {{idx(2, 1), idx(1, 2)}, {idx(0, 2), idx(2, 0)}, {idx(1, 0), idx(0, 1)}};
    for (int a = 0; a < 3; ++a)
      sc.misalignment_sigma_rad[a] = std::sqrt(std::max(0.0, var_comb(vi[a][0], vi[a][1], -1.0)));
  }
  for (int j = 0; j < 3; ++j) {
    out.vibration_factor[j] = p.k[static_cast<std::size_t>(j)];
    out.vibration_factor_sigma[j] = std::sqrt(std::max(0.0, C(col, col)));
    ++col;
  }
  out.spacing_m = Vec3(p.spacing[0], p.spacing[1], p.spacing[2]);
  for (int j = 0; j < 3; ++j) {
    out.spacing_sigma_m[j] = std::sqrt(std::max(0.0, C(col, col)));
    ++col;
  }
  for (std::size_t g = 0; g < group_tilt.size(); ++g) {
    TiltFit t;
    t.planned_rad = group_tilt[g];
    t.tilt_rad = p.tilt[g];
    t.fitted = fit_tilt[g];
    if (fit_tilt[g]) {
      t.sigma_rad = std::sqrt(std::max(0.0, C(col, col)));
      ++col;
    }
    out.tilts.push_back(t);
  }
  for (std::size_t m = 0; m < nm; ++m) {
    MountCalibration mc;
    mc.name = plan.mounts[m].name;
    mc.table_from_cluster = Eigen::Quaterniond(p.q[m][3], p.q[m][0], p.q[m][1], p.q[m][2]).normalized();
    for (int a = 0; a < 3; ++a) mc.rotation_sigma_rad[a] = std::sqrt(std::max(0.0, C(col + a, col + a)));
    col += 3;
    mc.offset_m = Vec3(p.o[m][0], p.o[m][1], p.o[m][2]);
    for (int a = 0; a < 2; ++a) mc.offset_sigma_m[a] = std::sqrt(std::max(0.0, C(col + a, col + a)));
    col += 2;
    out.mounts.push_back(mc);
  }
  std::array<Mat3, kSensors> s_inv;
  for (int i = 0; i < kSensors; ++i) s_inv[static_cast<std::size_t>(i)] = out.sensors[static_cast<std::size_t>(i)].sensitivity.inverse();
  for (std::size_t s = 0; s < ns; ++s) {
    SegmentFit f;
    f.angle_rad = p.theta[s];
    f.held = held[s];
    if (!held[s]) {
      f.angle_sigma_rad = std::sqrt(std::max(0.0, C(col, col)));
      ++col;
    }
    out.segments.push_back(f);
  }
  for (std::size_t s = 0; s < ns; ++s) {  // the rate columns follow every angle column
    SegmentFit& f = out.segments[s];
    f.planned_rate_radps = plan.segments[s].rate_radps;
    f.encoder_rate_radps = data[s].encoder_rate_radps;
    f.encoder_rate_sigma_radps = data[s].encoder_rate_sigma_radps;
    f.rate_radps = p.rate[s];
    f.rate_fitted = fit_rate[s];
    if (fit_rate[s]) {
      f.rate_sigma_radps = std::sqrt(std::max(0.0, C(col, col)));
      ++col;
      const double reach = std::abs(p.rate[s] - data[s].rate_radps) * data[s].half_length_s;
      if (reach > pass.reach) {
        pass.reach = reach;
        pass.reach_segment = s;
      }
    }
    f.samples = data[s].samples;
    if (plan.segments[s].is_static() && data[s].samples > 0 && data[s].rate_radps == 0.0) {
      double gsum = 0.0;
      for (int i = 0; i < 4; ++i) {
        const SensorStatistics& ss = data[s].sensors[static_cast<std::size_t>(i)];
        const Vec3 mean = ss.moment.row(0).transpose() / ss.gram(0, 0);
        gsum += (s_inv[static_cast<std::size_t>(i)] * (mean - out.sensors[static_cast<std::size_t>(i)].bias_mps2)).norm();
      }
      f.g_mps2 = gsum / 4.0;
    }
  }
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
