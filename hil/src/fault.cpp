#include "gyroless/hil/fault.hpp"

#include "gyroless/can/ids.hpp"
#include "gyroless/hil/output.hpp"

#include <spdlog/fmt/fmt.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace gyroless::hil {

std::optional<FaultKind> parse_fault(std::string_view n) noexcept {
  for (std::size_t i = 0; i < kFaultNames.size(); ++i)
    if (n == kFaultNames[i]) return static_cast<FaultKind>(i);
  return std::nullopt;
}

const char* to_string(FaultKind k) noexcept {
  const auto i = static_cast<std::size_t>(k);
  return i < kFaultNames.size() ? kFaultNames[i].data() : "?";  // literals: NUL-terminated
}

bool is_sensor_fault(FaultKind k) noexcept {
  return k == FaultKind::kStuck || k == FaultKind::kBias || k == FaultKind::kNoisy ||
         k == FaultKind::kDead || k == FaultKind::kScale;
}

double FaultOptions::magnitude() const noexcept {
  if (size != 0.0) return size;
  switch (kind) {
    case FaultKind::kBias: return 2.0;
    case FaultKind::kNoisy: return 20.0;
    case FaultKind::kScale: return 1.3;
    default: return 0.0;
  }
}

SensorFaultInjector::SensorFaultInjector(const FaultOptions& f, double noise_mps2,
                                         std::uint64_t seed)
    : f_(f),
      // The extra noise that makes the total f times the simulation's.
      extra_noise_(noise_mps2 * std::sqrt(std::max(0.0, f.magnitude() * f.magnitude() - 1.0))),
      rng_(seed ^ 0x5EA5F4017ull) {}

void SensorFaultInjector::apply(double t, Channels& y) {
  if (!is_sensor_fault(f_.kind) || t < f_.start_s) return;
  auto s = y.segment<3>(3 * f_.sensor);
  if (f_.kind == FaultKind::kStuck) {  // from start to the end of the flight
    if (!stuck_) stuck_ = Vec3(s);
    s = *stuck_;
    return;
  }
  if (t >= f_.end_s) return;
  switch (f_.kind) {
    case FaultKind::kBias: s[f_.axis] += f_.magnitude() * kStandardGravity; break;
    case FaultKind::kNoisy: {
      std::normal_distribution<double> n(0.0, extra_noise_);
      for (int a = 0; a < 3; ++a) s[a] += n(rng_);
      break;
    }
    case FaultKind::kDead: s.setZero(); break;
    case FaultKind::kScale: s *= f_.magnitude(); break;
    default: break;
  }
}

void LogFaultInjector::apply(double t, std::vector<can::LogRecord>& frames) {
  const FaultKind k = f_.kind;
  if (k == FaultKind::kBurst) {
    if (t >= f_.start_s && t < f_.end_s) {
      burst_credit_ += kFullBusFramesPerSecond * (t - last_t_);
      const std::uint64_t ts = frames.empty() ? 0 : frames.back().timestamp_us;
      while (burst_credit_ >= 1.0) {
        can::LogRecord r = frames.empty() ? can::LogRecord{} : frames.back();
        r.timestamp_us = ts;
        r.frame = can::Frame{};
        r.frame.id = kBurstId;
        r.frame.extended = true;
        r.frame.fd = true;
        r.frame.len = 64;
        for (std::size_t i = 0; i < 64; ++i)
          r.frame.data[i] = static_cast<std::uint8_t>((burst_ + i) & 0xFF);
        frames.push_back(r);
        ++burst_;
        burst_credit_ -= 1.0;
      }
    }
    last_t_ = t;
    return;
  }
  if (k != FaultKind::kCorrupt && k != FaultKind::kRepeat && k != FaultKind::kReorder) return;
  // The cluster's frame at this instant.
  std::size_t idx = frames.size();
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const can::IdInfo info = can::classify(frames[i].frame);
    if (info.type == can::FrameType::kSample && info.source == f_.cluster) idx = i;
  }
  if (held_) {  // reorder: the held frame goes after this instant's one
    can::LogRecord h = *held_;
    held_.reset();
    if (idx < frames.size()) {
      h.timestamp_us = frames[idx].timestamp_us;  // keep the log's stamps in order
      frames.insert(frames.begin() + static_cast<std::ptrdiff_t>(idx) + 1, h);
    } else {
      frames.push_back(h);
    }
    ++reordered_;
    return;
  }
  if (t < f_.start_s || idx == frames.size()) return;
  const std::uint64_t done = corrupted_ + repeated_ + reordered_;
  if (done >= static_cast<std::uint64_t>(f_.count)) return;
  if (instants_++ % 5 != 0) return;
  switch (k) {
    case FaultKind::kCorrupt:
      frames[idx].frame.data[20] ^= 0x5A;  // a count byte: only the CRC can tell
      ++corrupted_;
      break;
    case FaultKind::kRepeat:
      frames.insert(frames.begin() + static_cast<std::ptrdiff_t>(idx) + 1, frames[idx]);
      ++repeated_;
      break;
    case FaultKind::kReorder:
      held_ = frames[idx];
      frames.erase(frames.begin() + static_cast<std::ptrdiff_t>(idx));
      break;
    default: break;
  }
}

Expectation make_expectation(const std::string& scenario, const FaultOptions& f, int clusters,
                             double duration_s, double rate_hz, std::uint64_t corrupted,
                             std::uint64_t repeated, std::uint64_t reordered,
                             std::uint64_t saturated_frames, std::uint64_t silent_instants,
                             double stale_timeout_s, const std::optional<Vec3>& fault_bound) {
  Expectation e;
  e.scenario = scenario;
  e.fault = f;
  e.clusters = clusters;
  e.duration_s = duration_s;
  e.rate_hz = rate_hz;
  // Two samples of margin around every edge (the fusion deadline, the edge instant itself).
  const double m = 2.0 / rate_hz;
  // Accuracy: the fused GLS estimate must beat the paper's closed form on a single cluster
  // (README, "Accuracy": RMS 1.97 rad/s on p, 0.48 on q and r at 15 rev/s), rounded up: the
  // bound holds with one cluster and any number more.
  const std::vector<std::pair<std::string, double>> bounds = {{"p", 2.0}, {"q", 0.5}, {"r", 0.5}};
  e.accuracy.push_back({0.0, duration_s + 1.0, bounds});
  e.fused.push_back({0.0, duration_s + 1.0, clusters, 0.9});
  // Every frame the bus loses or the daemon rejects before its sequence check is a sample the
  // next frame's counter gap counts as missing: none, but for the faults below.
  e.samples_missing = 0;
  // A sensor fault: FDIR ([fdir], on in the scenario's config) isolates the sensor within
  // kIsolationAllowanceS, keeps the cluster fused without it, and the error stays near the
  // floor of the remaining sensors: at most kFaultBoundFactor x the Cramer-Rao bound with the
  // sensor's rows removed (issue #8's acceptance), whatever the cluster count.
  const double settled = f.start_s + kIsolationAllowanceS;
  const double fault_end = f.kind == FaultKind::kStuck ? duration_s + 1.0 : f.end_s;
  switch (f.kind) {
    case FaultKind::kNone: break;
    case FaultKind::kStuck:
    case FaultKind::kBias:
    case FaultKind::kNoisy:
    case FaultKind::kDead:
    case FaultKind::kScale:
      e.isolated.push_back({settled, fault_end, 0.95});
      if (fault_bound) {
        const Vec3 lim = kFaultBoundFactor * *fault_bound;
        e.accuracy.push_back({settled, fault_end, {{"p", lim[0]}, {"q", lim[1]}, {"r", lim[2]}}});
        e.notes.push_back(fmt::format(
            "Cramer-Rao bound without the sensor, RMS over [{:.4g}, {:.4g}) s: p {:.4g}, "
            "q {:.4g}, r {:.4g} rad/s; the limits are {} x it.",
            settled, std::min(fault_end, duration_s), (*fault_bound)[0], (*fault_bound)[1],
            (*fault_bound)[2], kFaultBoundFactor));
      }
      e.notes.push_back(fmt::format("A {} sensor passes every frame check: nothing is rejected. "
                                    "FDIR isolates it and the cluster stays fused without it.",
                                    to_string(f.kind)));
      break;
    case FaultKind::kSaturated:
      // The frames' status bits exclude the saturated sensor from each sample (FDIR on): the
      // frame is not rejected and the cluster stays fused without that sensor.
      e.isolated.push_back({f.start_s + m, f.end_s - m, 0.95});
      e.notes.push_back(fmt::format("{} frames carry the saturation status: the sensor is left "
                                    "out of those samples, the frames are used.",
                                    saturated_frames));
      break;
    case FaultKind::kSilent:
      e.samples_missing = silent_instants;
      e.fused = {{0.0, f.start_s - m, clusters, 0.9},
                 {f.start_s + m, f.end_s - m, clusters - 1, 0.95},
                 {f.end_s + m, duration_s + 1.0, clusters, 0.9}};
      // The first frame after the silence advances the counter by silent_instants + 1; beyond
      // [can] max_counter_gap the timestamp confirms it, so it is accepted (and the silent
      // instants are counted as missing), never rejected.
      e.notes.push_back(fmt::format("Cluster {} is silent for {:.4g} s: stale after the daemon's "
                                    "stale timeout ({} s) if that is shorter.",
                                    f.cluster, f.end_s - f.start_s, stale_timeout_s));
      break;
    case FaultKind::kCorrupt:
      e.rejected.emplace_back("bad-crc", corrupted);
      e.samples_missing = corrupted;  // the next frame's counter skips the corrupted one
      break;
    case FaultKind::kRepeat: e.rejected.emplace_back("counter-repeat", repeated); break;
    case FaultKind::kReorder:
      // The later frame of a swapped pair comes first (its predecessor counted missing), the
      // earlier one then goes backwards.
      e.rejected.emplace_back("counter-jump", reordered);
      e.samples_missing = reordered;
      break;
    case FaultKind::kBurst:
      e.notes.push_back("Burst frames are foreign: ignored, never rejected; the estimates go on.");
      break;
    case FaultKind::kLinkDown:
      e.actions.push_back({f.start_s, "link-down"});
      e.actions.push_back({f.end_s, "link-up"});
      e.gaps.push_back({f.start_s + 5.0 * m, f.end_s - 5.0 * m, 0.05});
      e.fused = {{0.0, f.start_s - m, clusters, 0.9},
                 {f.end_s + 0.1, duration_s + 1.0, clusters, 0.9}};
      // Lost: the window and up to 100 ms of recovery after it.
      e.min_estimates_share = 0.9 * (1.0 - (f.end_s - f.start_s + 0.1) / duration_s);
      // Like a silence of every cluster: the first frame back may be a counter-jump, one per
      // cluster; which frames are lost depends on timing, so this is a bound, not a count.
      e.rejected_slack = static_cast<std::uint64_t>(clusters);
      e.samples_missing.reset();  // what the outage loses depends on timing
      e.notes.push_back("Frames sent while the interface is down are lost (ENETDOWN); the "
                        "daemon must survive and resume within 100 ms of the interface coming up.");
      break;
  }
  for (const auto& [kind, n] : e.rejected) e.rejected_total += n;
  return e;
}

namespace {

std::string num(double v) {
  std::string s;
  append_toml_float(s, v);
  return s;
}

}  // namespace

std::string expectation_toml(const Expectation& e) {
  std::string o = "# Expected outcome of this scenario; `gyroless-hil run` checks it (docs/hil.md).\n";
  o += fmt::format("scenario = \"{}\"\nfault = \"{}\"\nfault_cluster = {}\nfault_sensor = {}\n"
                   "fault_start_s = {}\nfault_end_s = {}\nfault_count = {}\nclusters = {}\n"
                   "duration_s = {}\nrate_hz = {}\nmin_estimates_share = {}\n"
                   "rejected_total = {}\nrejected_slack = {}\n",
                   e.scenario, to_string(e.fault.kind), e.fault.cluster, e.fault.sensor,
                   num(e.fault.start_s), num(e.fault.end_s), e.fault.count, e.clusters,
                   num(e.duration_s), num(e.rate_hz), num(e.min_estimates_share),
                   e.rejected_total, e.rejected_slack);
  if (e.samples_missing) o += fmt::format("samples_missing = {}\n", *e.samples_missing);
  o += "notes = [";
  for (std::size_t i = 0; i < e.notes.size(); ++i)
    o += fmt::format("{}\"{}\"", i ? ", " : "", e.notes[i]);
  o += "]\n\n[rejected]              # frames the daemon must reject, by kind (exactly)\n";
  for (const auto& [k, n] : e.rejected) o += fmt::format("{} = {}\n", k, n);
  for (const auto& w : e.fused)
    o += fmt::format("\n[[fused]]               # estimates in [from_s, to_s) fusing `clusters`\n"
                     "from_s = {}\nto_s = {}\nclusters = {}\nmin_share = {}\n",
                     num(w.from_s), num(w.to_s), w.clusters, num(w.min_share));
  for (const auto& g : e.gaps)
    o += fmt::format("\n[[gap]]                 # at most max_share of the instants have an "
                     "estimate\nfrom_s = {}\nto_s = {}\nmax_share = {}\n",
                     num(g.from_s), num(g.to_s), num(g.max_share));
  for (const auto& w : e.isolated)
    o += fmt::format("\n[[isolated]]            # at least min_share of the estimates carry "
                     "sensor-isolated (bit 11)\nfrom_s = {}\nto_s = {}\nmin_share = {}\n",
                     num(w.from_s), num(w.to_s), num(w.min_share));
  for (const auto& a : e.accuracy) {
    o += fmt::format("\n[[accuracy]]            # RMS error limits over [from_s, to_s)\n"
                     "from_s = {}\nto_s = {}\n",
                     num(a.from_s), num(a.to_s));
    for (const auto& [axis, v] : a.max_rms) o += fmt::format("max_rms_{} = {}\n", axis, num(v));
  }
  for (const auto& a : e.actions)
    o += fmt::format("\n[[action]]              # done by run at this log time\nat_s = {}\n"
                     "what = \"{}\"\n",
                     num(a.at_s), a.what);
  return o;
}

Expectation load_expectation(const std::string& path) {
  toml::table t;
  try {
    t = toml::parse_file(path);
  } catch (const toml::parse_error& err) {
    throw std::runtime_error(fmt::format("{}:{}:{}: {}", path, err.source().begin.line,
                                         err.source().begin.column, err.description()));
  }
  const auto need_num = [&](const toml::node_view<toml::node>& n, const std::string& what) {
    const auto v = n.value<double>();
    if (!v) throw std::runtime_error(path + ": missing or non-numeric " + what);
    return *v;
  };
  Expectation e;
  e.scenario = t["scenario"].value_or(std::string());
  const auto fk = parse_fault(t["fault"].value_or(std::string("none")));
  if (!fk) throw std::runtime_error(path + ": unknown fault");
  e.fault.kind = *fk;
  e.fault.cluster = t["fault_cluster"].value_or(1);
  e.fault.sensor = t["fault_sensor"].value_or(1);
  e.fault.start_s = t["fault_start_s"].value_or(0.0);
  e.fault.end_s = t["fault_end_s"].value_or(0.0);
  e.fault.count = t["fault_count"].value_or(0);
  e.clusters = t["clusters"].value_or(0);
  e.duration_s = need_num(t["duration_s"], "duration_s");
  e.rate_hz = need_num(t["rate_hz"], "rate_hz");
  e.min_estimates_share = t["min_estimates_share"].value_or(0.9);
  e.rejected_total = static_cast<std::uint64_t>(t["rejected_total"].value_or(std::int64_t{0}));
  e.rejected_slack = static_cast<std::uint64_t>(t["rejected_slack"].value_or(std::int64_t{0}));
  if (const auto m = t["samples_missing"].value<std::int64_t>())
    e.samples_missing = static_cast<std::uint64_t>(*m);
  if (const toml::table* r = t["rejected"].as_table())
    for (const auto& [k, v] : *r)
      e.rejected.emplace_back(std::string(k.str()),
                              static_cast<std::uint64_t>(v.value_or(std::int64_t{0})));
  if (const toml::array* a = t["fused"].as_array())
    for (const auto& n : *a) {
      const toml::table& w = *n.as_table();
      e.fused.push_back({w["from_s"].value_or(0.0), w["to_s"].value_or(0.0),
                         w["clusters"].value_or(0), w["min_share"].value_or(0.9)});
    }
  if (const toml::array* a = t["isolated"].as_array())
    for (const auto& n : *a) {
      const toml::table& w = *n.as_table();
      e.isolated.push_back({w["from_s"].value_or(0.0), w["to_s"].value_or(0.0),
                            w["min_share"].value_or(0.95)});
    }
  if (const toml::array* a = t["gap"].as_array())
    for (const auto& n : *a) {
      const toml::table& w = *n.as_table();
      e.gaps.push_back({w["from_s"].value_or(0.0), w["to_s"].value_or(0.0),
                        w["max_share"].value_or(0.05)});
    }
  if (const toml::array* a = t["accuracy"].as_array())
    for (const auto& n : *a) {
      const toml::table& w = *n.as_table();
      Expectation::Accuracy acc{w["from_s"].value_or(0.0), w["to_s"].value_or(0.0), {}};
      for (const auto& [k, v] : w) {
        const std::string key(k.str());
        if (key.rfind("max_rms_", 0) == 0)
          acc.max_rms.emplace_back(key.substr(8), v.value_or(0.0));
      }
      e.accuracy.push_back(acc);
    }
  if (const toml::array* a = t["action"].as_array())
    for (const auto& n : *a) {
      const toml::table& w = *n.as_table();
      e.actions.push_back({w["at_s"].value_or(0.0), w["what"].value_or(std::string())});
    }
  if (const toml::array* a = t["notes"].as_array())
    for (const auto& n : *a) e.notes.push_back(n.value_or(std::string()));
  return e;
}

}  // namespace gyroless::hil
