// What the calibration I/O tests share (io_test.cpp, recording_io_test.cpp): a good plan, a
// simulated run of it, a small fit, and the error a call throws.
#pragma once

#include "gyroless/calibration/calibration.hpp"
#include "gyroless/calibration/plan.hpp"
#include "gyroless/calibration/simulate.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <string>

namespace gyroless::calibration::io_test {

inline const sim::ErrorModel kPaper = sim::ErrorModel::with(
    sim::ErrorSwitches::paper().with(sim::ErrorSource::kBias));

inline std::string good_plan_text(double segment_s = 0.5, std::uint16_t id = 1) {
  StandardPlanOptions o;
  o.segment_s = segment_s;
  o.cluster_id = id;
  return format_plan(standard_plan(o));
}

/// The message of the CalibrationError `f` throws (and its kind).
template <typename F>
std::string error_of(F&& f, CalibrationError::Kind* kind = nullptr) {
  try {
    f();
  } catch (const CalibrationError& e) {
    if (kind) *kind = e.kind();
    return e.what();
  }
  return "<no error>";
}

inline std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto p = s.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  if (p != std::string::npos) s.replace(p, from.size(), to);
  return s;
}

inline int line_of(const std::string& text, const std::string& needle) {
  const auto p = text.find(needle);
  int line = 1;
  for (std::size_t i = 0; i < p && i < text.size(); ++i) line += text[i] == '\n';
  return line;
}

/// A simulated table run: its plan, the true errors and the candump log.
struct Sim {
  TestPlan plan;
  TableTruth truth;
  std::string log;
};

inline Sim simulate(double segment_s = 0.5, std::uint16_t id = 1, TableSimOptions so = {}) {
  Sim s;
  s.plan = parse_plan_text(good_plan_text(segment_s, id), "plan.toml");
  s.truth = draw_table_truth(s.plan, kPaper, 2, 0);
  s.log = simulate_recording(s.plan, s.truth, so);
  return s;
}

/// A fit of a short simulated run (the calibration file's tests).
inline CalibrationResult small_fit(std::uint16_t id = 4) {
  const TestPlan plan = parse_plan_text(good_plan_text(0.5, id), "plan.toml");
  const TableTruth truth = draw_table_truth(plan, kPaper, 2, 0);
  return calibrate(plan, simulate_statistics(plan, truth, TableSimOptions{}));
}

}  // namespace gyroless::calibration::io_test
