// What the compare tests share (compare_test.cpp, compare_input_test.cpp,
// compare_command_test.cpp): the CSV headers, rows and truth files they build, and
// compare_streams() over strings.
#pragma once

#include "gyroless/hil/compare.hpp"

#include <cstdio>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

namespace gyroless::hil::compare_test {

inline constexpr const char* kTruthHeader = "t,p,q,r,pdot,qdot,rdot\n";
inline constexpr const char* kRatesHeader =
    "t,p,q,r,pdot,qdot,rdot,sigma_p,sigma_q,sigma_r,sigma_pdot,sigma_qdot,sigma_rdot,clusters,"
    "quality,flags\n";

inline std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

/// One CSV row from t and values.
inline std::string row(double t, const std::vector<double>& values) {
  std::string s = num(t);
  for (const double v : values) s += "," + num(v);
  return s + "\n";
}

/// A truth file: n rows at t = t0 + k dt, values f(t).
inline std::string truth_csv(int n, double t0, double dt,
                             const std::function<std::vector<double>(double)>& f) {
  std::string s = kTruthHeader;
  for (int k = 0; k < n; ++k) {
    const double t = t0 + k * dt;
    s += row(t, f(t));
  }
  return s;
}

struct Outcome {
  CompareResult result;
  std::vector<std::string> errors;
};

inline Outcome compare_text(const std::string& truth, const std::string& rates,
                            CompareSettings s = {}) {
  std::istringstream ti(truth);
  std::istringstream ri(rates);
  Outcome run;
  run.result = compare_streams(ti, "truth.csv", ri, "RATES.csv", s,
                               [&run](const std::string& m) { run.errors.push_back(m); });
  return run;
}

inline std::vector<double> zeros(double) { return std::vector<double>(6, 0.0); }
inline std::vector<double> ones(double) { return std::vector<double>(6, 1.0); }

inline std::vector<double> linear(double t) {
  return {95.0 - 4.0 * t, 1.5 + 10.0 * t, -1.0 + 3.0 * t, -80.0, 20.0 - 7.0 * t, 0.25 * t};
}

}  // namespace gyroless::hil::compare_test
