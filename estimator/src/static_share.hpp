// GLS's static covariance over a stream, amortised (docs/estimators.md §7, "Static and white
// errors", *Cost*). Not installed.
//
// The static part of a GLS estimate (Estimate::cov_static) costs about as much as the estimate
// itself: one more normal matrix, of the weights u W^2. What it is subtracted from changes
// faster than what is subtracted: the covariance's static part follows the specific forces
// (scale factors multiply the signal; a transverse rate's share moves by half within 10 ms of
// coning), while its white part, the noise carried through the fit's gain, changes only as the
// weights and the linearisation do, i.e. as the state (f0, alpha, w), the vibration phase and
// the exclusions do: those fix the specific forces, so the weights and the fit's gain. So a
// stream computes the split exactly on some samples and, on the others, carries the white part
// of the last exact one at the same phase and about the same state: cov_static = cov - white
// (the white part scaled down to fit where a variance of the covariance shrank below it, so
// that no variance of the static part is negative). The state compared is the sample's own
// fit, so the decision needs no previous sample and holds at any sample rate.
#pragma once

#include "internal.hpp"

#include <array>
#include <cstdint>

namespace gyroless::detail {

/// The static part carried onto a covariance `cov` from a white part `white` computed on an
/// earlier sample: cov - white, with `white` scaled down to fit where a variance of cov shrank
/// below it (no variance of the result is negative). Shared by the GLS stream and fusion.
Mat6 carried_static(const Mat6& cov, const Mat6& white) noexcept;

class StaticShare {
 public:
  /// lever_m: the cluster's smallest F0 -> Fj distance, the scale that turns a change of the
  /// angular terms into one of the forces; noise_mps2: the sensors' uncorrelated noise (sd).
  StaticShare(int refresh_samples, double lever_m, double noise_mps2) noexcept
      : refresh_(refresh_samples), lever_(lever_m), noise_(noise_mps2) {}

  /// The slot whose split may be carried to a sample at time t, these phases and exclusions,
  /// fitted at `theta` (f0, alpha, w); -1: compute it exactly.
  int find(double t, const Vec3& phase, std::uint32_t excluded, const Vec9& theta) const noexcept;
  /// After the estimate fitted at theta: an exact static part (e.static_exact) is learnt, else
  /// the split of `slot` (what find() gave the fit) is carried into e.cov_static. Unusable
  /// estimates are left as they are.
  void finish(int slot, const Vec3& phase, const Vec9& theta, Estimate& e) noexcept;
  void reset() noexcept;

 private:
  struct Slot {
    bool valid{false};
    double t{0.0};              // time of the exact computation
    Vec3 phase{Vec3::Zero()};
    std::uint32_t excluded{0};
    Vec9 theta{Vec9::Zero()};   // the state (f0, alpha, w) it was computed at
    double jitter{0.0};         // rms of the forces' change between two fits from noise alone
    int uses{0};                // samples it was carried to since
    Mat6 white{Mat6::Zero()};   // cov - cov_static
  };
  bool same_phase(const Slot& s, const Vec3& phase) const noexcept;

  static constexpr std::size_t kSlots = 4;
  int refresh_;
  double lever_;
  double noise_;
  std::array<Slot, kSlots> slots_{};
};

}  // namespace gyroless::detail
