// Cluster fusion (equations.md s.12).
//
// Mean: the paper's plain average of the cluster estimates; its covariance is sum C_k / m^2.
// Information: x = (sum I_k)^-1 sum I_k x_k with I_k = C_k^-1. Outliers: a cluster k whose
// estimate differs from the fusion x by more than its own spread is rejected, with the
// leave-one-out statistic d_k^2 = (x_k - x)^T (C_k - C)^-1 (x_k - x), which equals the
// Mahalanobis distance between x_k and the fusion of the others; it is chi^2 with 6 dof. The
// worst one goes first, then the test is repeated on the rest.
// Sign-ambiguous estimates (fixed-only) are first aligned to the others so that one cluster's
// arbitrary sign cannot cancel another's.
#include "gyroless/estimator/fusion.hpp"

#include "internal.hpp"
#include "static_share.hpp"

#include <Eigen/Cholesky>

namespace gyroless {

Estimate to_body(const Estimate& c, const Mount& mount) noexcept {
  Estimate b = c;
  const Mat3& r = mount.body_from_cluster;
  b.w = r * c.w;
  b.alpha = r * c.alpha;
  if (r.isIdentity(0.0)) return b;  // the common mount: nothing to rotate
  // diag(r, r) C diag(r, r)^T, block by block (half the products of the 6 x 6 form).
  const auto rotate = [&r](const Mat6& from, Mat6& to) {
    for (int i = 0; i < 6; i += 3)
      for (int j = 0; j < 6; j += 3) {
        const Mat3 rc = r * from.block<3, 3>(i, j);
        to.block<3, 3>(i, j).noalias() = rc * r.transpose();
      }
  };
  rotate(c.cov, b.cov);
  if (c.has_static()) rotate(c.cov_static, b.cov_static);
  return b;
}

Fuser::Fuser(std::size_t capacity, FusionOptions options)
    : options_(options), info_(capacity), x_(capacity), d2_(capacity), index_(capacity) {}

Estimate Fuser::fuse(std::span<const Estimate> estimates, std::span<bool> rejected,
                     int expected) noexcept {
  const bool mark = rejected.size() == estimates.size();
  Estimate out;
  out.t = 0.0;
  out.clusters = 0;
  std::uint32_t flags = 0;
  std::uint32_t all_ambiguous = kFlagSignAmbiguous;
  Vec3 reference = Vec3::Zero();  // sign reference: the first unambiguous rate, else the first
  bool have_reference = false;

  // Collect the usable estimates (up to capacity).
  int m = 0;
  for (std::size_t k = 0; k < estimates.size(); ++k) {
    const Estimate& e = estimates[k];
    const bool ok = e.usable() && m < static_cast<int>(info_.size());
    if (mark) rejected[k] = !ok;
    if (!ok) continue;
    if ((e.flags & kFlagSignAmbiguous) == 0 && !have_reference) {
      reference = e.w;
      have_reference = true;
    }
    index_[static_cast<std::size_t>(m++)] = static_cast<int>(k);
  }
  if (!have_reference && m > 0) reference = estimates[static_cast<std::size_t>(index_[0])].w;
  if (m == 0) {
    // Nothing to fuse: say why, with the clusters' own reasons (warming-up, invalid-input...).
    out.flags = kFlagNoRate | kFlagDegraded;
    for (const Estimate& e : estimates)
      out.flags |= e.flags & (kFlagWarmingUp | kFlagInvalidInput | kFlagNoRate |
                              kFlagIllConditioned);
    out.quality = Quality::kInvalid;
    if (!estimates.empty()) out.t = estimates[0].t;
    return out;
  }

  for (int i = 0; i < m; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    const Estimate& e = estimates[static_cast<std::size_t>(index_[ui])];
    x_[ui] << e.w, e.alpha;
    if ((e.flags & kFlagSignAmbiguous) && x_[ui].head<3>().dot(reference) < 0.0)
      x_[ui].head<3>() = -x_[ui].head<3>();
    all_ambiguous &= e.flags;
    flags |= e.flags & (kFlagSignFromHint | kFlagOffPhaseLock | kFlagIllConditioned |
                        kFlagNotConverged | kFlagPoorFit);
    out.t += e.t;
  }
  out.t /= m;

  Vec6 x = Vec6::Zero();
  Mat6 cov = Mat6::Zero();
  int used = m;
  if (options_.method == FusionMethod::kMean) {
    for (int i = 0; i < m; ++i) {
      x += x_[static_cast<std::size_t>(i)];
      cov += estimates[static_cast<std::size_t>(index_[static_cast<std::size_t>(i)])].cov;
    }
    x /= m;
    cov /= static_cast<double>(m) * m;
  } else {
    Mat6 info_sum = Mat6::Zero();
    Vec6 b = Vec6::Zero();
    // The inverses four at a time (independent chains in flight), then the sums.
    constexpr std::size_t kBatch = 4;
    int n = 0;
    for (; n + static_cast<int>(kBatch) <= m; n += static_cast<int>(kBatch)) {
      const Mat6* in[kBatch];
      Mat6* out_info[kBatch];
      for (std::size_t l = 0; l < kBatch; ++l) {
        const auto ul = static_cast<std::size_t>(n) + l;
        in[l] = &estimates[static_cast<std::size_t>(index_[ul])].cov;
        out_info[l] = &info_[ul];
      }
      detail::inverse_spd6_batch<kBatch>(in, out_info);
    }
    for (; n < m; ++n) {
      const auto ui = static_cast<std::size_t>(n);
      info_[ui] = detail::inverse_spd6(estimates[static_cast<std::size_t>(index_[ui])].cov);
    }
    for (int k = 0; k < m; ++k) {
      const auto uk = static_cast<std::size_t>(k);
      info_sum += info_[uk];
      b.noalias() += info_[uk] * x_[uk];
    }
    cov = detail::inverse_spd6(info_sum);
    x = cov * b;
    // Outlier rejection. Each pass tests every remaining cluster against the current fusion
    // and rejects those beyond the threshold (all of them when they are a minority, only the
    // worst when they are not, so that one wild cluster cannot drag good ones out with it),
    // then refits. A few passes at O(m) each, never O(m^2).
    for (int pass = 0; pass < kMaxRejectionPasses && used >= options_.min_clusters_for_rejection;
         ++pass) {
      int flagged = 0;
      double worst = 0.0;
      int worst_i = -1;
      for (int i = 0; i < m; ++i) {
        const auto ui = static_cast<std::size_t>(i);
        d2_[ui] = 0.0;
        if (index_[ui] < 0) continue;
        const Vec6 r = x_[ui] - x;
        // Cheap exact screen: C <= beta C_k with beta <= tr(C I_k), so
        // r' I_k r <= d2 <= r' I_k r / (1 - beta). Only undecided clusters pay for the solve.
        const double lower = r.dot(info_[ui] * r);
        const double beta = (cov.cwiseProduct(info_[ui])).sum();
        if (beta < 1.0 && lower / (1.0 - beta) <= options_.outlier_chi2) {
          d2_[ui] = lower;  // below the threshold: its exact value does not matter
          continue;
        }
        const Mat6& ck = estimates[static_cast<std::size_t>(index_[ui])].cov;
        const Eigen::LDLT<Mat6> s(ck - cov);
        if (s.info() != Eigen::Success) continue;
        d2_[ui] = r.dot(s.solve(r));
        if (d2_[ui] > options_.outlier_chi2) ++flagged;
        if (d2_[ui] > worst) {
          worst = d2_[ui];
          worst_i = i;
        }
      }
      if (flagged == 0) break;
      const bool minority = 2 * flagged < used;
      for (int i = 0; i < m; ++i) {
        const auto ui = static_cast<std::size_t>(i);
        if (index_[ui] < 0) continue;
        if (minority ? !(d2_[ui] > options_.outlier_chi2) : i != worst_i) continue;
        if (used <= 1) break;
        info_sum -= info_[ui];
        b -= info_[ui] * x_[ui];
        if (mark) rejected[static_cast<std::size_t>(index_[ui])] = true;
        index_[ui] = -1;
        --used;
      }
      flags |= kFlagOutlierRejected;
      cov = detail::inverse_spd6(info_sum);
      x = cov * b;
    }
  }
  out.w = x.head<3>();
  out.alpha = x.tail<3>();
  out.cov = cov;
  fuse_static(estimates, m, used, out);
  out.clusters = used;
  // sensor-isolated: of the clusters that contributed (not of those rejected as outliers).
  for (int i = 0; i < m; ++i) {
    const int k = index_[static_cast<std::size_t>(i)];
    if (k >= 0) flags |= estimates[static_cast<std::size_t>(k)].flags & kFlagSensorIsolated;
  }
  flags |= all_ambiguous & kFlagSignAmbiguous;
  if (used < expected) flags |= kFlagDegraded;
  out.flags = flags;
  out.quality = detail::quality_from_flags(flags);
  return out;
}

// The static part: the clusters' static errors are independent of each other, so it is
// sum_k T_k S_k T_k^T with the weight T_k the fusion gives cluster k: 1/m for the mean, cov I_k
// for information fusion, i.e. cov (sum_k I_k S_k I_k) cov; one cluster's is its own. The
// information form costs more than the fusion itself, so over a stream it is computed where an
// input's static part is exact (or the inputs changed, or after kWhiteRefresh fusions) and
// carried in between as the clusters carry theirs (carried_static, static_share.hpp).
void Fuser::fuse_static(std::span<const Estimate> estimates, int m, int used, Estimate& out) noexcept {
  const Mat6& cov = out.cov;
  out.cov_static.setZero();
  out.static_exact = false;
  bool any_static = false, any_exact = false;
  std::uint64_t inputs = 0;
  for (int i = 0; i < m; ++i) {
    const int k = index_[static_cast<std::size_t>(i)];
    if (k < 0) continue;
    inputs |= k < 64 ? std::uint64_t{1} << k : ~std::uint64_t{0};
    const Estimate& ek = estimates[static_cast<std::size_t>(k)];
    if (!ek.has_static()) continue;
    any_static = true;
    any_exact = any_exact || ek.static_exact;
  }
  if (!any_static) {
    for (WhiteSlot& w : white_) w.valid = false;
    return;
  }
  const bool sandwich = options_.method == FusionMethod::kInformation && used > 1;
  // How far the variances of cov moved from a slot's (relative, the largest).
  const auto moved = [&cov](const WhiteSlot& w) {
    return (cov.diagonal().cwiseQuotient(w.variances).array() - 1.0).abs().maxCoeff();
  };
  if (sandwich && !any_exact) {
    // A slot of the same inputs whose variances are within kWhiteTolerance of cov's.
    for (WhiteSlot& w : white_) {
      if (!w.valid || w.inputs != inputs || w.uses + 1 >= kWhiteRefresh) continue;
      if (moved(w) <= kWhiteTolerance) {
        ++w.uses;
        out.cov_static = detail::carried_static(cov, w.white);
        return;
      }
    }
  }
  for (int i = 0; i < m; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    if (index_[ui] < 0) continue;
    const Estimate& ek = estimates[static_cast<std::size_t>(index_[ui])];
    if (!ek.has_static()) continue;
    if (!sandwich) {
      out.cov_static += ek.cov_static;
    } else {
      const Mat6 is = info_[ui] * ek.cov_static;
      out.cov_static.noalias() += is * info_[ui];
    }
  }
  out.static_exact = any_exact;
  if (!sandwich) {
    if (used > 1) out.cov_static /= static_cast<double>(used) * used;
    return;
  }
  const Mat6 cm = cov * out.cov_static;
  out.cov_static.noalias() = cm * cov;
  // Into the slot of the closest variances with the same inputs, else the next in turn.
  WhiteSlot* slot = &white_[white_next_];
  double best = kWhiteTolerance;
  for (WhiteSlot& w : white_) {
    if (!w.valid || w.inputs != inputs) continue;
    const double d = moved(w);
    if (d <= best) {
      best = d;
      slot = &w;
    }
  }
  if (slot == &white_[white_next_]) white_next_ = (white_next_ + 1) % white_.size();
  *slot = WhiteSlot{true, 0, inputs, cov.diagonal(), cov - out.cov_static};
}

}  // namespace gyroless
