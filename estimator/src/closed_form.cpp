// Costello & Webb closed form (eqs 41-46; equations.md s.8-9).
//
// For vibrator j and a cross axis k != j (L_j = D_j / 2, s_j/c_j = sin/cos of its phase):
//   u_jk = [ (y_Fj - y_F0)_k (L_j - n_j s_j) + 2 L_j (y_Vj - y_Fj)_k ] / (4 L_j n_j om_j c_j)
//        = (w x e_j)_k  exactly, for a rigid body (the M_kj terms cancel).
// Then p = (u_yz - u_zy)/2, q = (u_zx - u_xz)/2, r = (u_xy - u_yx)/2 (eqs 41-43: T = u/2), and
// alpha = vee(M) with M e_j = (y_Fj - y_F0)/D_j (eqs 44-46). At omega t = k pi this is eqs
// 50-52 with the (-1)^k sign carried by c_j = cos(theta_j). Off phase lock the relative
// acceleration n om^2 sin leaks through cross-axis errors (equations.md s.9), so such samples
// are flagged; where |c_j| is too small a channel is dropped, and a rate with no channel left
// is not produced.
#include "internal.hpp"

namespace gyroless {

Estimate estimate_closed_form(const ClusterGeometry& g, const ClusterSample& s,
                              const EstimatorOptions& o, const Vec3* /*hint*/) noexcept {
  if (!detail::plausible(s)) return detail::invalid_estimate(s.t, kFlagInvalidInput);
  // Excluded channels (status bits): every formula needs all four fixed sensors; a vibrator
  // left out drops its two rate channels, as a vibrator at cos ~ 0 does.
  const std::uint32_t fixed = detail::sensor_channels(0) | detail::sensor_channels(1) |
                              detail::sensor_channels(2) | detail::sensor_channels(3);
  if ((s.excluded_channels & fixed) != 0) {
    return detail::invalid_estimate(s.t, kFlagNoRate | kFlagSensorIsolated);
  }

  // Linear map (w, alpha) = K y for this sample's phases.
  Eigen::Matrix<double, 6, kChannels> k = Eigen::Matrix<double, 6, kChannels>::Zero();
  std::uint32_t flags = 0;
  const Vec3 om = g.omega();
  std::array<bool, 3> usable{};
  for (int j = 0; j < 3; ++j) {
    const double sn = std::sin(s.phase_rad[j]);
    const double cs = std::cos(s.phase_rad[j]);
    usable[static_cast<std::size_t>(j)] =
        std::abs(cs) >= o.closed_form_min_cos &&
        (s.excluded_channels & detail::sensor_channels(vibrating_sensor(j))) == 0;
    if (std::abs(sn) > o.closed_form_max_sin) flags |= kFlagOffPhaseLock;
  }
  // Rate component i is carried by (vibrator a, axis b) with sign +1 and (vibrator b, axis a)
  // with sign -1, where (i, a, b) is a cyclic permutation of (x, y, z): (w x e_a)_b = +w_i.
  for (int i = 0; i < 3; ++i) {
    const int a = (i + 1) % 3;
    const int b = (i + 2) % 3;
    const std::array<std::array<int, 3>, 2> channels{{{a, b, +1}, {b, a, -1}}};
    int used = 0;
    for (const auto& ch : channels) used += usable[static_cast<std::size_t>(ch[0])] ? 1 : 0;
    if (used == 0) {
      flags |= kFlagNoRate;
      continue;
    }
    for (const auto& ch : channels) {
      const int j = ch[0];
      const int kk = ch[1];
      if (!usable[static_cast<std::size_t>(j)]) continue;
      const double l = 0.5 * g.spacing_m[j];
      const double n = g.amplitude_m[j];
      const double sn = std::sin(s.phase_rad[j]);
      const double den = 4.0 * l * n * om[j] * std::cos(s.phase_rad[j]);
      const double weight = static_cast<double>(ch[2]) / static_cast<double>(used);
      k(i, channel_index(0, kk)) += weight * -(l - n * sn) / den;
      k(i, channel_index(fixed_sensor(j), kk)) += weight * -(l + n * sn) / den;
      k(i, channel_index(vibrating_sensor(j), kk)) += weight * 2.0 * l / den;
    }
  }
  // alpha = vee(M): alpha_i = (M_ba - M_ab)/2 with M_rc = (y_Fc - y_F0)_r / D_c.
  for (int i = 0; i < 3; ++i) {
    const int a = (i + 1) % 3;
    const int b = (i + 2) % 3;
    // +M(b, a) / 2
    k(3 + i, channel_index(fixed_sensor(a), b)) += 0.5 / g.spacing_m[a];
    k(3 + i, channel_index(0, b)) -= 0.5 / g.spacing_m[a];
    // -M(a, b) / 2
    k(3 + i, channel_index(fixed_sensor(b), a)) -= 0.5 / g.spacing_m[b];
    k(3 + i, channel_index(0, a)) += 0.5 / g.spacing_m[b];
  }

  if (s.excluded_channels != 0) flags |= kFlagSensorIsolated;
  Estimate e;
  e.t = s.t;
  e.excluded_channels = s.excluded_channels;
  const Vec6 x = k * s.y;
  e.w = x.head<3>();
  e.alpha = x.tail<3>();
  e.cov = detail::propagate<6>(k, s.y, o.sensor);
  if (flags & kFlagNoRate) {
    // The rate components that have no channel carry no information.
    for (int i = 0; i < 3; ++i)
      if (k.row(i).isZero()) {
        e.w[i] = 0.0;
        e.cov(i, i) = 1e12;
      }
  }
  e.flags = flags;
  e.quality = detail::quality_from_flags(flags);
  return e;
}

}  // namespace gyroless
