#include "gyroless/can/intake.hpp"

#include "gyroless/can/ids.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace gyroless::can {

double adc_lsb_mps2(int bits, double range_v, double sensitivity_v_per_g) noexcept {
  if (bits < 1 || bits > 31) return std::nan("");
  const double steps = std::ldexp(1.0, bits);
  return range_v / steps / (sensitivity_v_per_g / kStandardGravity);
}

void ChannelScale::set_sensor(std::size_t sensor, int bits, double range_v,
                              double sensitivity_v_per_g) noexcept {
  if (sensor >= kSampleSensors) return;
  const int b = bits < 2 ? 2 : (bits > 16 ? 16 : bits);
  const double lsb = adc_lsb_mps2(b, range_v, sensitivity_v_per_g);
  const int half = 1 << (b - 1);
  for (std::size_t axis = 0; axis < 3; ++axis) {
    const std::size_t c = 3 * sensor + axis;
    lsb_mps2[c] = lsb;
    min_count[c] = static_cast<std::int16_t>(-half);
    max_count[c] = static_cast<std::int16_t>(half - 1);
  }
}

ChannelScale ChannelScale::uniform(int bits, double range_v, double sensitivity_v_per_g) noexcept {
  ChannelScale s;
  for (std::size_t i = 0; i < kSampleSensors; ++i) s.set_sensor(i, bits, range_v, sensitivity_v_per_g);
  return s;
}

SampleIntake::SampleIntake(std::span<const ClusterSpec> clusters, const IntakeOptions& options)
    : options_(options), index_of_(65536, 0) {
  if (clusters.empty()) throw std::invalid_argument("SampleIntake: no clusters");
  if (clusters.size() > 4096) throw std::invalid_argument("SampleIntake: more than 4096 clusters");
  if (options.max_counter_gap < 1 || options.max_counter_gap > 32767) {
    throw std::invalid_argument("SampleIntake: max_counter_gap must be 1..32767");
  }
  if (!(options.phase_tolerance_rad > 0.0) || !std::isfinite(options.phase_tolerance_rad)) {
    throw std::invalid_argument("SampleIntake: phase_tolerance_rad must be > 0 and finite");
  }
  slots_.reserve(clusters.size());
  cluster_counters_.reserve(clusters.size());
  for (const ClusterSpec& spec : clusters) {
    const std::string who = "SampleIntake: cluster " + std::to_string(spec.id) + ": ";
    if (index_of_[spec.id] != 0) throw std::invalid_argument(who + "duplicate id");
    for (std::size_t c = 0; c < kSampleChannels; ++c) {
      if (!(spec.scale.lsb_mps2[c] > 0.0) || !std::isfinite(spec.scale.lsb_mps2[c])) {
        throw std::invalid_argument(who + "lsb must be > 0 and finite");
      }
      if (spec.scale.min_count[c] > spec.scale.max_count[c]) {
        throw std::invalid_argument(who + "min_count > max_count");
      }
    }
    for (const double f : spec.frequency_hz) {
      if (!(f >= 0.0) || !std::isfinite(f)) throw std::invalid_argument(who + "bad frequency");
    }
    SequenceOptions so;
    so.max_gap = options.max_counter_gap;
    so.frequency_hz = spec.frequency_hz;
    so.phase_tolerance_rad = options.phase_tolerance_rad;
    slots_.push_back(Slot{spec.id, spec.scale, SequenceChecker(so), SegmentReassembler{}});
    ClusterIntakeCounters cc;
    cc.id = spec.id;
    cluster_counters_.push_back(cc);
    index_of_[spec.id] = static_cast<std::uint16_t>(slots_.size());
  }
}

int SampleIntake::cluster_index(std::uint16_t id) const noexcept {
  return static_cast<int>(index_of_[id]) - 1;
}

void SampleIntake::reset() noexcept {
  for (Slot& s : slots_) {
    s.sequence.reset();
    s.reassembler.reset();
  }
}

void SampleIntake::reset_reassembly() noexcept {
  for (Slot& s : slots_) s.reassembler.reset();
}

IntakeResult SampleIntake::reject(std::size_t index, std::uint16_t id, Reject r) noexcept {
  counters_.rejected.add(r);
  IntakeResult out{Disposition::kRejected, r, id, index < slots_.size()};
  if (index < slots_.size()) {
    ClusterIntakeCounters& cc = cluster_counters_[index];
    ++cc.rejected;
    cc.by_kind.add(r);
    cc.last_reject = r;
  }
  return out;
}

IntakeResult SampleIntake::push(const Frame& frame, Sample& out) noexcept {
  ++counters_.frames;
  if (frame.error) {
    ++counters_.error_frames;
    ++counters_.ignored;
    return {};
  }
  const IdInfo info = classify(frame);
  if (info.type != FrameType::kSample && info.type != FrameType::kSampleSegment) {
    ++counters_.ignored;
    return {};
  }
  const std::uint16_t id = info.source;
  const int idx = cluster_index(id);
  const std::size_t index = idx < 0 ? slots_.size() : static_cast<std::size_t>(idx);
  if (idx >= 0) ++cluster_counters_[index].frames;

  SamplePayload payload;
  if (info.type == FrameType::kSample) {
    if (!frame.fd || frame.remote) return reject(index, id, Reject::kWrongFormat);
    if (frame.len != kPayloadSize) return reject(index, id, Reject::kWrongLength);
    // Integrity before the cluster lookup: the cluster id is covered by the CRC, so a frame
    // whose identifier was altered on the way reports a bad CRC rather than a wrong cluster.
    const Reject r = decode_sample_payload(id, frame.payload(), payload);
    if (r != Reject::kNone) return reject(index, id, r);
    if (idx < 0) return reject(index, id, Reject::kUnknownCluster);
  } else {
    if (frame.fd || frame.remote) return reject(index, id, Reject::kWrongFormat);
    if (frame.len != kSegmentSize) return reject(index, id, Reject::kWrongLength);
    if (idx < 0) return reject(index, id, Reject::kUnknownCluster);
    Slot& slot = slots_[index];
    const SegmentReassembler::Result sr = slot.reassembler.push(info.segment, frame.payload());
    if (sr.abandoned) {
      ++counters_.abandoned;
      ++cluster_counters_[index].abandoned;
    }
    if (sr.reject != Reject::kNone) return reject(index, id, sr.reject);
    if (sr.abandoned) {
      // A new segment 0 abandoned a partial payload: that sample's later segments are missing.
      IntakeResult r = reject(index, id, Reject::kSegmentMissing);
      r.disposition = Disposition::kPending;
      r.reject = Reject::kNone;
      r.abandoned_partial = true;
      return r;
    }
    if (!sr.complete) return {Disposition::kPending, Reject::kNone, id, true};
    const Reject r = decode_sample_payload(id, slot.reassembler.payload(), payload);
    if (r != Reject::kNone) return reject(index, id, r);
  }
  return finish(index, payload, out);
}

IntakeResult SampleIntake::finish(std::size_t index, const SamplePayload& p, Sample& out) noexcept {
  Slot& slot = slots_[index];
  ClusterIntakeCounters& cc = cluster_counters_[index];
  cc.last_status = p.status;
  cc.problem_mask = sensor_problem_mask(p.status);

  const SequenceChecker::OrderResult order = slot.sequence.check_order(p);
  if (order.reject != Reject::kNone) return reject(index, slot.id, order.reject);
  if (order.resynchronised) ++cc.resyncs;
  // From here on the frame is a genuine member of the sequence: its samples were counted as
  // received even if its content is rejected below.
  counters_.missing += order.missing;
  cc.missing += order.missing;

  if (options_.require_drive_lock && (p.status & kStatusDriveLocked) == 0) {
    return reject(index, slot.id, Reject::kPhaseUnlocked);
  }
  const Reject phase = slot.sequence.check_phase(p);
  if (phase != Reject::kNone) return reject(index, slot.id, phase);

  bool at_rail = false;
  std::uint32_t rail_channels = 0;
  const ChannelScale& scale = slot.scale;
  for (std::size_t c = 0; c < kSampleChannels; ++c) {
    const std::int16_t v = p.counts[c];
    if (v < scale.min_count[c] || v > scale.max_count[c]) {
      return reject(index, slot.id, Reject::kCountOutOfRange);
    }
    if (v == scale.min_count[c] || v == scale.max_count[c]) {
      at_rail = true;
      rail_channels |= 1u << c;
      cc.problem_mask = static_cast<std::uint8_t>(cc.problem_mask | (1u << (c / 3)));
    }
  }
  std::uint32_t excluded = 0;
  if (options_.exclude_flagged_sensors) {
    // The flagged sensors leave the sample, not the frame: a status bit takes the whole
    // sensor, a count at the rail that axis.
    for (std::size_t i = 0; i < kSampleSensors; ++i) {
      const bool faulted = options_.reject_sensor_fault && (p.status & status_fault(i)) != 0;
      const bool saturated = options_.reject_saturated && (p.status & status_saturated(i)) != 0;
      if (faulted || saturated) excluded |= 7u << (3 * i);
    }
    if (options_.reject_saturated) excluded |= rail_channels;
    if (excluded == (1u << kSampleChannels) - 1u) {  // nothing usable is left
      return reject(index, slot.id,
                    options_.reject_sensor_fault && (p.status & kStatusFaultMask) != 0
                        ? Reject::kSensorFault
                        : Reject::kSaturated);
    }
  } else {
    if (options_.reject_sensor_fault && (p.status & kStatusFaultMask) != 0) {
      return reject(index, slot.id, Reject::kSensorFault);
    }
    if (options_.reject_saturated && (at_rail || (p.status & kStatusSaturatedMask) != 0)) {
      return reject(index, slot.id, Reject::kSaturated);
    }
  }

  out.cluster_id = slot.id;
  out.cluster_index = index;
  out.counter = p.counter;
  out.timestamp_us = order.timestamp_us;
  out.t = static_cast<double>(order.timestamp_us) * 1e-6;
  for (std::size_t c = 0; c < kSampleChannels; ++c) {
    out.counts[c] = p.counts[c];
    out.y[static_cast<Eigen::Index>(c)] = static_cast<double>(p.counts[c]) * scale.lsb_mps2[c];
  }
  for (std::size_t j = 0; j < 3; ++j) {
    out.phase_rad[static_cast<Eigen::Index>(j)] = phase_from_fraction(p.phase[j]);
  }
  out.status = p.status;
  out.missing_before = order.missing;
  out.excluded_channels = excluded;
  ++counters_.samples;
  ++cc.samples;
  cc.last_reject = Reject::kNone;
  return {Disposition::kSample, Reject::kNone, slot.id, true};
}

}  // namespace gyroless::can
