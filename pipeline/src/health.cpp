#include "gyroless/pipeline/health.hpp"

#include <algorithm>

namespace gyroless {

can::DaemonState daemon_state_of(Quality q) noexcept {
  switch (q) {
    case Quality::kGood: return can::DaemonState::kRunning;
    case Quality::kDegraded: return can::DaemonState::kDegraded;
    case Quality::kInvalid: return can::DaemonState::kNoOutput;
  }
  return can::DaemonState::kNoOutput;
}

can::Frame encode_health_page(can::HealthOutput& encoder, can::Health page,
                              std::span<const can::HealthEntry> entries) noexcept {
  const std::size_t clusters = entries.size();
  page.clusters_configured = static_cast<std::uint8_t>(std::min<std::size_t>(clusters, 255));
  page.first_index = encoder.next_first_index(clusters);
  page.entries = {};
  for (std::size_t i = 0; i < can::kHealthEntries; ++i) {
    const std::size_t c = page.first_index + i;
    if (c >= entries.size() || c >= 255) break;
    page.entries[i] = entries[c];
  }
  return encoder.encode(page);
}

HealthTracker::HealthTracker(const Config& config)
    : stale_s_(config.can.stale_timeout_s),
      last_good_(config.clusters.size(), 0.0),
      seen_(config.clusters.size(), 0),
      entries_(config.clusters.size()) {
  for (std::size_t i = 0; i < entries_.size(); ++i) entries_[i].cluster_id = config.clusters[i].id;
}

std::span<const can::HealthEntry> HealthTracker::update(
    double now, const Pipeline& pipeline,
    std::span<const can::ClusterIntakeCounters> intake) noexcept {
  for (std::size_t i = 0; i < entries_.size(); ++i) {
    can::HealthEntry& entry = entries_[i];
    const can::ClusterIntakeCounters* cc = i < intake.size() ? &intake[i] : nullptr;
    entry.problem_mask = cc != nullptr ? static_cast<std::uint8_t>(cc->problem_mask & 0x7F) : 0;
    // ... and the sensors FDIR keeps out of its estimates (or the status bits excluded).
    const std::uint8_t isolated = i < pipeline.cluster_count() ? pipeline.isolated_sensors(i) : 0;
    entry.problem_mask = static_cast<std::uint8_t>(entry.problem_mask | isolated);
    if (cc != nullptr && cc->last_reject != can::Reject::kNone) {
      const bool sensor = cc->last_reject == can::Reject::kSaturated ||
                          cc->last_reject == can::Reject::kSensorFault;
      entry.state = sensor ? can::ClusterState::kSensorFault : can::ClusterState::kBadFrames;
    } else if (seen_[i] == 0) {
      entry.state = can::ClusterState::kUnseen;
    } else if (now - last_good_[i] > stale_s_) {
      entry.state = can::ClusterState::kStale;
    } else if (i < pipeline.cluster_count() && (pipeline.rejected(i) || !pipeline.present(i))) {
      entry.state = can::ClusterState::kExcluded;
    } else if (isolated != 0) {
      entry.state = can::ClusterState::kSensorFault;  // contributing, without those sensors
    } else {
      entry.state = can::ClusterState::kOk;
    }
  }
  return entries_;
}

}  // namespace gyroless
