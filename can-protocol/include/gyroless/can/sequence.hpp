// Per-cluster sequence checking of sample frames: counter repeats and jumps, timestamps that
// do not advance or do not fit the counter, drive phases that disagree with the configured
// frequency, and the extension of the 32-bit sensor clock to 64 bits.
// Fixed storage, no allocation, no exceptions (docs/protocol.md, "Sequence checks").
#pragma once

#include "gyroless/can/reject.hpp"
#include "gyroless/can/sample.hpp"

#include <array>
#include <cstdint>

namespace gyroless::can {

struct SequenceOptions {
  /// Largest counter advance accepted on the counter alone. 2..max_gap means max_gap - 1 lost
  /// samples: the frame is accepted and the loss counted. A larger advance is accepted only
  /// where the timestamp confirms it (it lies on the sequence's timeline); otherwise, or
  /// backwards, it is kCounterJump.
  std::uint16_t max_gap{100};
  /// Drive frequency per axis (Hz); 0 disables the phase check on that axis.
  std::array<double, 3> frequency_hz{0.0, 0.0, 0.0};
  /// Largest |measured - predicted| phase advance accepted (rad).
  double phase_tolerance_rad{0.1};
  /// The phase is checked against the last good phase only when at most this many counter
  /// steps separate them (the prediction error grows with the gap).
  std::uint16_t phase_check_max_gap{4};
};

class SequenceChecker {
 public:
  explicit SequenceChecker(const SequenceOptions& options = {}) : options_(options) {}

  /// A timestamp advance fits a counter advance n when |dt - n P| <= kTimelineTolerance * P,
  /// P being the sequence's sample period (measured from its accepted frames).
  static constexpr double kTimelineTolerance = 0.25;

  struct OrderResult {
    Reject reject{Reject::kNone};  // kCounterRepeat, kCounterJump, kTimestampBackwards,
                                   // kTimestampJump or kNone
    std::uint32_t missing{0};      // samples lost before this one (counter gap - 1)
    bool resynchronised{false};    // accepted as the second frame of a new sequence
    std::uint64_t timestamp_us{0}; // sensor time extended to 64 bits
  };

  /// Counter and timestamp checks (docs/protocol.md, "Counter and timestamp"). On acceptance
  /// the frame becomes the reference for the next one; a rejected frame never changes the
  /// reference or the clock extension. The first frame ever is accepted. Once the period is
  /// known (from the second accepted frame of a sequence on), a frame whose timestamp does not
  /// fit its counter advance is rejected (kTimestampJump), and a counter advance beyond
  /// max_gap that the timestamp confirms is accepted with its loss counted. A frame that does
  /// not continue the reference becomes a resynchronisation candidate; a frame continuing the
  /// candidate (counter + 1, later timestamp) before the reference continues is accepted as
  /// the start of a new sequence.
  OrderResult check_order(const SamplePayload& s) noexcept;

  /// Phase plausibility of a frame check_order() accepted: its phases against the last frame
  /// whose phase was good, predicted with the configured frequencies. kImpossiblePhase or
  /// kNone; a good phase becomes the new reference.
  Reject check_phase(const SamplePayload& s) noexcept;

  /// Forgets the counter sequence (the next frame is accepted as a new one) but keeps the
  /// clock extension, so the extended time never goes back after an outage.
  void reset() noexcept;
  const SequenceOptions& options() const noexcept { return options_; }
  /// The sample period measured on the current sequence (us), 0 while unknown.
  double period_us() const noexcept;

 private:
  void accept(const SamplePayload& s, std::uint64_t samples, bool resync, OrderResult& r) noexcept;
  bool fits(double dt, double n) const noexcept;

  SequenceOptions options_;
  bool have_last_{false};       // a reference frame of the current sequence
  bool have_clock_{false};      // last_timestamp_ / extended_ are valid (survives reset())
  std::uint16_t last_counter_{0};
  std::uint32_t last_timestamp_{0};
  std::uint64_t extended_{0};   // last accepted timestamp, extended to 64 bits
  // The current sequence's start (extended time and sample index), for its period.
  std::int64_t seq_start_us_{0};
  std::uint64_t seq_samples_{0};  // samples since the start (counter steps, losses included)
  bool have_candidate_{false};
  std::uint16_t candidate_counter_{0};
  std::uint32_t candidate_timestamp_{0};
  bool have_phase_{false};
  std::uint16_t phase_counter_{0};
  std::uint32_t phase_timestamp_{0};
  std::array<std::uint32_t, 3> phase_{};
};

}  // namespace gyroless::can
