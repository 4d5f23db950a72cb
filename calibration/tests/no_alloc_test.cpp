// ClusterCalibration::correct() is on the per-sample path: it must not allocate. Own binary:
// it links the counting global allocator.
#include "counting_allocator.hpp"
#include "gyroless/calibration/calibration_file.hpp"

#include <gtest/gtest.h>

namespace gyroless::calibration {
namespace {

TEST(CorrectNoAlloc, CorrectDoesNotAllocate) {
  ClusterCalibration c;
  for (std::size_t i = 0; i < kSensors; ++i) {
    Mat3 s = Mat3::Identity();
    s(0, 1) = 0.01 * static_cast<double>(i);
    s(1, 1) = 1.02;
    c.sensitivity[i] = s;
    c.sensitivity_inverse[i] = s.inverse();
    c.bias_mps2[i] = Vec3(0.1, -0.2, 0.05 * static_cast<double>(i));
  }
  Channels y = Channels::Constant(9.81);
  const long before = gyroless::test::allocation_count();
  double acc = 0.0;
  for (int k = 0; k < 1000; ++k) {
    Channels z = y;
    c.correct(z);
    acc += z[k % kChannels];
  }
  EXPECT_EQ(gyroless::test::allocation_count(), before);
  EXPECT_TRUE(std::isfinite(acc));
  Channels z = y;
  c.correct(z);
  EXPECT_NEAR(z[1], (9.81 + 0.2) / 1.02, 1e-12);  // F0 y: S = [[1, 0], [0, 1.02]]
}

}  // namespace
}  // namespace gyroless::calibration
