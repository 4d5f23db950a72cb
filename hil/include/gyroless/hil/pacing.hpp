// The pacing core of `gyroless-hil replay`: absolute deadlines from a candump log's timestamps,
// sleeping until each one (clock_nanosleep TIMER_ABSTIME on CLOCK_MONOTONIC, then a short spin),
// bounded retries when the transmit queue is full, and lateness statistics. Independent of the
// socket: the frames go to a FrameSink, time comes from a PacingClock (both replaceable in tests).
#pragma once

#include "gyroless/can/frame.hpp"

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

namespace gyroless::hil {

/// Deadline of a frame stamped ts_us when the first frame (stamped ts0_us) is due at start_ns,
/// played `speed` times faster than real time: start + (ts - ts0) * 1000 / speed ns. Frames
/// stamped before ts0 are due at start.
std::int64_t deadline_ns(std::int64_t start_ns, std::uint64_t ts0_us, std::uint64_t ts_us,
                         double speed) noexcept;

/// Lateness (how far behind its deadline each frame was sent), ns. Keeps every value (reserve
/// the frame count up front: add() then does not allocate).
class LatenessStats {
 public:
  void reserve(std::size_t n) { values_.reserve(n); }
  void add(std::int64_t late_ns);
  std::size_t count() const noexcept { return values_.size(); }
  std::int64_t max_ns() const noexcept { return max_; }
  double mean_ns() const noexcept;
  /// The q-quantile (0..1) by the nearest-rank method: the smallest value with at least
  /// ceil(q n) values at or below it. 0 when empty. Sorts a copy.
  std::int64_t quantile_ns(double q) const;

 private:
  std::vector<std::int64_t> values_;
  std::int64_t max_{0};
  double sum_{0.0};
};

enum class SinkStatus : std::uint8_t { kSent, kNoBuffer, kError };

struct SinkResult {
  SinkStatus status{SinkStatus::kSent};
  int errnum{0};
};

class FrameSink {
 public:
  virtual ~FrameSink() = default;
  virtual SinkResult send(const can::Frame& frame) noexcept = 0;
};

class PacingClock {
 public:
  virtual ~PacingClock() = default;
  virtual std::int64_t now_ns() noexcept = 0;  // monotonic
  virtual void sleep_until_ns(std::int64_t deadline) noexcept = 0;
};

/// CLOCK_MONOTONIC; sleeps with clock_nanosleep(TIMER_ABSTIME) until spin_ns before the
/// deadline, then spins on clock_gettime.
class MonotonicClock final : public PacingClock {
 public:
  explicit MonotonicClock(std::int64_t spin_ns = 50'000) noexcept : spin_ns_(spin_ns) {}
  std::int64_t now_ns() noexcept override;
  void sleep_until_ns(std::int64_t deadline) noexcept override;

 private:
  std::int64_t spin_ns_;
};

struct PacedFrame {
  std::uint64_t timestamp_us{0};  // the log's timestamp
  can::Frame frame;
};

/// Something to do at a time of the log (e.g. take the interface down).
struct PacedAction {
  std::uint64_t timestamp_us{0};
  std::function<void()> action;
  std::string what;
};

struct PacingSettings {
  double speed{1.0};                 // > 0; 2 = twice as fast as the log
  std::int64_t retry_wait_ns{100'000};   // wait between ENOBUFS retries
  std::int64_t retry_budget_ns{20'000'000};  // give a frame up (dropped) after this long
  std::int64_t start_delay_ns{0};    // the first frame is due this long after play() starts
  /// Called about every 1 % of the frames with (frames done, total).
  std::function<void(std::size_t, std::size_t)> on_progress;
};

struct PacingStats {
  std::uint64_t sent{0};
  std::uint64_t dropped{0};   // transmit queue full for longer than the retry budget
  std::uint64_t errors{0};    // other send errors (e.g. ENETDOWN while the interface is down)
  std::uint64_t retries{0};   // ENOBUFS retries, in all
  int first_errnum{0};        // errno of the first error
  std::uint64_t actions{0};
  LatenessStats lateness;     // one value per frame (sent or not)
  double wall_s{0.0};         // first deadline to the last frame
  double log_span_s{0.0};     // last - first log timestamp
};

/// Plays the frames in order, each at its deadline. `sent_realtime_ns`, when given, receives
/// CLOCK_REALTIME at each frame's send (0 for a frame not sent).
PacingStats play(std::span<const PacedFrame> frames, std::span<PacedAction> actions,
                 PacingClock& clock, FrameSink& sink, const PacingSettings& settings,
                 std::vector<std::int64_t>* sent_realtime_ns = nullptr);

}  // namespace gyroless::hil
