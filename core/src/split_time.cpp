#include "gyroless/core/split_time.hpp"

#include <charconv>
#include <cmath>
#include <system_error>

namespace gyroless {

SplitTime SplitTime::from_seconds(double t) noexcept {
  const double w = std::floor(t);
  return {static_cast<std::int64_t>(w), t - w};
}

std::optional<SplitTime> SplitTime::from_decimal(std::string_view text) noexcept {
  std::string_view s = text;
  bool negative = false;
  if (!s.empty() && (s.front() == '-' || s.front() == '+')) {
    negative = s.front() == '-';
    s.remove_prefix(1);
  }
  const std::size_t dot = s.find('.');
  const std::string_view whole = s.substr(0, dot);
  const std::string_view frac = dot == std::string_view::npos ? std::string_view{} : s.substr(dot + 1);
  const auto digits = [](std::string_view d) {
    for (const char c : d)
      if (c < '0' || c > '9') return false;
    return true;
  };
  if (whole.empty() || whole.size() > 18 || !digits(whole) || !digits(frac)) return std::nullopt;
  if (dot != std::string_view::npos && frac.empty()) return std::nullopt;
  std::int64_t w = 0;
  std::from_chars(whole.data(), whole.data() + whole.size(), w);
  double f = 0.0;
  if (!frac.empty()) {
    // "0.<digits>" parses to the double nearest the fraction.
    char buf[64];
    const std::size_t n = frac.size() < sizeof buf - 2 ? frac.size() : sizeof buf - 2;
    buf[0] = '0';
    buf[1] = '.';
    for (std::size_t i = 0; i < n; ++i) buf[2 + i] = frac[i];
    std::from_chars(buf, buf + 2 + n, f);
  }
  if (negative && (w != 0 || f != 0.0)) {
    // -(w + f) = -(w + 1) + (1 - f)
    if (f == 0.0) return SplitTime{-w, 0.0};
    return SplitTime{-w - 1, 1.0 - f};
  }
  if (f >= 1.0) return SplitTime{w + 1, 0.0};  // "0.99999999999999999999" rounds to 1
  return SplitTime{w, f};
}

double phase_turns(double f_hz, const SplitTime& t) noexcept {
  const double w = static_cast<double>(t.whole_s);  // exact below 2^53 s
  const double p = f_hz * w;
  const double err = std::fma(f_hz, w, -p);          // f * w = p + err exactly
  double turns = (p - std::floor(p)) + err + f_hz * t.frac_s;
  turns -= std::floor(turns);
  return turns;
}

}  // namespace gyroless
