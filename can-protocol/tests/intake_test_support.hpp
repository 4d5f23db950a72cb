// What the SampleIntake tests share (intake_test.cpp, intake_reject_test.cpp,
// intake_sequence_test.cpp): the paper's ADC step and a fixture over a two-cluster intake.
#pragma once

#include "gyroless/can/intake.hpp"
#include "gyroless/can/output.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace gyroless::can::intake_test {

inline constexpr double kPaperLsb = 10.0 / 4096.0 / (0.2 / 9.80665);  // 0.11971 m/s^2

/// A two-cluster intake at the paper's ADC and 1 kHz drives, and how to push frames into it.
class Intake : public ::testing::Test {
 protected:
  std::mt19937 rng{5};
  std::vector<ClusterSpec> specs = test::paper_clusters({1, 2}, 1000.0);
  SampleIntake intake{specs};
  Sample out;

  SamplePayload sample(std::uint32_t k) {
    std::mt19937 r(k);  // the same k always gives the same content
    return test::stream_sample(k, r);
  }
  IntakeResult push(const Frame& f) { return intake.push(f, out); }
  IntakeResult push_fd(std::uint16_t cluster, const SamplePayload& s) {
    return push(make_sample_frame(cluster, s));
  }
  // Pushes all segments; returns the last result.
  IntakeResult push_classic(std::uint16_t cluster, const SamplePayload& s) {
    IntakeResult r;
    for (const Frame& f : test::segments(cluster, s)) r = push(f);
    return r;
  }
  void expect_sample(const IntakeResult& r, std::uint16_t cluster, const SamplePayload& s) {
    ASSERT_EQ(r.disposition, Disposition::kSample) << reject_name(r.reject);
    EXPECT_EQ(r.reject, Reject::kNone);
    EXPECT_EQ(out.cluster_id, cluster);
    EXPECT_EQ(out.counter, s.counter);
    EXPECT_EQ(out.counts, s.counts);
    for (std::size_t c = 0; c < kSampleChannels; ++c) {
      EXPECT_DOUBLE_EQ(out.y[static_cast<Eigen::Index>(c)], s.counts[c] * kPaperLsb);
    }
    for (std::size_t j = 0; j < 3; ++j) {
      EXPECT_DOUBLE_EQ(out.phase_rad[static_cast<Eigen::Index>(j)], phase_from_fraction(s.phase[j]));
    }
  }
  // A rejection of kind `kind`, counted once overall and once for `cluster` (if known).
  void expect_reject(const IntakeResult& r, Reject kind) {
    EXPECT_EQ(r.disposition, Disposition::kRejected);
    EXPECT_EQ(r.reject, kind) << reject_name(r.reject) << " instead of " << reject_name(kind);
  }
};

}  // namespace gyroless::can::intake_test
