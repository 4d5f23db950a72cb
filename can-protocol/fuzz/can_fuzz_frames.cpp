// libFuzzer target: the frame decoders, the per-cluster sequence checker and the classic-CAN
// reassembly, fed with arbitrary frame sequences (can-protocol/fuzz/run.sh).
//
// The first input byte picks one of four intakes (counter-gap limit 1, 2, 100 or 32767, with
// the content checks on or off; the last one leaves flagged sensors out instead of rejecting).
// The rest is a sequence of records; the first byte of each picks what it is:
//   op % 4 == 0  raw frame:   flags, id (4), len, data...  (anything, including impossible
//                             frames: wrong lengths, FD remote frames, ids beyond 29 bits)
//   op % 4 == 1  valid FD sample built from the following bytes (so that the CRC passes and
//                the sequence / content checks are reached)
//   op % 4 == 2  valid classic segments of such a sample, a byte mask saying which to send
//   op % 4 == 3  raw bytes straight into every pure decoder
// Invariants (a violation traps): no crash or UB (ASan/UBSan), every sample the intake accepts
// is within its configured ranges, and the counters add up (an abandoned partial payload is a
// pending frame that also counts one segment-missing reject).
#include "gyroless/can/ids.hpp"
#include "gyroless/can/intake.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/can/reassembly.hpp"
#include "gyroless/can/sample.hpp"

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

namespace can = gyroless::can;

namespace {

struct Reader {
  const std::uint8_t* p;
  std::size_t n;
  bool empty() const { return n == 0; }
  std::uint8_t u8() {
    if (n == 0) return 0;
    --n;
    return *p++;
  }
  std::uint16_t u16() { return static_cast<std::uint16_t>(u8() | (u8() << 8)); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(u16()) | (static_cast<std::uint32_t>(u16()) << 16); }
};

void check(bool ok) {
  if (!ok) __builtin_trap();
}

can::SamplePayload payload_from(Reader& r) {
  can::SamplePayload s;
  s.counter = r.u16();
  s.timestamp_us = r.u32();
  for (auto& ph : s.phase) ph = r.u32() & can::kPhaseMask;
  s.status = r.u16();
  const std::uint8_t fill = r.u8();
  for (auto& c : s.counts) {
    // Mostly in range for a 12-bit ADC, sometimes anything.
    c = (fill & 1) ? static_cast<std::int16_t>(r.u16())
                   : static_cast<std::int16_t>(static_cast<int>(r.u16() % 4096) - 2048);
  }
  if (r.u8() == 0xEE) s.version = r.u8();
  return s;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::vector<can::ClusterSpec> specs = [] {
    std::vector<can::ClusterSpec> v(3);
    v[0].id = 1;
    v[0].frequency_hz = {1000.0, 1100.0, 1200.0};
    v[1].id = 2;
    v[1].scale = can::ChannelScale::uniform(16, 5.0, 0.1);
    v[2].id = 0xFFFF;
    return v;
  }();
  // Constructing an intake allocates its 65536-entry id table: build a few once (different
  // counter-gap limits and content options) and reset() the chosen one per input.
  static std::vector<can::SampleIntake> intakes = [] {
    std::vector<can::SampleIntake> v;
    for (const int gap : {1, 2, 100, 32767}) {
      can::IntakeOptions o;
      o.max_counter_gap = static_cast<std::uint16_t>(gap);
      o.require_drive_lock = gap != 2;
      o.reject_saturated = gap != 100;
      o.reject_sensor_fault = gap != 100;
      o.exclude_flagged_sensors = gap == 32767;  // FDIR on: flagged sensors leave the sample
      v.emplace_back(specs, o);
    }
    return v;
  }();
  Reader in{data, size};
  can::SampleIntake& intake = intakes[in.u8() % intakes.size()];
  intake.reset();
  const can::IntakeCounters before = intake.counters();
  std::uint64_t before_cluster_samples = 0;
  for (const auto& cc : intake.cluster_counters()) before_cluster_samples += cc.samples;
  can::Sample out;
  std::uint64_t pushed = 0, samples = 0, ignored = 0, pending = 0, rejected = 0;
  // A segment 0 that abandons a partial payload is pending for its own sample and counts a
  // segment-missing reject for the abandoned one (docs/protocol.md, classic reassembly).
  std::uint64_t abandoned_partials = 0;

  const auto push = [&](const can::Frame& f) {
    const can::IntakeResult r = intake.push(f, out);
    ++pushed;
    switch (r.disposition) {
      case can::Disposition::kSample: {
        ++samples;
        check(r.reject == can::Reject::kNone && r.known_cluster);
        const int idx = intake.cluster_index(r.cluster_id);
        check(idx >= 0 && static_cast<std::size_t>(idx) == out.cluster_index);
        const can::ChannelScale& sc = specs[out.cluster_index].scale;
        for (std::size_t c = 0; c < can::kSampleChannels; ++c) {
          check(out.counts[c] >= sc.min_count[c] && out.counts[c] <= sc.max_count[c]);
          check(std::isfinite(out.y[static_cast<Eigen::Index>(c)]));
        }
        for (int j = 0; j < 3; ++j) check(out.phase_rad[j] >= 0.0 && out.phase_rad[j] < 6.2832);
        check(std::isfinite(out.t) && out.t >= 0.0);
        // Only an excluding intake leaves channels out, never all 21 of them.
        check(out.excluded_channels < (1u << can::kSampleChannels) - 1u);
        check(out.excluded_channels == 0 || intake.options().exclude_flagged_sensors);
        break;
      }
      case can::Disposition::kPending:
        ++pending;
        check(r.reject == can::Reject::kNone);
        if (r.abandoned_partial) ++abandoned_partials;
        break;
      case can::Disposition::kIgnored: ++ignored; check(r.reject == can::Reject::kNone); break;
      case can::Disposition::kRejected: ++rejected; check(r.reject != can::Reject::kNone); break;
    }
  };

  while (!in.empty()) {
    const std::uint8_t op = in.u8();
    switch (op % 4) {
      case 0: {
        can::Frame f;
        const std::uint8_t flags = in.u8();
        f.extended = flags & 1;
        f.fd = flags & 2;
        f.remote = flags & 4;
        f.error = flags & 8;
        f.fd_flags = static_cast<std::uint8_t>(flags >> 4);
        f.id = in.u32();
        if (flags & 0x80) f.id = (f.id & 0x1FFF0000u) | (in.u16() & 0x3u);  // near our clusters
        f.len = static_cast<std::uint8_t>(in.u8() % 65);
        for (std::size_t i = 0; i < f.len; ++i) f.data[i] = in.u8();
        push(f);
        break;
      }
      case 1: {
        const std::uint16_t cluster = static_cast<std::uint16_t>(in.u8() % 4);
        const can::SamplePayload s = payload_from(in);
        can::Frame f = can::make_sample_frame(cluster == 3 ? 0xFFFF : cluster, s);
        const std::uint8_t flip = in.u8();
        if (flip & 0x80) f.data[flip & 0x3F] ^= static_cast<std::uint8_t>(1u << (flip % 8));
        push(f);
        break;
      }
      case 2: {
        const std::uint16_t cluster = static_cast<std::uint16_t>(in.u8() % 4);
        const can::SamplePayload s = payload_from(in);
        const std::uint8_t mask = in.u8();
        const std::uint8_t order = in.u8();
        const auto seg = can::make_sample_segments(cluster == 3 ? 0xFFFF : cluster, s);
        for (std::uint32_t k = 0; k < 8; ++k) {
          const std::uint32_t idx = (order & 1) ? (k ^ (order >> 5)) : k;  // some reordering
          if ((mask >> idx) & 1u) push(seg[idx]);
        }
        break;
      }
      case 3: {
        const std::size_t len = in.u8() % 80;
        std::uint8_t buf[80] = {};
        for (std::size_t i = 0; i < len; ++i) buf[i] = in.u8();
        can::SamplePayload s;
        (void)can::decode_sample_payload(in.u16(), std::span<const std::uint8_t>(buf, len), s);
        can::SegmentReassembler ra;
        (void)ra.push(buf[0] % 10, std::span<const std::uint8_t>(buf, len > 8 ? 8 : len));
        can::Frame f;
        f.extended = buf[1] & 1;
        f.fd = buf[1] & 2;
        f.id = (buf[2] & 1) ? can::rate_state_id(buf[3]) : can::health_id(buf[3]);
        if (buf[2] & 4) f.id = can::roll_state_id(buf[3]);
        if (buf[2] & 2) f.id = buf[4] | ((buf[5] & 7u) << 8);
        f.len = static_cast<std::uint8_t>(len > 64 ? 64 : len);
        std::memcpy(f.data.data(), buf, f.len);
        can::RateState rs;
        (void)can::decode_rate_state(f, rs);
        can::RollState ro;
        (void)can::decode_roll_state(f, ro);
        can::Health h;
        if (can::decode_health(f, h) == can::Reject::kNone) check(h.entry_count() <= 9);
        can::CanasMessage m;
        (void)can::decode_canas_float(f, m);
        (void)can::is_well_formed(f);
        break;
      }
    }
  }
  const can::IntakeCounters& c = intake.counters();
  check(c.frames - before.frames == pushed);
  check(c.samples - before.samples == samples);
  check(c.ignored - before.ignored == ignored);
  check(c.rejected_total() - before.rejected_total() == rejected + abandoned_partials);
  check(c.abandoned - before.abandoned >= abandoned_partials);
  check(samples + ignored + rejected + pending == pushed);
  std::uint64_t per_cluster = 0;
  for (const auto& cc : intake.cluster_counters()) per_cluster += cc.samples;
  check(per_cluster - before_cluster_samples == samples);
  return 0;
}
