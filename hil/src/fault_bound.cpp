#include "gyroless/hil/fault_bound.hpp"

#include <cmath>

namespace gyroless::hil {

FaultBound::FaultBound(std::span<const sim::SimCluster> clusters, std::size_t fault_index,
                       const FaultOptions& fault, const SensorUncertainty& u, double from_s,
                       double to_s)
    : clusters_(clusters),
      fault_index_(fault_index),
      excluded_(0b111u << (3 * fault.sensor)),
      u_(u),
      from_s_(from_s),
      to_s_(to_s) {}

void FaultBound::add(const sim::BodyState& b) {
  if (b.t < from_s_ || b.t >= to_s_) return;
  Mat3 info = Mat3::Zero();
  for (std::size_t c = 0; c < clusters_.size(); ++c) {
    const sim::SimCluster& sc = clusters_[c];
    const Mat3& R = sc.mount.body_from_cluster;
    const Vec3& r = sc.mount.position_m;
    // The cluster's own state: its axes, the specific force at its F0.
    const Vec3 w = R.transpose() * b.w_b;
    const Vec3 alpha = R.transpose() * b.alpha_b;
    const Vec3 f0 =
        R.transpose() * (b.f_ref_b + b.alpha_b.cross(r) + b.w_b.cross(b.w_b.cross(r)));
    const Mat6 crb = cramer_rao_bound(sc.geometry, sc.geometry.phase_at(b.t), f0, w, alpha, u_,
                                      /*error_aware=*/true, c == fault_index_ ? excluded_ : 0u);
    const Mat3 rate = R * crb.topLeftCorner<3, 3>() * R.transpose();
    if (!rate.allFinite()) {
      if (c == fault_index_) determined_ = false;
      continue;
    }
    info += rate.inverse();
  }
  const Mat3 fused = info.inverse();
  if (!fused.allFinite()) {
    determined_ = false;
    return;
  }
  sum_var_ += fused.diagonal();
  ++n_;
}

std::optional<Vec3> FaultBound::rms() const {
  if (n_ == 0 || (!determined_ && clusters_.size() == 1)) return std::nullopt;
  return (sum_var_ / static_cast<double>(n_)).cwiseSqrt();
}

}  // namespace gyroless::hil
