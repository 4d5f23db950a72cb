#include "gyroless/daemon/engine.hpp"

#include <time.h>

#include <algorithm>
#include <array>
#include <cmath>

namespace gyroless {

std::int64_t monotonic_ns() noexcept {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

double monotonic_s() noexcept { return static_cast<double>(monotonic_ns()) * 1e-9; }

namespace {
// A set member's timestamp may differ from the set's by the wire's resolution (1 µs).
constexpr double kClockTolerance = 1.5e-6;
}  // namespace

namespace {
bool same_output(const can::RateOutputOptions& a, const can::RateOutputOptions& b) noexcept {
  return a.node_id == b.node_id && a.canas.in_order() == b.canas.in_order() &&
         a.send_canas == b.send_canas && a.send_rate_state == b.send_rate_state &&
         a.send_roll_state == b.send_roll_state && a.canas.roll_angle == b.canas.roll_angle &&
         a.clusters_configured == b.clusters_configured;
}
}  // namespace

Engine::Engine(const Config& config, LiveCounters& counters, OutputSink& sink,
               EngineObserver* observer, double now, const Engine* previous)
    : config_(config),
      counters_(counters),
      sink_(sink),
      observer_(observer),
      intake_(config_.intake_specs(), config_.can.intake),
      pipeline_(config_),
      averager_(config_.can.output_every),
      rates_(config_.rate_output_options()),
      health_out_(config_.can.output.node_id),
      health_(config_),
      stale_(config_.clusters.size(), 0),
      started_(now),
      health_grid_(config_.can.health_period_s) {
  health_grid_.start(now);
  if (previous != nullptr) {
    if (same_output(previous->rates_.options(), rates_.options())) rates_ = previous->rates_;
    if (previous->config_.can.output.node_id == config_.can.output.node_id) {
      health_out_ = previous->health_out_;
      // The new period runs from the next health frame the old grid had scheduled.
      health_grid_.start(previous->next_health());
    }
  }
}

bool Engine::is_stale(std::size_t i, double now) const noexcept {
  // A cluster is waited for during one stale timeout after the later of its own last good
  // sample and the moment the traffic (re)started: the first good sample of any cluster, at
  // start or after every cluster had fallen silent (a bus outage). So the clusters that happen
  // to send second after a start or an outage are waited for, not dropped from the first sets.
  // Before any traffic no cluster is stale.
  if (traffic_start_ < 0.0) return false;
  const double since =
      health_.seen(i) ? std::max(health_.last_good(i), traffic_start_) : traffic_start_;
  return now - since > config_.can.stale_timeout_s;
}

can::DaemonState Engine::state(double now) const noexcept {
  if (!have_published_) return can::DaemonState::kStarting;
  if (now - last_publish_ > config_.can.stale_timeout_s) return can::DaemonState::kNoOutput;
  return daemon_state_of(last_quality_);
}

can::IntakeResult Engine::on_frame(const can::Frame& frame, double now) noexcept {
  ++counters_.frames_in;
  can::Sample sample;
  const can::IntakeResult r = intake_.push(frame, sample);
  if (r.abandoned_partial) {
    counters_.rejected.add(can::Reject::kSegmentMissing);
    if (observer_ != nullptr) observer_->rejected(r.cluster_id, can::Reject::kSegmentMissing);
  }
  switch (r.disposition) {
    case can::Disposition::kIgnored: ++counters_.ignored; break;
    case can::Disposition::kPending: break;
    case can::Disposition::kRejected:
      counters_.rejected.add(r.reject);
      if (observer_ != nullptr) observer_->rejected(r.cluster_id, r.reject);
      break;
    case can::Disposition::kSample:
      ++counters_.samples;
      counters_.missing += sample.missing_before;
      assemble(sample, now);
      break;
  }
  return r;
}

bool Engine::complete(double now) const noexcept {
  bool any = false;
  for (std::size_t i = 0; i < stale_.size(); ++i) {
    if (pipeline_.pending_has(i)) {
      any = true;
    } else if (!is_stale(i, now)) {
      return false;  // waiting for this one
    }
  }
  return any;
}

void Engine::assemble(const can::Sample& s, double now) noexcept {
  const std::size_t index = s.cluster_index;
  // Every cluster was stale (none sent for a stale timeout since the traffic started), or this
  // is the first sample ever: the traffic (re)starts now (is_stale). O(1): the latest of all
  // the clusters' "since" times is max(last_sample_, traffic_start_).
  if (traffic_start_ < 0.0 ||
      now - std::max(last_sample_, traffic_start_) > config_.can.stale_timeout_s) {
    traffic_start_ = now;
  }
  last_sample_ = now;
  health_.good_sample(index, now);
  if (stale_[index] != 0) {
    stale_[index] = 0;
    if (observer_ != nullptr) observer_->cluster_stale(index, s.cluster_id, false);
  }
  // The set is the counter: a member is pushed with the set's time, so that the pipeline
  // groups it with the rest even if its clock is a microsecond off.
  double t = s.t;
  const bool member = pipeline_.pending() && s.counter == pending_counter_;
  if (member) {
    t = pipeline_.pending_time();
    if (std::abs(s.t - t) > kClockTolerance) ++counters_.clock_mismatch;
  }
  const bool was_pending = pipeline_.pending();
  const std::int64_t started = monotonic_ns();
  const auto pushed = pipeline_.push(s.cluster_id, t, s.y, s.phase_rad, s.excluded_channels);
  switch (pushed.status) {
    case PushStatus::kAccepted: break;
    case PushStatus::kDuplicate: ++counters_.duplicates; return;
    case PushStatus::kTimeBackwards: ++counters_.late; return;
    case PushStatus::kUnknownCluster:  // the intake knows the same clusters
    case PushStatus::kTimeNotFinite: return;
  }
  if (pushed.emitted != nullptr) {
    ++counters_.sets_superseded;
    estimated(pushed.emitted, now, started);
  }
  if (!was_pending || pushed.emitted != nullptr) {  // this sample began a new set
    pending_counter_ = s.counter;
    deadline_ = now + config_.can.deadline_s;
  }
  // A set that is complete because a cluster went stale says so now, not at the next tick: a
  // daemon busy with a backlog may not tick for a while, and the stale cluster's return must
  // then be reported too.
  update_stale(now);
  if (complete(now)) {
    const std::int64_t t0 = monotonic_ns();
    const Estimate* e = pipeline_.flush();
    ++counters_.sets_complete;
    estimated(e, now, t0);
  }
}

void Engine::estimated(const Estimate* e, double now, std::int64_t started_ns) noexcept {
  if (e == nullptr) return;
  if (observer_ != nullptr) {
    for (const auto& ev : pipeline_.fdir_events()) observer_->fdir_event(ev);
  }
  const auto ns = static_cast<std::uint64_t>(std::max<std::int64_t>(0, monotonic_ns() - started_ns));
  counters_.estimation_ns += ns;
  counters_.estimation_max_ns = std::max(counters_.estimation_max_ns, ns);
  ++counters_.estimates;
  // Like the replay: an estimator still filling its window has no estimate and no time yet.
  if (e->quality == Quality::kInvalid && (e->flags & kFlagWarmingUp) != 0) {
    ++counters_.warming_up;
    return;
  }
  if (pipeline_.filtering() && e->usable()) {
    roll_sum_ += pipeline_.roll().rad;
    roll_sigma_sum_ += pipeline_.roll().sigma_rad;
    ++roll_count_;
  }
  if (const Estimate* out = averager_.add(*e)) {
    const can::RollValue roll =
        roll_count_ > 0 ? can::RollValue{roll_sum_ / roll_count_, roll_sigma_sum_ / roll_count_}
                        : can::RollValue{std::nan(""), std::nan("")};
    roll_sum_ = 0.0;
    roll_sigma_sum_ = 0.0;
    roll_count_ = 0;
    publish(*out, now, pipeline_.filtering() ? &roll : nullptr);
  }
}

void Engine::publish(const Estimate& e, double now, const can::RollValue* roll) noexcept {
  std::array<can::Frame, can::RateOutput::kMaxFrames> frames;
  const std::size_t k = rates_.encode(e, frames, roll);
  sink_.send_burst(std::span<const can::Frame>(frames.data(), k));
  ++counters_.published;
  have_published_ = true;
  last_quality_ = e.quality;
  last_publish_ = now;
  const can::DaemonState st = state(now);
  if (st != last_state_) {
    last_state_ = st;
    if (observer_ != nullptr) observer_->state_changed(st);
  }
}

void Engine::update_stale(double now) noexcept {
  for (std::size_t i = 0; i < stale_.size(); ++i) {
    const bool s = is_stale(i, now);
    if (s && stale_[i] == 0) {
      stale_[i] = 1;
      if (observer_ != nullptr) observer_->cluster_stale(i, config_.clusters[i].id, true);
    }
  }
}

void Engine::on_tick(double now) noexcept {
  update_stale(now);
  if (pipeline_.pending()) {
    if (now >= deadline_) {
      const std::int64_t t0 = monotonic_ns();
      const Estimate* e = pipeline_.flush();
      ++counters_.sets_deadline;
      estimated(e, now, t0);
    } else if (complete(now)) {  // the cluster we waited for went stale
      const std::int64_t t0 = monotonic_ns();
      const Estimate* e = pipeline_.flush();
      ++counters_.sets_complete;
      estimated(e, now, t0);
    }
  }
  const can::DaemonState st = state(now);
  if (st != last_state_) {
    last_state_ = st;
    if (observer_ != nullptr) observer_->state_changed(st);
  }
  if (health_grid_.due(now)) send_health(now);
}

void Engine::flush(double now) noexcept {
  if (!pipeline_.pending()) return;
  const std::int64_t t0 = monotonic_ns();
  const Estimate* e = pipeline_.flush();
  ++counters_.sets_deadline;
  estimated(e, now, t0);
}

void Engine::send_health(double now, const can::DaemonState* state_override) noexcept {
  can::Health h;
  h.state = state_override != nullptr ? *state_override : state(now);
  h.frames_received = static_cast<std::uint32_t>(counters_.frames_in - counters_.ignored);
  h.frames_rejected = static_cast<std::uint32_t>(counters_.rejected.total());
  h.samples_missing = static_cast<std::uint32_t>(counters_.missing);
  h.estimates_published = static_cast<std::uint32_t>(counters_.published);
  const can::Frame f =
      encode_health_page(health_out_, h, health_.update(now, pipeline_, intake_.cluster_counters()));
  sink_.begin_burst();
  sink_.send(f);
  ++counters_.health_frames;
  // Keep the grid t0 + k * period (a period without a tick is skipped, not made up).
  if (health_grid_.due(now)) health_grid_.advance(now);
}

}  // namespace gyroless
