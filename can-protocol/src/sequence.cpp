#include "gyroless/can/sequence.hpp"

#include <cmath>

namespace gyroless::can {
namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;
constexpr std::uint64_t kClockWrap = std::uint64_t{1} << 32;

std::uint16_t counter_delta(std::uint16_t now, std::uint16_t before) noexcept {
  return static_cast<std::uint16_t>(now - before);
}
std::uint32_t time_delta(std::uint32_t now, std::uint32_t before) noexcept { return now - before; }
// A timestamp "advanced" when the difference modulo 2^32 is in (0, 2^31).
bool advanced(std::uint32_t dt) noexcept { return dt != 0 && dt < 0x80000000u; }

}  // namespace

double SequenceChecker::period_us() const noexcept {
  if (!have_last_ || seq_samples_ == 0) return 0.0;
  return static_cast<double>(static_cast<std::int64_t>(extended_) - seq_start_us_) /
         static_cast<double>(seq_samples_);
}

bool SequenceChecker::fits(double dt, double n) const noexcept {
  const double p = period_us();
  return std::abs(dt - n * p) <= kTimelineTolerance * p;
}

void SequenceChecker::accept(const SamplePayload& s, std::uint64_t samples, bool resync,
                             OrderResult& r) noexcept {
  // The clock extension follows accepted frames only. Within a sequence the advance is the
  // 32-bit difference (0 < dt < 2^31, so a wrap of the sensor clock is followed); a new
  // sequence (a resynchronisation, or the first frame after reset()) continues the extended
  // clock forward modulo 2^32, so the extended time stays congruent to the sensor's and never
  // goes back.
  std::uint64_t ext = s.timestamp_us;
  if (have_clock_) {
    std::uint64_t d = time_delta(s.timestamp_us, last_timestamp_);
    if (d == 0) d = kClockWrap;
    ext = extended_ + d;
  }
  if (resync) {
    // The candidate, one sample before this frame, starts the new sequence.
    seq_start_us_ = static_cast<std::int64_t>(ext) -
                    static_cast<std::int64_t>(time_delta(s.timestamp_us, candidate_timestamp_));
    seq_samples_ = 1;
    have_phase_ = false;  // a new sequence: no phase reference yet
  } else if (!have_last_) {
    seq_start_us_ = static_cast<std::int64_t>(ext);
    seq_samples_ = 0;
  } else {
    seq_samples_ += samples;
  }
  have_last_ = have_clock_ = true;
  last_counter_ = s.counter;
  last_timestamp_ = s.timestamp_us;
  extended_ = ext;
  have_candidate_ = false;
  r.resynchronised = resync;
  r.timestamp_us = ext;
}

SequenceChecker::OrderResult SequenceChecker::check_order(const SamplePayload& s) noexcept {
  OrderResult r;
  if (!have_last_) {
    accept(s, 0, false, r);
    return r;
  }
  const std::uint16_t dc = counter_delta(s.counter, last_counter_);
  if (dc == 0) {
    r.reject = Reject::kCounterRepeat;
    return r;
  }
  const std::uint32_t dt = time_delta(s.timestamp_us, last_timestamp_);
  const bool period_known = period_us() > 0.0;
  Reject why = Reject::kCounterJump;
  if (dc <= options_.max_gap) {
    if (!advanced(dt)) {
      why = Reject::kTimestampBackwards;
    } else if (period_known && !fits(static_cast<double>(dt), static_cast<double>(dc))) {
      why = Reject::kTimestampJump;  // e.g. a torn timestamp: it must not become the reference
    } else {
      r.missing = static_cast<std::uint32_t>(dc - 1u);
      accept(s, dc, false, r);
      return r;
    }
  } else if (period_known && advanced(dt)) {
    // A long loss (a receive-queue overflow, an outage): the timestamp says how many sample
    // periods passed; it must agree with the 16-bit counter advance.
    const auto n = static_cast<std::uint64_t>(std::llround(static_cast<double>(dt) / period_us()));
    if (n > options_.max_gap && static_cast<std::uint16_t>(n) == dc &&
        fits(static_cast<double>(dt), static_cast<double>(n))) {
      r.missing = static_cast<std::uint32_t>(n - 1u);
      accept(s, n, false, r);
      return r;
    }
  }
  // Not a continuation of the reference. A frame continuing the candidate starts a new
  // sequence (a sensor that restarted, or whose clock was set).
  if (have_candidate_ && counter_delta(s.counter, candidate_counter_) == 1 &&
      advanced(time_delta(s.timestamp_us, candidate_timestamp_))) {
    accept(s, 1, true, r);
    return r;
  }
  r.reject = why;
  have_candidate_ = true;
  candidate_counter_ = s.counter;
  candidate_timestamp_ = s.timestamp_us;
  return r;
}

Reject SequenceChecker::check_phase(const SamplePayload& s) noexcept {
  const auto remember = [&] {
    have_phase_ = true;
    phase_counter_ = s.counter;
    phase_timestamp_ = s.timestamp_us;
    phase_ = s.phase;
  };
  if (!have_phase_ || counter_delta(s.counter, phase_counter_) > options_.phase_check_max_gap ||
      counter_delta(s.counter, phase_counter_) == 0) {
    remember();
    return Reject::kNone;
  }
  const double dt = static_cast<double>(time_delta(s.timestamp_us, phase_timestamp_)) * 1e-6;
  for (std::size_t j = 0; j < 3; ++j) {
    const double f = options_.frequency_hz[j];
    if (!(f > 0.0)) continue;
    // Measured advance and predicted advance, both in turns; compare modulo one turn.
    const double measured = static_cast<double>((s.phase[j] - phase_[j]) & kPhaseMask) /
                            static_cast<double>(kPhaseMask + 1u);
    double diff = measured - f * dt;
    diff -= std::nearbyint(diff);  // (-0.5, 0.5] turns
    if (std::abs(diff) * kTwoPi > options_.phase_tolerance_rad) return Reject::kImpossiblePhase;
  }
  remember();
  return Reject::kNone;
}

void SequenceChecker::reset() noexcept {
  have_last_ = false;
  have_candidate_ = false;
  have_phase_ = false;
}

}  // namespace gyroless::can
