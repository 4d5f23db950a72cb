#include "static_share.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace gyroless::detail {

namespace {

/// A carried split is at most this old (s), whatever refresh_samples says: across a gap the
/// motion may have changed beyond what the state test sees.
constexpr double kMaxAge = 0.02;
/// Vibration phases (rad) within this of the exact sample's count as the same phase.
constexpr double kPhaseTolerance = 0.05;
/// The specific forces at a sensor a distance rho from the origin change with the state by
/// about (|d alpha| + |dw| (2 |w| + |dw|)) rho. The split is recomputed once that exceeds this
/// fraction of the forces' own scale, (|w|^2 + kOmegaFloorSquared) rho.
constexpr double kStateTolerance = 0.1;
/// g / 0.05 m: below this rate squared the centripetal terms of a cluster a few cm across are
/// small against gravity, so a slow vehicle's changes do not force recomputations.
constexpr double kOmegaFloorSquared = 9.81 / 0.05;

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
                      const Vec9& prior) const noexcept {
  if (refresh_ <= 1) return -1;
  const Vec3 alpha_ref = prior.segment<3>(3), w_ref = prior.tail<3>();
  for (std::size_t i = 0; i < kSlots; ++i) {
    const Slot& s = slots_[i];
    if (!s.valid || s.excluded != excluded || s.uses + 1 >= refresh_) continue;
    const double age = t - s.t;
    if (!(age > 0.0 && age <= kMaxAge) || !same_phase(s, phase)) continue;
    const double dw = (w_ref - s.w).norm();
    const double change = (alpha_ref - s.alpha).norm() + dw * (2.0 * s.w.norm() + dw);
    if (!(change <= kStateTolerance * (s.w.squaredNorm() + kOmegaFloorSquared))) continue;
    return static_cast<int>(i);
  }
  return -1;
}

void StaticShare::finish(int slot, const Vec3& phase, Estimate& e) noexcept {
  if (!e.usable()) return;
  if (slot >= 0) {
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
  s.w = e.w;
  s.alpha = e.alpha;
  s.uses = 0;
  s.white = e.cov - e.cov_static;
}

void StaticShare::reset() noexcept {
  for (Slot& s : slots_) s.valid = false;
}

}  // namespace gyroless::detail
