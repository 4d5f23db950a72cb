#include "gyroless/calibration/recording.hpp"

#include "gyroless/calibration/sha256.hpp"
#include "gyroless/fileio/read.hpp"
#include "gyroless/can/candump.hpp"
#include "gyroless/can/ids.hpp"
#include "gyroless/can/intake.hpp"
#include "gyroless/can/sample.hpp"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

namespace gyroless::calibration {

// ------------------------------------------------------------------------------------------
// Encoder frame
// ------------------------------------------------------------------------------------------

can::Frame make_encoder_frame(std::uint8_t table, const EncoderReading& r) noexcept {
  can::Frame f;
  f.id = encoder_id(table);
  f.extended = true;
  f.fd = true;
  f.fd_flags = can::kFdFlagBrs;
  f.len = static_cast<std::uint8_t>(kEncoderPayloadSize);
  f.data[0] = 1;
  f.data[1] = static_cast<std::uint8_t>((r.angle_valid ? kEncoderAngleValid : 0) |
                                        (r.rate_valid ? kEncoderRateValid : 0));
  f.data[2] = static_cast<std::uint8_t>(r.counter & 0xFFu);
  f.data[3] = static_cast<std::uint8_t>(r.counter >> 8);
  double turns = r.angle_rad / (2.0 * kPi);
  turns -= std::floor(turns);
  const double raw = std::nearbyint(turns * 4294967296.0);
  const auto angle = raw >= 4294967296.0 ? 0u : static_cast<std::uint32_t>(raw);
  const double urad = std::clamp(std::nearbyint(r.rate_radps * 1e6), -2147483648.0, 2147483647.0);
  const auto rate = static_cast<std::uint32_t>(static_cast<std::int32_t>(urad));
  for (std::size_t i = 0; i < 4; ++i) {
    f.data[4 + i] = static_cast<std::uint8_t>((angle >> (8 * i)) & 0xFFu);
    f.data[8 + i] = static_cast<std::uint8_t>((rate >> (8 * i)) & 0xFFu);
  }
  return f;
}

std::optional<EncoderReading> decode_encoder_frame(const can::Frame& f, std::uint8_t table,
                                                   std::string* why) {
  if (!f.extended || f.error || f.id != encoder_id(table)) return std::nullopt;
  auto bad = [&](const std::string& s) -> std::optional<EncoderReading> {
    if (why) *why = s;
    return std::nullopt;
  };
  if (!f.fd || f.remote) return bad("table-encoder frame must be CAN FD");
  if (f.len != kEncoderPayloadSize)
    return bad(fmt::format("table-encoder frame has {} bytes, expected {}", f.len,
                           kEncoderPayloadSize));
  if (f.data[0] != 1) return bad(fmt::format("table-encoder frame version {}", f.data[0]));
  if ((f.data[1] & ~(kEncoderAngleValid | kEncoderRateValid)) != 0)
    return bad("table-encoder frame has reserved flag bits set");
  EncoderReading r;
  r.angle_valid = (f.data[1] & kEncoderAngleValid) != 0;
  r.rate_valid = (f.data[1] & kEncoderRateValid) != 0;
  r.counter = static_cast<std::uint16_t>(f.data[2] | (f.data[3] << 8));
  std::uint32_t angle = 0;
  std::uint32_t rate = 0;
  for (std::size_t i = 0; i < 4; ++i) {
    angle |= std::uint32_t{f.data[4 + i]} << (8 * i);
    rate |= std::uint32_t{f.data[8 + i]} << (8 * i);
  }
  r.angle_rad = static_cast<double>(angle) / 4294967296.0 * 2.0 * kPi;
  r.rate_radps = static_cast<double>(static_cast<std::int32_t>(rate)) * 1e-6;
  return r;
}

// ------------------------------------------------------------------------------------------
// Sufficient statistics
// ------------------------------------------------------------------------------------------

SegmentAccumulator::SegmentAccumulator(std::size_t segment, double rate_radps, double t_mid) {
  s_.segment = segment;
  s_.rate_radps = rate_radps;
  s_.t_mid = t_mid;
  for (int i = 0; i < kSensors; ++i)
    s_.sensors[static_cast<std::size_t>(i)].basis = i >= 4 ? kMaxBasis : kFixedBasis;
}

void SegmentAccumulator::add(double t, const Channels& y, const Vec3& phase) noexcept {
  const double tau = t - s_.t_mid;
  const double a = s_.rate_radps * tau;
  const double c = std::cos(a);
  const double sn = std::sin(a);
  Eigen::Matrix<double, kMaxBasis, 1> phi;
  phi << 1.0, c, sn, tau * c, tau * sn, 0.0, 0.0;
  s_.half_length_s = std::max(s_.half_length_s, std::abs(tau));
  for (int i = 0; i < kSensors; ++i) {
    SensorStatistics& st = s_.sensors[static_cast<std::size_t>(i)];
    if (i >= 4) {
      phi[5] = std::cos(phase[i - 4]);
      phi[6] = std::sin(phase[i - 4]);
    }
    const Vec3 v = y.segment<3>(3 * i);
    const int k = st.basis;
    st.gram.topLeftCorner(k, k).noalias() += phi.head(k) * phi.head(k).transpose();
    st.moment.topRows(k).noalias() += phi.head(k) * v.transpose();
    st.sum_sq += v.cwiseAbs2();
  }
  ++s_.samples;
}

// ------------------------------------------------------------------------------------------
// Reading
// ------------------------------------------------------------------------------------------

namespace {

struct Stored {
  double t;
  std::size_t segment;
  Channels y;
  Vec3 phase;
};

struct EncoderAt {
  std::uint64_t line_us;
  EncoderReading r;
};

[[noreturn]] void data_error(const std::string& s) {
  throw CalibrationError(CalibrationError::Kind::kData, s);
}

}  // namespace

Recording read_recording_text(const std::string& text, const std::string& name,
                              const TestPlan& plan, const RecordingOptions& options) {
  Recording rec;
  RecordingReport& rep = rec.report;
  rep.file = name;
  rep.sha256 = sha256_hex(text);
  rep.segments.resize(plan.segments.size());

  // Segments sorted by start for the time lookup.
  std::vector<std::size_t> order(plan.segments.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return plan.segments[a].start_s < plan.segments[b].start_s;
  });
  auto segment_at = [&](double t) -> std::optional<std::size_t> {
    auto it = std::upper_bound(order.begin(), order.end(), t, [&](double tt, std::size_t s) {
      return tt < plan.segments[s].start_s;
    });
    if (it == order.begin()) return std::nullopt;
    const std::size_t s = *(it - 1);
    if (t <= plan.segments[s].end_s) return s;
    return std::nullopt;
  };

  can::ClusterSpec spec;
  spec.id = plan.cluster_id;
  spec.scale = can::ChannelScale::uniform(plan.adc.bits, plan.adc.range_v,
                                          plan.adc.sensitivity_v_per_g);
  for (int j = 0; j < 3; ++j) spec.frequency_hz[static_cast<std::size_t>(j)] = plan.geometry.frequency_hz[j];
  can::SampleIntake intake(std::span<const can::ClusterSpec>(&spec, 1));

  std::istringstream in(text);
  can::CandumpReader reader(in, name);
  can::LogRecord record;
  std::string error;
  std::vector<Stored> stored;
  std::vector<EncoderAt> encoder;
  std::vector<std::int64_t> clock_offsets;  // line time - sensor time, us (every 64th sample)
  std::set<std::uint16_t> others;
  std::uint64_t bad_line_reported = 0;
  std::uint64_t first_rejected_line = 0;
  // Rejected frames whose own time stamp cannot be trusted (a bad CRC, a torn frame): placed
  // in their segment by their candump line time once the line-to-sensor clock offset is known.
  struct Undecoded {
    std::uint64_t line_us;
    std::uint64_t line;
  };
  std::vector<Undecoded> undecoded;
  can::Sample sample;
  std::uint64_t last_accepted_us = 0;  // extended sensor clock of the last accepted sample
  while (true) {
    const auto st = reader.next(record, error);
    if (st == can::CandumpReader::Status::kEnd) break;
    if (st == can::CandumpReader::Status::kReadError)
      throw CalibrationError(CalibrationError::Kind::kInput, error);
    if (st == can::CandumpReader::Status::kBadLine) {
      ++rep.bad_lines;
      if (bad_line_reported++ < 5) rep.warnings.push_back(error);
      continue;
    }
    const can::Frame& f = record.frame;
    std::string why;
    if (const auto enc = decode_encoder_frame(f, plan.encoder_table_id, &why)) {
      ++rep.encoder_frames;
      encoder.push_back({record.timestamp_us, *enc});
      continue;
    } else if (!why.empty()) {
      rep.warnings.push_back(fmt::format("{}:{}: {}", name, reader.line(), why));
      continue;
    }
    const can::IdInfo info = can::classify(f);
    if (info.type != can::FrameType::kSample && info.type != can::FrameType::kSampleSegment)
      continue;
    if (info.source != plan.cluster_id) {
      others.insert(info.source);
      continue;
    }
    ++rep.frames_of_cluster;
    const can::IntakeResult res = intake.push(f, sample);
    if (res.disposition == can::Disposition::kSample) {
      ++rep.accepted;
      last_accepted_us = sample.timestamp_us;
      if ((rep.accepted & 63u) == 1u)
        clock_offsets.push_back(static_cast<std::int64_t>(record.timestamp_us) -
                                static_cast<std::int64_t>(sample.timestamp_us));
      const auto seg = segment_at(sample.t);
      if (!seg) {
        ++rep.outside_segments;
        continue;
      }
      ++rep.segments[*seg].samples;
      stored.push_back({sample.t, *seg, sample.y, sample.phase_rad});
    } else if (res.disposition == can::Disposition::kRejected) {
      ++rep.rejected;
      if (first_rejected_line == 0) first_rejected_line = reader.line();
      // Find the segment from the frame's own time stamp when it decodes: its raw 32-bit
      // clock, extended like the accepted frames' (the nearest value to the last accepted
      // sample's extended time), so that a segment after or across a wrap is found.
      can::SamplePayload p;
      if (f.fd && f.len == can::kPayloadSize &&
          can::decode_sample_payload(plan.cluster_id, f.payload(), p) == can::Reject::kNone) {
        const auto delta = static_cast<std::int32_t>(
            static_cast<std::uint32_t>(p.timestamp_us - static_cast<std::uint32_t>(last_accepted_us)));
        const std::int64_t extended = rep.accepted == 0
                                          ? static_cast<std::int64_t>(p.timestamp_us)
                                          : static_cast<std::int64_t>(last_accepted_us) + delta;
        const auto seg = segment_at(static_cast<double>(extended) * 1e-6);
        if (seg) {
          SegmentReport& sr = rep.segments[*seg];
          ++sr.rejected;
          if (sr.first_rejected_line == 0) sr.first_rejected_line = reader.line();
          if (res.reject == can::Reject::kSaturated) {
            ++sr.saturated;
            sr.saturated_sensors = static_cast<std::uint8_t>(
                sr.saturated_sensors | intake.cluster_counters()[0].problem_mask);
          }
        }
      } else {
        undecoded.push_back({record.timestamp_us, reader.line()});
      }
    }
  }
  rep.lines = reader.line();
  rep.other_clusters.assign(others.begin(), others.end());

  if (rep.frames_of_cluster == 0) {
    std::string found;
    for (const std::uint16_t id : rep.other_clusters) found += fmt::format(" {}", id);
    data_error(rep.other_clusters.empty()
                   ? fmt::format("{}: no sample frames at all ({} lines): not a recording of "
                                 "cluster {}", name, rep.lines, plan.cluster_id)
                   : fmt::format("{}: no sample frames of cluster {} (the plan's cluster_id); "
                                 "the recording holds cluster(s){}: wrong recording or plan",
                                 name, plan.cluster_id, found));
  }
  if (!rep.other_clusters.empty()) {
    std::string found;
    for (const std::uint16_t id : rep.other_clusters) found += fmt::format(" {}", id);
    rep.warnings.push_back(fmt::format("{}: frames of other cluster(s){} ignored", name, found));
  }
  if (rep.bad_lines > 0)
    rep.warnings.push_back(fmt::format("{}: {} unreadable line(s) skipped", name, rep.bad_lines));

  // Encoder readings on the sensor clock: line time minus the median (line - sensor) offset.
  std::int64_t offset_us = 0;
  if (!clock_offsets.empty()) {
    std::nth_element(clock_offsets.begin(),
                     clock_offsets.begin() + static_cast<std::ptrdiff_t>(clock_offsets.size() / 2),
                     clock_offsets.end());
    offset_us = clock_offsets[clock_offsets.size() / 2];
  }
  for (const Undecoded& u : undecoded) {
    const double t = static_cast<double>(static_cast<std::int64_t>(u.line_us) - offset_us) * 1e-6;
    if (const auto seg = segment_at(t)) {
      SegmentReport& sr = rep.segments[*seg];
      ++sr.rejected;
      if (sr.first_rejected_line == 0 || u.line < sr.first_rejected_line)
        sr.first_rejected_line = u.line;
    }
  }
  rec.encoder.resize(plan.segments.size());
  for (const EncoderAt& e : encoder) {
    const double t =
        static_cast<double>(static_cast<std::int64_t>(e.line_us) - offset_us) * 1e-6;
    if (const auto seg = segment_at(t)) rec.encoder[*seg].push_back({t, e.r});
  }

  // The rates the first statistics are built with: the encoder's mean where it has one (the
  // fit then takes it as a measurement), else the plan's (the fit's start value).
  rec.samples.resize(plan.segments.size());
  for (std::size_t s = 0; s < plan.segments.size(); ++s)
    rec.samples[s].reserve(rep.segments[s].samples);
  for (const Stored& x : stored) rec.samples[x.segment].push_back({x.t, x.y, x.phase});
  std::vector<double> rates(plan.segments.size());
  for (std::size_t s = 0; s < plan.segments.size(); ++s) {
    const PlanSegment& ps = plan.segments[s];
    SegmentReport& sr = rep.segments[s];
    sr.encoder_frames = rec.encoder[s].size();
    sr.rate_radps = ps.rate_radps;
    rates[s] = ps.rate_radps;
    double sum = 0.0;
    std::size_t n_rate = 0;
    for (const EncoderAtTime& e : rec.encoder[s]) {
      if (e.reading.rate_valid) {
        sum += e.reading.rate_radps;
        ++n_rate;
      }
    }
    if (n_rate > 0) {
      const auto enc = std::optional<double>(sum / static_cast<double>(n_rate));
      sr.encoder_rate_radps = enc;
      if (std::abs(*enc - ps.rate_radps) >
          std::max(options.rate_warning_fraction * std::abs(ps.rate_radps), 0.01))
        rep.warnings.push_back(fmt::format(
            "{}: the table encoder says {:.6g} rad/s, the plan {:.6g} rad/s: using the encoder",
            plan.describe_segment(s), *enc, ps.rate_radps));
      rates[s] = *enc;
      sr.rate_radps = *enc;
      sr.rate_source = "encoder";
    }
  }
  rec.segments = statistics_at(plan, rec, rates);

  // Per-segment verdicts: every failing segment in one message.
  std::string errors;
  for (std::size_t s = 0; s < plan.segments.size(); ++s) {
    const SegmentReport& sr = rep.segments[s];
    const std::size_t total = sr.samples + sr.rejected;
    const double frac = total ? static_cast<double>(sr.rejected) / static_cast<double>(total) : 0.0;
    std::string sensors;
    for (int i = 0; i < kSensors; ++i)
      if (sr.saturated_sensors & (1u << i))
        sensors += std::string(sensors.empty() ? "" : ",") + std::string(kChannelNames[static_cast<std::size_t>(3 * i)].substr(0, 2));
    if (sr.saturated > 0 && frac > options.max_rejected_fraction) {
      errors += fmt::format("\n  {}: {} of {} frames saturated (sensor {}; first at {}:{}): "
                            "lower the table rate or use a wider ADC",
                            plan.describe_segment(s), sr.saturated, total, sensors, name,
                            sr.first_rejected_line);
    } else if (frac > options.max_rejected_fraction) {
      errors += fmt::format("\n  {}: {} of {} frames rejected by the intake (first at {}:{})",
                            plan.describe_segment(s), sr.rejected, total, name,
                            sr.first_rejected_line);
    } else if (sr.samples < options.min_samples) {
      errors += fmt::format("\n  {}: only {} samples of cluster {} in [{}, {}] s (need {}): "
                            "does the plan match the recording's time stamps?",
                            plan.describe_segment(s), sr.samples, plan.cluster_id,
                            plan.segments[s].start_s, plan.segments[s].end_s,
                            options.min_samples);
    } else if (sr.rejected > 0) {
      rep.warnings.push_back(fmt::format("{}: {} frame(s) rejected by the intake{} (first at "
                                         "{}:{}); the rest is used",
                                         plan.describe_segment(s), sr.rejected,
                                         sr.saturated ? " as saturated" : "", name,
                                         sr.first_rejected_line));
    }
  }
  if (!errors.empty())
    data_error(fmt::format("{}: the recording does not support a calibration:{}", name, errors));
  if (rep.rejected > 0) {
    std::string kinds;
    const can::RejectCounters& rc = intake.counters().rejected;
    for (std::size_t k = 1; k < can::kRejectKinds; ++k)
      if (rc.counts[k] > 0)
        kinds += fmt::format("{}{} {}", kinds.empty() ? "" : ", ", rc.counts[k],
                             can::reject_name(static_cast<can::Reject>(k)));
    const double frac = static_cast<double>(rep.rejected) / static_cast<double>(rep.frames_of_cluster);
    const std::string msg = fmt::format("{}: {} of {} frames of cluster {} rejected by the intake "
                                        "({}; first at {}:{})", name, rep.rejected,
                                        rep.frames_of_cluster, plan.cluster_id, kinds, name,
                                        first_rejected_line);
    if (frac > options.max_rejected_fraction) data_error(msg + ": too many to calibrate from");
    rep.warnings.push_back(msg + "; the rest is used");
  }

  return rec;
}

std::vector<SegmentStatistics> statistics_at(const TestPlan& plan, const Recording& rec,
                                             const std::vector<double>& rates) {
  std::vector<SegmentStatistics> out;
  out.reserve(plan.segments.size());
  for (std::size_t s = 0; s < plan.segments.size(); ++s) {
    const PlanSegment& ps = plan.segments[s];
    const double rate = s < rates.size() ? rates[s] : ps.rate_radps;
    const double t_mid = 0.5 * (ps.start_s + ps.end_s);
    SegmentAccumulator acc(s, rate, t_mid);
    if (s < rec.samples.size())
      for (const RecordedSample& x : rec.samples[s]) acc.add(x.t, x.y, x.phase_rad);
    SegmentStatistics& st = acc.statistics();
    if (s < rec.encoder.size()) {
      // Angle at t_mid: circular mean of angle - rate (t - t_mid); rate: mean and its standard
      // error, floored at the frame's resolution.
      double c = 0.0;
      double si = 0.0;
      double sum = 0.0;
      double sum2 = 0.0;
      std::size_t n = 0;
      for (const EncoderAtTime& e : rec.encoder[s]) {
        if (e.reading.angle_valid) {
          const double a = e.reading.angle_rad - rate * (e.t - t_mid);
          c += std::cos(a);
          si += std::sin(a);
        }
        if (e.reading.rate_valid) {
          sum += e.reading.rate_radps;
          sum2 += e.reading.rate_radps * e.reading.rate_radps;
          ++n;
        }
      }
      if (c != 0.0 || si != 0.0) st.encoder_angle_rad = std::atan2(si, c);
      if (n > 0) {
        const double dn = static_cast<double>(n);
        const double mean = sum / dn;
        const double var = n > 1 ? std::max(0.0, (sum2 - dn * mean * mean) / (dn - 1.0)) : 0.0;
        st.encoder_rate_radps = mean;
        st.encoder_rate_sigma_radps = std::max(std::sqrt(var / dn), 1e-6);
      }
    }
    out.push_back(st);
  }
  return out;
}

StatisticsAtRates statistics_source(const TestPlan& plan, const Recording& recording) {
  return [&plan, &recording](const std::vector<double>& rates) {
    return statistics_at(plan, recording, rates);
  };
}

Recording read_recording(const std::filesystem::path& file, const TestPlan& plan,
                         const RecordingOptions& options) {
  std::string text;
  try {
    text = fileio::read_regular_file(file, "recording", kMaxRecordingBytes).text;
  } catch (const fileio::FileError& e) {
    throw CalibrationError(CalibrationError::Kind::kInput, e.what());
  }
  return read_recording_text(text, file.string(), plan, options);
}

}  // namespace gyroless::calibration
