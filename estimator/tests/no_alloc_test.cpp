// The per-sample path must not allocate: replace the global allocator with a counting one and
// run every estimator and the fuser in steady state.
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/fusion.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include "counting_allocator.hpp"  // core/tests: counts every operator new

namespace gyroless {
namespace {

TEST(NoAllocation, EstimatorsAndFusionDoNotAllocatePerSample) {
  ClusterGeometry g;
  const EstimatorOptions o;
  std::mt19937_64 rng(3);
  std::vector<ClusterSample> samples;
  for (int k = 0; k < 64; ++k) {
    samples.push_back(test::exact_sample(g, k / 16000.0, Vec3(0, 0, -9.8), Vec3(90, 2, 1),
                                         Vec3(1, 2, 3)));
    test::add_white_noise(samples.back().y, rng, 0.5);
  }
  for (const Method m : {Method::kFixedOnly, Method::kMerhav, Method::kClosedForm, Method::kML,
                         Method::kGLS}) {
    auto est = make_estimator(m, g, o);  // construction may allocate
    Fuser fuser(8, {});
    std::vector<Estimate> out(8);
    std::array<bool, 8> rejected{};
    const long before = ::gyroless::test::allocation_count();
    for (const ClusterSample& s : samples) {
      const Vec3 hint(90, 0, 0);
      for (Estimate& e : out) e = est->update(s, &hint);
      const Estimate f = fuser.fuse(out, rejected, 8);
      ASSERT_TRUE(f.w.allFinite());
    }
    EXPECT_EQ(::gyroless::test::allocation_count() - before, 0) << to_string(m);
  }
}

TEST(NoAllocation, FdirDoesNotAllocateWhileItDetectsIsolatesAndReadmits) {
  // ML and GLS with FDIR on through all its paths: healthy samples, a sensor biased 2 g (the
  // outlier tests, refits, isolation and its event), a stuck one, status exclusions, and the
  // healthy data again (readmission tests).
  ClusterGeometry g;
  EstimatorOptions o;
  o.fdir.enabled = true;
  o.fdir.readmit_samples = 20;
  std::mt19937_64 rng(5);
  std::vector<ClusterSample> samples;
  for (int k = 0; k < 240; ++k) {
    samples.push_back(test::exact_sample(g, k / 2000.0, Vec3(0, 0, -9.8), Vec3(94, 1.2, -0.9),
                                         Vec3(1, 2, 3)));
    test::add_white_noise(samples.back().y, rng, 0.49);
    ClusterSample& s = samples.back();
    if (k >= 40 && k < 100) s.y[3 * 2 + 1] += 2.0 * 9.80665;          // F2.y biased
    if (k >= 100 && k < 140) s.y.segment<3>(3 * 4) = samples[99].y.segment<3>(3 * 4);  // V1 stuck
    if (k >= 140 && k < 150) s.excluded_channels = 0b111u << (3 * 5);  // V2 saturated
  }
  for (const Method m : {Method::kML, Method::kGLS}) {
    auto est = make_estimator(m, g, o);
    std::size_t events = 0;
    bool isolated = false;
    const long before = ::gyroless::test::allocation_count();
    for (const ClusterSample& s : samples) {
      const Estimate e = est->update(s, nullptr);
      events += est->events().size();
      isolated = isolated || (e.flags & kFlagSensorIsolated) != 0;
    }
    EXPECT_EQ(::gyroless::test::allocation_count() - before, 0) << to_string(m);
    EXPECT_TRUE(isolated) << to_string(m);
    EXPECT_GE(events, 4u) << to_string(m);  // isolated, stuck, status on / off (at least)
  }
}

}  // namespace
}  // namespace gyroless
