#include "gyroless/core/chi2.hpp"

#include <cmath>
#include <limits>

namespace gyroless {
namespace {

// Numerical Recipes' gser / gcf forms of the regularised incomplete gamma functions.
double lower_series(double a, double x) noexcept {
  double sum = 1.0 / a, term = sum, ap = a;
  for (int n = 0; n < 1000; ++n) {
    ap += 1.0;
    term *= x / ap;
    sum += term;
    if (std::abs(term) < std::abs(sum) * 1e-16) break;
  }
  return sum * std::exp(-x + a * std::log(x) - std::lgamma(a));
}

double upper_fraction(double a, double x) noexcept {
  constexpr double kTiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / kTiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 1000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < kTiny) d = kTiny;
    c = b + an / c;
    if (std::abs(c) < kTiny) c = kTiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < 1e-16) break;
  }
  return std::exp(-x + a * std::log(x) - std::lgamma(a)) * h;
}

}  // namespace

double chi2_cdf(int k, double x) noexcept {
  if (!(x > 0.0) || k < 1) return 0.0;
  const double a = 0.5 * k, h = 0.5 * x;
  return h < a + 1.0 ? lower_series(a, h) : 1.0 - upper_fraction(a, h);
}

double chi2_sf(int k, double x) noexcept {
  if (!(x > 0.0) || k < 1) return 1.0;
  const double a = 0.5 * k, h = 0.5 * x;
  return h < a + 1.0 ? 1.0 - lower_series(a, h) : upper_fraction(a, h);
}

double chi2_threshold(int k, double p) noexcept {
  if (k < 1 || !(p > 0.0) || !(p < 1.0)) return std::numeric_limits<double>::quiet_NaN();
  double lo = 0.0, hi = k + 10.0;
  while (chi2_sf(k, hi) > p) hi *= 2.0;
  for (int it = 0; it < 200 && hi - lo > 1e-12 * hi; ++it) {
    const double mid = 0.5 * (lo + hi);
    (chi2_sf(k, mid) > p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace gyroless
