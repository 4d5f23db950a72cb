// The per-sample path must not allocate: replace the global allocator with a counting one and
// run every estimator and the fuser in steady state.
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/filter.hpp"
#include "gyroless/estimator/fusion.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <utility>

#include "counting_allocator.hpp"  // core/tests: counts every operator new

namespace gyroless {
namespace {

TEST(NoAllocation, EstimatorsAndFusionDoNotAllocatePerSample) {
  // With and without the static part of the covariance (what the filter asks for).
  ClusterGeometry g;
  for (const bool with_static : {false, true}) {
    EstimatorOptions o;
    o.static_covariance = with_static;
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
      EXPECT_EQ(::gyroless::test::allocation_count() - before, 0) << to_string(m) << " static " << with_static;
    }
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
  // GLS twice: the second time with the static part (the filter on), exact and carried across
  // the exclusions.
  for (const auto& [m, with_static] : {std::pair{Method::kML, false}, std::pair{Method::kGLS, false},
                                       std::pair{Method::kGLS, true}}) {
    o.static_covariance = with_static;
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

TEST(NoAllocation, TheForwardFilterDoesNotAllocate) {
  // Through its paths: start, steady updates, an opened step (a jump), a sign-ambiguous
  // estimate, an invalid one, a long gap (restart) and a sign restart.
  FilterOptions f;
  f.mode = FilterMode::kForward;
  RateFilter filter(f);
  std::vector<Estimate> in;
  for (int k = 0; k < 200; ++k) {
    Estimate e;
    e.t = k / 2000.0 + (k >= 150 ? 0.1 : 0.0);
    e.w = Vec3(94.0 + (k >= 60 ? 5.0 : 0.0), 1.0, -1.0);
    e.alpha = Vec3(0.0, 10.0, 0.0);
    e.cov = Mat6::Identity() * 1e-4;
    e.cov.bottomRightCorner<3, 3>() = Mat3::Identity() * 50.0;
    e.quality = Quality::kGood;
    if (k == 80) e.flags = kFlagSignAmbiguous, e.w = -e.w;
    if (k == 90) e.quality = Quality::kInvalid;
    if (k >= 170) e.w = -e.w;
    in.push_back(e);
  }
  int resets = 0;
  const long before = ::gyroless::test::allocation_count();
  for (const Estimate& e : in) resets += (filter.update(e).estimate.flags & kFlagFilterReset) != 0;
  EXPECT_EQ(::gyroless::test::allocation_count() - before, 0);
  EXPECT_EQ(resets, 3);  // the start, the gap, the sign
}

}  // namespace
}  // namespace gyroless
