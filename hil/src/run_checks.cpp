// `gyroless-hil run`'s verdicts: the daemon log's counters (rejections by kind, frames out,
// samples missing) and the scenario's expect.toml checked against what the run saw.
#include "gyroless/hil/run.hpp"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <string_view>

namespace gyroless::hil {
namespace {

double share(std::uint64_t n, std::uint64_t d) {
  return d ? static_cast<double>(n) / static_cast<double>(d) : 0.0;
}

}  // namespace

std::vector<std::pair<std::string, std::uint64_t>> count_rejections(const std::string& log_path,
                                                                    bool* found) {
  // The live daemon's "final counters: ... rejected 10 [counter-jump 10, bad-crc 2], ..." line
  // wins (it logs only the first rejection of each kind); else one "rejected frame: KIND (" line
  // per frame, as gyrolessd --replay logs them.
  std::map<std::string, std::uint64_t> by, final_by;
  bool any = false, have_final = false;
  std::ifstream in(log_path);
  std::string line;
  static constexpr std::string_view kKey = "rejected frame: ";
  static constexpr std::string_view kFinal = "final counters:";
  while (std::getline(in, line)) {
    if (const std::size_t f = line.find(kFinal); f != std::string::npos) {
      const std::size_t r = line.find(" rejected ", f);
      if (r == std::string::npos) continue;
      final_by.clear();
      have_final = true;
      const std::size_t open = line.find('[', r);
      const std::size_t comma = line.find(',', r);
      if (open == std::string::npos || (comma != std::string::npos && comma < open)) continue;
      const std::size_t close = line.find(']', open);
      std::istringstream items(line.substr(open + 1, close - open - 1));
      std::string item;
      while (std::getline(items, item, ',')) {
        std::istringstream kv(item);
        std::string kind;
        std::uint64_t n = 0;
        if (kv >> kind >> n) final_by[kind] += n;
      }
      continue;
    }
    const std::size_t p = line.find(kKey);
    if (p == std::string::npos) continue;
    const std::size_t st = p + kKey.size();
    const std::size_t e = line.find(' ', st);
    ++by[line.substr(st, e == std::string::npos ? std::string::npos : e - st)];
    any = true;
  }
  if (have_final) {
    if (found) *found = true;
    return {final_by.begin(), final_by.end()};
  }
  if (found) *found = any;
  return {by.begin(), by.end()};
}

std::optional<std::uint64_t> count_frames_out(const std::string& log_path) {
  std::ifstream in(log_path);
  std::string line;
  std::optional<std::uint64_t> out;
  while (std::getline(in, line)) {
    const std::size_t f = line.find("final counters:");
    if (f == std::string::npos) continue;
    const std::size_t p = line.find("; out ", f);
    if (p == std::string::npos) continue;
    std::size_t e = p + 6;
    while (e < line.size() && std::isdigit(static_cast<unsigned char>(line[e]))) ++e;
    if (e > p + 6) out = std::stoull(line.substr(p + 6, e - p - 6));
  }
  return out;
}

std::optional<std::uint64_t> count_missing(const std::string& log_path) {
  std::ifstream in(log_path);
  std::string line;
  std::optional<std::uint64_t> live, replay;
  // The number before `suffix`, searched from `from`.
  const auto number_before = [](const std::string& l, std::size_t from,
                                std::string_view suffix) -> std::optional<std::uint64_t> {
    const std::size_t p = l.find(suffix, from);
    if (p == std::string::npos || p == 0) return std::nullopt;
    std::size_t b = p;
    while (b > 0 && std::isdigit(static_cast<unsigned char>(l[b - 1]))) --b;
    if (b == p) return std::nullopt;
    return std::stoull(l.substr(b, p - b));
  };
  while (std::getline(in, line)) {
    if (const std::size_t f = line.find("final counters:"); f != std::string::npos) {
      if (auto n = number_before(line, f, " missing,")) live = n;
    } else if (const std::size_t c = line.find("candump: "); c != std::string::npos) {
      if (auto n = number_before(line, c, " lost (counter gaps)")) replay = n;
    }
  }
  return live ? live : replay;
}

std::vector<CheckResult> check_expectation(const Expectation& e, const RunObservation& o) {
  std::vector<CheckResult> out;
  // Rejections by kind (exact) and in all.
  std::uint64_t seen_total = 0;
  for (const auto& [k, n] : o.rejected_by_kind) seen_total += n;
  if (o.have_rejected_by_kind || e.rejected.empty()) {
    for (const auto& [kind, n] : e.rejected) {
      std::uint64_t seen = 0;
      for (const auto& [k, m] : o.rejected_by_kind)
        if (k == kind) seen = m;
      const bool ok = seen >= n && seen <= n + e.rejected_slack;
      out.push_back({fmt::format("rejected as {}", kind),
                     fmt::format("{} (expected {}{})", seen, n,
                                 e.rejected_slack ? fmt::format(" + up to {}", e.rejected_slack)
                                                  : std::string()),
                     ok});
    }
    out.push_back({"rejected frames in all (daemon log)",
                   fmt::format("{} (expected {}{})", seen_total, e.rejected_total,
                               e.rejected_slack ? fmt::format(" .. {}", e.rejected_total +
                                                                          e.rejected_slack)
                                                : std::string()),
                   seen_total >= e.rejected_total &&
                       seen_total <= e.rejected_total + e.rejected_slack});
  } else {
    out.push_back({"rejected frames by kind", "the daemon log names no rejected frame", false});
  }
  if (o.rejected_total)
    out.push_back({"rejected frames in all (last health frame)",
                   fmt::format("{} (expected {} .. {})", *o.rejected_total, e.rejected_total,
                               e.rejected_total + e.rejected_slack),
                   *o.rejected_total >= e.rejected_total &&
                       *o.rejected_total <= e.rejected_total + e.rejected_slack});
  if (e.samples_missing) {
    out.push_back({"samples counted as lost (counter gaps, daemon log)",
                   o.samples_missing ? fmt::format("{} (expected {})", *o.samples_missing,
                                                   *e.samples_missing)
                                     : std::string("the daemon log does not say"),
                   o.samples_missing && *o.samples_missing == *e.samples_missing});
  }
  // Estimates in all.
  std::uint64_t usable = 0;
  for (const MatchedRow& r : o.rows) usable += std::isfinite(r.estimate[0]) ? 1u : 0u;
  const auto instants = static_cast<std::uint64_t>(std::llround(e.duration_s * e.rate_hz));
  out.push_back({"usable estimates",
                 fmt::format("{} of {} sample instants ({:.1f} %, at least {:.1f} %)", usable,
                             instants, 100.0 * share(usable, instants),
                             100.0 * e.min_estimates_share),
                 share(usable, instants) >= e.min_estimates_share});
  // Clusters fused.
  for (const auto& w : e.fused) {
    std::uint64_t n = 0, hit = 0;
    for (std::size_t i = 0; i < o.rows.size(); ++i) {
      if (o.rows[i].t < w.from_s || o.rows[i].t >= w.to_s) continue;
      ++n;
      if (i < o.clusters_fused.size() && o.clusters_fused[i] == w.clusters) ++hit;
    }
    out.push_back({fmt::format("{} clusters fused in [{:.4g}, {:.4g}) s", w.clusters, w.from_s,
                               std::min(w.to_s, e.duration_s)),
                   fmt::format("{} of {} estimates ({:.1f} %, at least {:.1f} %)", hit, n,
                               100.0 * share(hit, n), 100.0 * w.min_share),
                   n > 0 && share(hit, n) >= w.min_share});
  }
  // Estimates with a sensor isolated (bit 11, sensor-isolated).
  for (const auto& w : e.isolated) {
    std::uint64_t n = 0, hit = 0;
    for (std::size_t i = 0; i < o.rows.size(); ++i) {
      if (o.rows[i].t < w.from_s || o.rows[i].t >= w.to_s) continue;
      ++n;
      if (i < o.flags.size() && (o.flags[i] & (1u << 11)) != 0) ++hit;
    }
    out.push_back({fmt::format("sensor-isolated in [{:.4g}, {:.4g}) s", w.from_s,
                               std::min(w.to_s, e.duration_s)),
                   fmt::format("{} of {} estimates ({:.1f} %, at least {:.1f} %)", hit, n,
                               100.0 * share(hit, n), 100.0 * w.min_share),
                   n > 0 && share(hit, n) >= w.min_share});
  }
  // Gaps (link down): only over a bus.
  for (const auto& g : e.gaps) {
    std::uint64_t n = 0;
    for (const MatchedRow& r : o.rows)
      if (r.t >= g.from_s && r.t < g.to_s && std::isfinite(r.estimate[0])) ++n;
    const auto inst = static_cast<std::uint64_t>(std::llround((g.to_s - g.from_s) * e.rate_hz));
    CheckResult c{fmt::format("no estimates in [{:.4g}, {:.4g}) s (interface down)", g.from_s,
                              g.to_s),
                  fmt::format("{} estimates for {} instants (at most {:.1f} %)", n, inst,
                              100.0 * g.max_share),
                  share(n, inst) <= g.max_share};
    if (!o.live) {
      c.skipped = true;
      c.passed = true;
      c.detail = "skipped: offline, the interface was not taken down";
    }
    out.push_back(c);
  }
  // Accuracy.
  for (const auto& a : e.accuracy) {
    for (const auto& [axis, limit] : a.max_rms) {
      const auto ai = axis_index(axis);
      if (!ai) {
        out.push_back({"accuracy", "unknown axis " + axis, false});
        continue;
      }
      double sq = 0.0;
      std::uint64_t n = 0;
      for (const MatchedRow& r : o.rows) {
        if (r.t < a.from_s || r.t >= a.to_s || !std::isfinite(r.estimate[*ai])) continue;
        const double d = r.estimate[*ai] - r.truth[*ai];
        sq += d * d;
        ++n;
      }
      const double rms = n ? std::sqrt(sq / static_cast<double>(n)) : std::nan("");
      out.push_back({fmt::format("RMS error of {} in [{:.4g}, {:.4g}) s", axis, a.from_s,
                                 std::min(a.to_s, e.duration_s)),
                     fmt::format("{:.4g} {} (limit {:.4g}, {} estimates)", rms,
                                 kAxisUnits[*ai], limit, n),
                     n > 0 && rms <= limit});
    }
  }
  if (o.live) {
    out.push_back({"daemon stopped cleanly by SIGTERM", fmt::format("exit status {}", o.daemon_exit),
                   o.daemon_exit == 0});
    out.push_back({"capture socket overflow", fmt::format("{} frames lost", o.capture_overflow),
                   o.capture_overflow == 0});
  }
  return out;
}

}  // namespace gyroless::hil
