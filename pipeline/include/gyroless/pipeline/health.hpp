// Health bookkeeping for the health frame (docs/protocol.md, "Health"), shared by the replay's
// output log (sample time) and the live daemon (monotonic time): per cluster, when its last
// good sample arrived and what state it is in. No allocation after construction.
#pragma once

#include "gyroless/can/intake.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/config/config.hpp"
#include "gyroless/estimator/estimate.hpp"
#include "gyroless/pipeline/pipeline.hpp"

#include <cstddef>
#include <span>
#include <vector>

namespace gyroless {

/// The daemon state a published estimate stands for.
can::DaemonState daemon_state_of(Quality q) noexcept;

/// Encodes the next health page: `page` holds the state and counters; clusters_configured,
/// first_index (the encoder's page cycling) and the page's entries are filled in from
/// `entries` (one per configured cluster).
can::Frame encode_health_page(can::HealthOutput& encoder, can::Health page,
                              std::span<const can::HealthEntry> entries) noexcept;

class HealthTracker {
 public:
  /// One entry per configured cluster, in configuration order; stale after
  /// config.can.stale_timeout_s without a good sample.
  explicit HealthTracker(const Config& config);

  /// Cluster `index` delivered a good sample at time `now` (any one time base per tracker).
  void good_sample(std::size_t index, double now) noexcept {
    last_good_[index] = now;
    seen_[index] = 1;
  }
  bool seen(std::size_t index) const noexcept { return seen_[index] != 0; }
  /// When cluster `index` last delivered a good sample (meaningless while !seen(index)).
  double last_good(std::size_t index) const noexcept { return last_good_[index]; }
  /// No good sample yet, or none for longer than the stale timeout.
  bool stale(std::size_t index, double now) const noexcept {
    return seen_[index] == 0 || now - last_good_[index] > stale_s_;
  }
  double stale_timeout_s() const noexcept { return stale_s_; }
  std::size_t size() const noexcept { return entries_.size(); }

  /// Recomputes every entry at time `now`: the last rejection of the cluster's frames
  /// (sensor fault / bad frames), unseen, stale, excluded from the pipeline's last instant, or
  /// ok. `intake` may be empty (SAMPLES.csv input: no frame checks).
  std::span<const can::HealthEntry> update(double now, const Pipeline& pipeline,
                                           std::span<const can::ClusterIntakeCounters> intake) noexcept;
  std::span<const can::HealthEntry> entries() const noexcept { return entries_; }

 private:
  double stale_s_;
  std::vector<double> last_good_;
  std::vector<unsigned char> seen_;
  std::vector<can::HealthEntry> entries_;
};

}  // namespace gyroless
