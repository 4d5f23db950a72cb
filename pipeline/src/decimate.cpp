#include "gyroless/pipeline/decimate.hpp"

#include <algorithm>

namespace gyroless {

void EstimateAverager::reset() noexcept {
  count_ = 0;
  usable_ = 0;
  flags_ = 0;
  worst_ = Quality::kGood;
  clusters_ = 0;
}

const Estimate* EstimateAverager::add(const Estimate& e) noexcept {
  if (every_ == 1) {
    out_ = e;
    return &out_;
  }
  if (count_ == 0) {
    sum_.t = 0.0;
    sum_.w.setZero();
    sum_.alpha.setZero();
    sum_.cov.setZero();
    sum_.cov_static.setZero();
    sum_.static_exact = false;
    sum_.chi2 = 0.0;
  }
  ++count_;
  flags_ |= e.flags;
  last_t_ = e.t;
  if (e.usable()) {
    sum_.t += e.t;
    sum_.w += e.w;
    sum_.alpha += e.alpha;
    sum_.cov += e.cov;
    sum_.cov_static += e.cov_static;
    sum_.static_exact = sum_.static_exact || e.static_exact;
    sum_.chi2 += e.chi2;
    sum_.dof = e.dof;
    sum_.iterations = e.iterations;
    if (static_cast<int>(e.quality) > static_cast<int>(worst_)) worst_ = e.quality;
    clusters_ = usable_ == 0 ? e.clusters : std::min(clusters_, e.clusters);
    ++usable_;
  }
  if (count_ < every_) return nullptr;
  Estimate out;
  out.flags = flags_;
  if (usable_ == 0) {
    out.t = last_t_;
    out.quality = Quality::kInvalid;
    out.clusters = 0;
  } else {
    const double k = usable_;
    out.t = sum_.t / k;
    out.w = sum_.w / k;
    out.alpha = sum_.alpha / k;
    out.cov = sum_.cov / k;
    out.cov_static = sum_.cov_static / k;
    out.static_exact = sum_.static_exact;
    out.chi2 = sum_.chi2 / k;
    out.dof = sum_.dof;
    out.iterations = sum_.iterations;
    out.clusters = clusters_;
    out.quality = usable_ < count_ ? Quality::kDegraded : worst_;
  }
  out_ = out;
  reset();
  return &out_;
}

}  // namespace gyroless
