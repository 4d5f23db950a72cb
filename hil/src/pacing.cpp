#include "gyroless/hil/pacing.hpp"

#include <algorithm>
#include <cmath>
#include <ctime>

namespace gyroless::hil {
namespace {

std::int64_t clock_ns(clockid_t id) noexcept {
  timespec ts{};
  ::clock_gettime(id, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace

std::int64_t deadline_ns(std::int64_t start_ns, std::uint64_t ts0_us, std::uint64_t ts_us,
                         double speed) noexcept {
  if (ts_us <= ts0_us || !(speed > 0.0)) return start_ns;
  const double offset = static_cast<double>(ts_us - ts0_us) * 1000.0 / speed;
  return start_ns + static_cast<std::int64_t>(std::llround(offset));
}

void LatenessStats::add(std::int64_t late_ns) {
  if (values_.empty() || late_ns > max_) max_ = late_ns;
  values_.push_back(late_ns);
  sum_ += static_cast<double>(late_ns);
}

double LatenessStats::mean_ns() const noexcept {
  return values_.empty() ? 0.0 : sum_ / static_cast<double>(values_.size());
}

std::int64_t LatenessStats::quantile_ns(double q) const {
  if (values_.empty()) return 0;
  std::vector<std::int64_t> v = values_;
  const double n = static_cast<double>(v.size());
  auto rank = static_cast<std::size_t>(std::ceil(std::clamp(q, 0.0, 1.0) * n));
  if (rank == 0) rank = 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(rank - 1), v.end());
  return v[rank - 1];
}

std::int64_t MonotonicClock::now_ns() noexcept { return clock_ns(CLOCK_MONOTONIC); }

void MonotonicClock::sleep_until_ns(std::int64_t deadline) noexcept {
  const std::int64_t wake = deadline - spin_ns_;
  if (now_ns() < wake) {
    timespec ts{};
    ts.tv_sec = static_cast<time_t>(wake / 1'000'000'000);
    ts.tv_nsec = static_cast<long>(wake % 1'000'000'000);
    while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
      // EINTR: sleep again until the same absolute time
    }
  }
  while (now_ns() < deadline) {
  }
}

PacingStats play(std::span<const PacedFrame> frames, std::span<PacedAction> actions,
                 PacingClock& clock, FrameSink& sink, const PacingSettings& s,
                 std::vector<std::int64_t>* sent_realtime_ns) {
  PacingStats st;
  st.lateness.reserve(frames.size());
  if (sent_realtime_ns) sent_realtime_ns->assign(frames.size(), 0);
  if (frames.empty()) return st;
  const std::uint64_t ts0 = frames.front().timestamp_us;
  st.log_span_s = static_cast<double>(frames.back().timestamp_us - std::min(ts0, frames.back().timestamp_us)) * 1e-6;
  const std::int64_t start = clock.now_ns() + s.start_delay_ns;
  std::size_t next_action = 0;
  const std::size_t step = std::max<std::size_t>(1, frames.size() / 100);
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const PacedFrame& f = frames[i];
    // Actions due before this frame, at their own deadlines.
    while (next_action < actions.size() && actions[next_action].timestamp_us <= f.timestamp_us) {
      PacedAction& a = actions[next_action++];
      clock.sleep_until_ns(deadline_ns(start, ts0, a.timestamp_us, s.speed));
      if (a.action) a.action();
      ++st.actions;
    }
    const std::int64_t due = deadline_ns(start, ts0, f.timestamp_us, s.speed);
    clock.sleep_until_ns(due);
    const std::int64_t t_send = clock.now_ns();
    st.lateness.add(t_send - due);
    SinkResult r = sink.send(f.frame);
    const std::int64_t give_up = t_send + s.retry_budget_ns;
    while (r.status == SinkStatus::kNoBuffer && clock.now_ns() < give_up) {
      ++st.retries;
      clock.sleep_until_ns(std::min(give_up, clock.now_ns() + s.retry_wait_ns));
      r = sink.send(f.frame);
    }
    switch (r.status) {
      case SinkStatus::kSent:
        ++st.sent;
        if (sent_realtime_ns) (*sent_realtime_ns)[i] = clock_ns(CLOCK_REALTIME);
        break;
      case SinkStatus::kNoBuffer:
        ++st.dropped;
        if (st.first_errnum == 0) st.first_errnum = r.errnum;
        break;
      case SinkStatus::kError:
        ++st.errors;
        if (st.first_errnum == 0) st.first_errnum = r.errnum;
        break;
    }
    if (s.on_progress && ((i + 1) % step == 0 || i + 1 == frames.size()))
      s.on_progress(i + 1, frames.size());
  }
  while (next_action < actions.size()) {  // actions after the last frame
    PacedAction& a = actions[next_action++];
    clock.sleep_until_ns(deadline_ns(start, ts0, a.timestamp_us, s.speed));
    if (a.action) a.action();
    ++st.actions;
  }
  st.wall_s = static_cast<double>(clock.now_ns() - start) * 1e-9;
  return st;
}

}  // namespace gyroless::hil
