#include "gyroless/pipeline/pipeline.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace gyroless {

const char* to_string(PushStatus s) noexcept {
  switch (s) {
    case PushStatus::kAccepted: return "accepted";
    case PushStatus::kUnknownCluster: return "unknown cluster";
    case PushStatus::kTimeNotFinite: return "time not finite";
    case PushStatus::kTimeBackwards: return "time going backwards";
    case PushStatus::kDuplicate: return "duplicate sample";
  }
  return "?";
}

namespace {
std::size_t checked_count(const Config& config) {
  if (config.clusters.empty()) {
    throw std::invalid_argument("gyroless::Pipeline: the configuration has no clusters");
  }
  return config.clusters.size();
}
}  // namespace

Pipeline::Pipeline(const Config& config)
    : index_of_(std::size_t{1} << 16, -1),
      fuser_(checked_count(config), config.fusion),
      expected_(static_cast<int>(config.clusters.size())) {
  const std::size_t n = config.clusters.size();
  clusters_.resize(n);
  cluster_counters_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const ClusterConfig& c = config.clusters[i];
    if (index_of_[c.id] >= 0) {
      throw std::invalid_argument("gyroless::Pipeline: duplicate cluster id " +
                                  std::to_string(c.id));
    }
    index_of_[c.id] = static_cast<std::int32_t>(i);
    ClusterSlot& s = clusters_[i];
    s.id = c.id;
    s.geometry = c.geometry;
    s.mount = c.mount;
    s.cluster_from_body = c.mount.body_from_cluster.transpose();
    s.correction = c.correction;
    EstimatorOptions options = config.estimator;
    if (c.calibrated_sensor) options.sensor = *c.calibrated_sensor;
    // The filter (forward or smoother) fuses only the estimates' white part, so it needs
    // their static part; without it nothing reads it, and it is not computed.
    options.static_covariance = config.filter.mode != FilterMode::kOff;
    s.estimator = make_estimator(config.method, c.geometry, options);
    if (!s.estimator) {
      throw std::invalid_argument("gyroless::Pipeline: no estimator for method " +
                                  std::string(to_string(config.method)));
    }
    cluster_counters_[i].id = c.id;
  }
  body_.resize(n);
  fuse_in_.resize(n);
  fuse_index_.resize(n);
  fuse_rejected_ = std::make_unique<bool[]>(n);
  last_present_ = std::make_unique<bool[]>(n);
  last_rejected_ = std::make_unique<bool[]>(n);
  events_.resize(std::max<std::size_t>(64, 8 * n));
  if (config.filter.mode == FilterMode::kForward) filter_.emplace(config.filter);
}

Pipeline::~Pipeline() = default;
Pipeline::Pipeline(Pipeline&&) noexcept = default;
Pipeline& Pipeline::operator=(Pipeline&&) noexcept = default;

int Pipeline::cluster_index(std::uint16_t id) const noexcept { return index_of_[id]; }

bool Pipeline::in_pending(double t) const noexcept {
  return pending_ && std::abs(t - instant_t_) <= kInstantTolerance;
}

Pipeline::PushResult Pipeline::push(std::uint16_t cluster_id, double t,
                                    const Channels& y) noexcept {
  return push_impl(cluster_id, t, y, nullptr, 0);
}

Pipeline::PushResult Pipeline::push(std::uint16_t cluster_id, double t, const Channels& y,
                                    const Vec3& phase_rad,
                                    std::uint32_t excluded_channels) noexcept {
  return push_impl(cluster_id, t, y, &phase_rad, excluded_channels);
}

Pipeline::PushResult Pipeline::push_impl(std::uint16_t cluster_id, double t, const Channels& y,
                                         const Vec3* phase_rad,
                                         std::uint32_t excluded_channels) noexcept {
  PushResult result;
  const std::int32_t idx = index_of_[cluster_id];
  if (idx < 0) {
    ++counters_.unknown_cluster;
    result.status = PushStatus::kUnknownCluster;
    return result;
  }
  if (!std::isfinite(t)) {
    ++counters_.time_not_finite;
    result.status = PushStatus::kTimeNotFinite;
    return result;
  }
  if (pending_ || have_last_) {
    const bool same_instant = std::abs(t - instant_t_) <= kInstantTolerance;
    if (t < instant_t_ - kInstantTolerance || (same_instant && !pending_)) {
      // Before the current instant, or in an instant that was already emitted.
      ++counters_.time_backwards;
      result.status = PushStatus::kTimeBackwards;
      return result;
    }
    if (same_instant && clusters_[static_cast<std::size_t>(idx)].present) {
      ++counters_.duplicates;
      result.status = PushStatus::kDuplicate;
      return result;
    }
    if (!same_instant && pending_) result.emitted = complete();
  }
  if (!pending_) {
    pending_ = true;
    instant_t_ = t;
  }
  ClusterSlot& s = clusters_[static_cast<std::size_t>(idx)];
  s.present = true;
  s.sample.t = t;
  s.sample.y = y;
  if (s.correction) s.correction->apply(s.sample.y);
  s.sample.phase_rad = phase_rad != nullptr ? *phase_rad : s.geometry.phase_at(t);
  s.sample.excluded_channels = excluded_channels;
  ++counters_.samples;
  ++cluster_counters_[static_cast<std::size_t>(idx)].samples;
  return result;
}

const Estimate* Pipeline::flush() noexcept {
  if (!pending_) return nullptr;
  return complete();
}

std::uint8_t Pipeline::isolated_sensors(std::size_t i) const noexcept {
  const std::uint32_t channels = clusters_[i].estimator->isolated_channels() |
                                 (last_present_[i] ? body_[i].excluded_channels : 0u);
  std::uint8_t mask = 0;
  for (int k = 0; k < kSensors; ++k)
    if ((channels >> (3 * k)) & 7u) mask = static_cast<std::uint8_t>(mask | (1u << k));
  return mask;
}

const Estimate* Pipeline::complete() noexcept {
  std::size_t m = 0;
  n_events_ = 0;
  double tag_offset = 0.0;  // sum over usable estimates of (estimate time - sample time)
  std::size_t tagged = 0;
  for (std::size_t i = 0; i < clusters_.size(); ++i) {
    ClusterSlot& s = clusters_[i];
    last_present_[i] = s.present;
    last_rejected_[i] = false;
    if (!s.present) {
      ++cluster_counters_[i].missing;
      continue;
    }
    Vec3 hint_cluster;
    const Vec3* hint = nullptr;
    if (have_hint_) {
      hint_cluster = s.cluster_from_body * hint_body_;
      hint = &hint_cluster;
    }
    const Estimate e = s.estimator->update(s.sample, hint);
    for (const FdirEvent& ev : s.estimator->events()) {
      if (n_events_ < events_.size()) events_[n_events_++] = ClusterFdirEvent{s.id, ev};
    }
    if (!e.usable()) {
      ++cluster_counters_[i].invalid;
    } else {
      tag_offset += e.t - s.sample.t;
      ++tagged;
    }
    body_[i] = to_body(e, s.mount);
    fuse_in_[m] = body_[i];
    fuse_index_[m] = i;
    fuse_rejected_[m] = false;
    ++m;
    s.present = false;
  }
  fused_ = fuser_.fuse(std::span<const Estimate>(fuse_in_.data(), m),
                       std::span<bool>(fuse_rejected_.get(), m), expected_);
  // The fused estimate belongs to the instant's time, shifted by how far the estimators tagged
  // their estimates from their samples: zero for the single-sample methods, the
  // cos^2-weighted window time for Merhav (docs/estimators.md).
  fused_.t = instant_t_ + (tagged > 0 ? tag_offset / static_cast<double>(tagged) : 0.0);
  if (filter_) {
    // The filter fuses the usable estimates and passes the others through unchanged; its
    // rate is the next instant's hint, so the sign of an ambiguous sample follows it.
    const FilteredEstimate f = filter_->update(fused_);
    count_filter_step(counters_, f, filter_->last_fused());
    fused_ = f.estimate;
    roll_ = RollAngle{f.roll_rad, f.roll_sigma_rad};
  }
  for (std::size_t k = 0; k < m; ++k) {
    const std::size_t i = fuse_index_[k];
    last_rejected_[i] = fuse_rejected_[k];
    if (fuse_rejected_[k] && fuse_in_[k].usable()) ++cluster_counters_[i].rejected;
  }
  ++counters_.outputs;
  switch (fused_.quality) {
    case Quality::kGood: ++counters_.outputs_good; break;
    case Quality::kDegraded: ++counters_.outputs_degraded; break;
    case Quality::kInvalid: ++counters_.outputs_invalid; break;
  }
  if (fused_.usable()) {
    hint_body_ = fused_.w;
    have_hint_ = true;
  }
  pending_ = false;
  have_last_ = true;
  return &fused_;
}

void count_filter_step(PipelineCounters& c, const FilteredEstimate& f, bool fused) noexcept {
  if (!fused) return;
  ++c.filter_fused;
  if (f.estimate.flags & kFlagFilterReset) {
    ++c.filter_restarts;
  } else if (f.inflation > 1.0) {
    ++c.filter_opened;
  }
}

FilterActivity filter_activity(const PipelineCounters& now, const PipelineCounters& before) noexcept {
  const bool restarted = now.filter_fused < before.filter_fused ||
                         now.filter_opened < before.filter_opened ||
                         now.filter_restarts < before.filter_restarts;
  const auto since = [&](std::uint64_t n, std::uint64_t b) { return restarted ? n : n - b; };
  return FilterActivity{since(now.filter_fused, before.filter_fused),
                        since(now.filter_opened, before.filter_opened),
                        since(now.filter_restarts, before.filter_restarts)};
}

void Pipeline::reset() noexcept {
  for (auto& s : clusters_) {
    s.present = false;
    s.estimator->reset();
  }
  pending_ = false;
  have_last_ = false;
  have_hint_ = false;
  if (filter_) filter_->reset();
  roll_ = RollAngle{};
}

std::string describe_fdir_event(std::uint16_t cluster, const FdirEvent& e, bool* warning) {
  static constexpr const char* kNames[kSensors] = {"F0", "F1", "F2", "F3", "V1", "V2", "V3"};
  std::string who = std::string("cluster ") + std::to_string(cluster) + ": " +
                    kNames[e.sensor < kSensors ? e.sensor : 0];
  if (e.axes != 7u) {
    for (int a = 0; a < 3; ++a)
      if (e.axes & (1u << a)) who += std::string(".") + "xyz"[a];
  }
  char at[64];
  std::snprintf(at, sizeof at, " at t = %.6f s", e.t);
  char stat[64];
  std::snprintf(stat, sizeof stat, " (outlier statistic %.4g)", e.statistic);
  bool warn = true;
  std::string text;
  switch (e.kind) {
    case FdirEvent::Kind::kIsolated:
      text = who + " isolated" + at + stat +
             ": left out of its estimates until it agrees with the others again";
      break;
    case FdirEvent::Kind::kStuck:
      text = who + " stuck" + at +
             " (its outputs stopped changing where the fit says they change): left out of its "
             "estimates until it moves and agrees again";
      break;
    case FdirEvent::Kind::kLatched:
      text = who + " latched out" + at + (e.statistic > 0.0 ? std::string(stat) : std::string()) +
             " after repeated failures: left out of its estimates until the daemon restarts";
      break;
    case FdirEvent::Kind::kReadmitted:
      text = who + " readmitted" + at + " (consistent with the others again)";
      warn = false;
      break;
    case FdirEvent::Kind::kStatusExcluded:
      text = who + " excluded by the frames' status bits (saturated or self-test fault) from" +
             std::string(at).substr(3);
      break;
    case FdirEvent::Kind::kStatusCleared:
      text = who + " no longer excluded by the frames' status bits" + at;
      warn = false;
      break;
  }
  if (warning != nullptr) *warning = warn;
  return text;
}

}  // namespace gyroless
