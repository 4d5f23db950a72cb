#include "static_share.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace gyroless::detail {

namespace {

/// A carried split is at most this old (s), whatever refresh_samples says, so that a slow
/// stream (a few samples a second) still computes it a few times a second. The state test,
/// not this, is what follows the motion.
constexpr double kMaxAge = 0.25;
/// Vibration phases (rad) within this of the exact sample's count as the same phase.
constexpr double kPhaseTolerance = 0.05;
/// The specific forces at a sensor a distance rho from the origin change with the state by
/// about |d f0| + (|d alpha| + |dw| (2 |w| + |dw|)) rho. The split is recomputed once that
/// exceeds this fraction of the forces' own scale, g + |w|^2 rho.
constexpr double kStateTolerance = 0.1;
/// The forces' floor: below |w|^2 rho = g the centripetal terms are small against gravity, so
/// a slow vehicle's small changes do not force recomputations (its f0 turning does).
constexpr double kGravity = 9.81;
// A change within the fits' own noise is not one: an exact split is computed at its sample's
// fitted state, noise and all, so recomputing it for a noise-sized change buys nothing. The
// state test allows the noise's rms on top of its tolerance (Slot::jitter): that of the
// difference of two fits, sqrt(2) (|df0| + rho (|d alpha| + 2 |w| |dw|)) with each term's rms
// from the white part of the covariance (f0's at most the noise of F0 alone, which reads it).

}  // namespace

Mat6 carried_static(const Mat6& cov, const Mat6& white) noexcept {
  double scale = 1.0;
  for (int c = 0; c < 6; ++c)
    if (cov(c, c) < white(c, c)) scale = std::min(scale, cov(c, c) / white(c, c));
  return cov - scale * white;
}

bool StaticShare::same_phase(const Slot& s, const Vec3& phase) const noexcept {
  constexpr double kTurn = 2.0 * std::numbers::pi;
  for (int j = 0; j < 3; ++j) {
    const double d = phase[j] - s.phase[j];
    if (!(std::abs(d - kTurn * std::nearbyint(d / kTurn)) <= kPhaseTolerance)) return false;
  }
  return true;
}

int StaticShare::find(double t, const Vec3& phase, std::uint32_t excluded,
                      const Vec9& theta) const noexcept {
  if (refresh_ <= 1) return -1;
  const Vec3 f0 = theta.head<3>(), alpha = theta.segment<3>(3), w = theta.tail<3>();
  for (std::size_t i = 0; i < kSlots; ++i) {
    const Slot& s = slots_[i];
    if (!s.valid || s.excluded != excluded || s.uses + 1 >= refresh_) continue;
    const double age = t - s.t;
    if (!(age > 0.0 && age <= kMaxAge) || !same_phase(s, phase)) continue;
    const Vec3 w_s = s.theta.tail<3>();
    const double dw = (w - w_s).norm();
    const double change = (f0 - s.theta.head<3>()).norm() +
                          ((alpha - s.theta.segment<3>(3)).norm() + dw * (2.0 * w_s.norm() + dw)) * lever_;
    if (!(change <= kStateTolerance * (kGravity + w_s.squaredNorm() * lever_) + s.jitter)) continue;
    return static_cast<int>(i);
  }
  return -1;
}

void StaticShare::finish(int slot, const Vec3& phase, const Vec9& theta, Estimate& e) noexcept {
  if (!e.usable()) return;
  if (!e.static_exact) {
    if (slot < 0) return;  // not reached: the fit carries only where find() gave it a slot
    Slot& s = slots_[static_cast<std::size_t>(slot)];
    ++s.uses;
    e.cov_static = carried_static(e.cov, s.white);
    return;
  }
  // Exact: learn it, in the slot of this phase (else an empty or the oldest one).
  const std::uint32_t excluded = e.excluded_channels;
  std::size_t target = kSlots;
  for (std::size_t i = 0; i < kSlots && target == kSlots; ++i)
    if (slots_[i].valid && slots_[i].excluded == excluded && same_phase(slots_[i], phase)) target = i;
  for (std::size_t i = 0; i < kSlots && target == kSlots; ++i)
    if (!slots_[i].valid) target = i;
  if (target == kSlots) {
    target = 0;
    for (std::size_t i = 1; i < kSlots; ++i)
      if (slots_[i].t < slots_[target].t) target = i;
  }
  Slot& s = slots_[target];
  s.valid = e.has_static();  // none (or not finite: zeroed) is not carried
  s.t = e.t;
  s.phase = phase;
  s.excluded = excluded;
  s.theta = theta;
  const Mat6 white = e.cov - e.cov_static;
  s.jitter = std::sqrt(2.0) *
             (std::sqrt(3.0) * noise_ +
              lever_ * (std::sqrt(std::max(0.0, white.bottomRightCorner<3, 3>().trace())) +
                        2.0 * theta.tail<3>().norm() *
                            std::sqrt(std::max(0.0, white.topLeftCorner<3, 3>().trace()))));
  s.uses = 0;
  s.white = white;
}

void StaticShare::reset() noexcept {
  for (Slot& s : slots_) s.valid = false;
}

}  // namespace gyroless::detail
