// Times as whole seconds plus a fraction, for drive phases that stay exact at any time.
//
// A double holds t = 1.7e9 s (a Unix-epoch time) to 2.4e-7 s, and 2 pi f t at f = 1 kHz then
// loses 1.5e-3 rad of drive phase, which the vibrating sensors' n w^2 cos(theta) turns into a
// 15 g error (RMS p 0.12 -> 0.48 rad/s). SplitTime keeps the whole seconds as an integer and
// the fraction as a double in [0, 1), and phase_turns() forms f t modulo one turn with an
// error-free product, so the phase is as exact at 1.7e9 s as at 0.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>

namespace gyroless {

struct SplitTime {
  std::int64_t whole_s{0};  // floor(t)
  double frac_s{0.0};       // t - floor(t), in [0, 1)

  /// The nearest double (what every computation but the phase uses).
  double seconds() const noexcept { return static_cast<double>(whole_s) + frac_s; }
  /// A double time split exactly (floor and remainder of a double are exact).
  static SplitTime from_seconds(double t) noexcept;
  /// A decimal text such as "1700000000.000500" or "-0.25" split without rounding the whole
  /// seconds ([+-]digits[.digits], at most 18 integer digits); nullopt for any other form
  /// (exponents, "nan", ...), which the caller parses as a double and splits with
  /// from_seconds().
  static std::optional<SplitTime> from_decimal(std::string_view text) noexcept;
};

/// frac(f t) in turns, in [0, 1), to about 1e-13 turns for any t: f * whole_s is formed with
/// its rounding error (fma), so no digit of the whole seconds is lost.
double phase_turns(double f_hz, const SplitTime& t) noexcept;

}  // namespace gyroless
