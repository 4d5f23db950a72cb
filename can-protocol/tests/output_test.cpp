// Output frames: CANaerospace bytes exactly as the standard lays them out, the rate-state,
// roll-state and health frames' round trips and rejections, and the stateful encoders'
// counters.
#include "gyroless/can/crc.hpp"
#include "gyroless/can/ids.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/can/sample.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

namespace gyroless::can {
namespace {

constexpr double kDeg = 180.0 / 3.14159265358979323846;

Estimate good_estimate() {
  Estimate e;
  e.t = 12.345678;
  e.w = Vec3(0.1, -0.2, 0.3);
  e.alpha = Vec3(1.5, -2.5, 3.5);
  e.cov = Mat6::Zero();
  for (int i = 0; i < 6; ++i) e.cov(i, i) = 1e-4 * (i + 1) * (i + 1);
  e.flags = kFlagSignFromHint | kFlagDegraded;
  e.quality = Quality::kDegraded;
  e.clusters = 3;
  return e;
}

std::uint32_t be32(const Frame& f) {
  return (std::uint32_t{f.data[4]} << 24) | (std::uint32_t{f.data[5]} << 16) |
         (std::uint32_t{f.data[6]} << 8) | f.data[7];
}
std::uint32_t bits(float v) {
  std::uint32_t u;
  std::memcpy(&u, &v, 4);
  return u;
}

TEST(CanAerospace, FloatMessageLayout) {
  const Frame f = make_canas_float(303, 0x42, 7, 1.0F);
  EXPECT_EQ(f.id, 303u);
  EXPECT_FALSE(f.extended);
  EXPECT_FALSE(f.fd);
  EXPECT_EQ(f.len, 8);
  EXPECT_EQ(f.data[0], 0x42);  // node id
  EXPECT_EQ(f.data[1], 2);     // data type FLOAT
  EXPECT_EQ(f.data[2], 0);     // service code
  EXPECT_EQ(f.data[3], 7);     // message code
  EXPECT_EQ(f.data[4], 0x3F);  // 1.0f = 0x3F800000, big-endian
  EXPECT_EQ(f.data[5], 0x80);
  EXPECT_EQ(f.data[6], 0x00);
  EXPECT_EQ(f.data[7], 0x00);
  CanasMessage m;
  ASSERT_EQ(decode_canas_float(f, m), Reject::kNone);
  EXPECT_EQ(m.id, 303);
  EXPECT_EQ(m.node_id, 0x42);
  EXPECT_EQ(m.message_code, 7);
  EXPECT_EQ(m.value, 1.0F);
  Frame bad = f;
  bad.data[1] = 3;  // LONG
  EXPECT_EQ(decode_canas_float(bad, m), Reject::kBadField);
  bad = f;
  bad.len = 7;
  EXPECT_EQ(decode_canas_float(bad, m), Reject::kWrongLength);
  bad = f;
  bad.extended = true;
  EXPECT_EQ(decode_canas_float(bad, m), Reject::kWrongFormat);
  bad = f;
  bad.id = 2032;
  EXPECT_EQ(decode_canas_float(bad, m), Reject::kWrongFormat);
}

TEST(RateOutput, SendsStandardRatesInDegreesAndCountsMessageCodes) {
  RateOutputOptions o;
  o.node_id = 9;
  o.clusters_configured = 4;
  RateOutput out(o);
  std::array<Frame, RateOutput::kMaxFrames> frames;
  const Estimate e = good_estimate();
  for (int n = 0; n < 300; ++n) {
    ASSERT_EQ(out.encode(e, frames), 7u);
    const std::array<std::uint16_t, 6> ids{304, 303, 305, 1801, 1800, 1802};
    const std::array<double, 6> v{e.w.x(), e.w.y(), e.w.z(), e.alpha.x(), e.alpha.y(), e.alpha.z()};
    for (std::size_t i = 0; i < 6; ++i) {
      CanasMessage m;
      ASSERT_EQ(decode_canas_float(frames[i], m), Reject::kNone);
      EXPECT_EQ(m.id, ids[i]);
      EXPECT_EQ(m.node_id, 9);
      EXPECT_EQ(m.service_code, 0);
      EXPECT_EQ(m.message_code, static_cast<std::uint8_t>(n));  // +1 per message, wraps at 256
      EXPECT_EQ(be32(frames[i]), bits(static_cast<float>(v[i] * kDeg)));
    }
    RateState s;
    ASSERT_EQ(decode_rate_state(frames[6], s), Reject::kNone);
    EXPECT_EQ(frames[6].id, rate_state_id(9));
    EXPECT_EQ(s.counter, n);
    EXPECT_EQ(s.clusters_configured, 4);
  }
}

TEST(RateOutput, SendsTheFiltersRollAngleAsTheStandardBodyRollAngle) {
  // CANaerospace 312 "body roll angle", deg, roll right +, with its own message code, after
  // the six rate messages; only when given one; never for an invalid estimate. The roll-state
  // frame follows the rate-state frame with the same counter.
  RateOutputOptions o;
  o.node_id = 3;
  RateOutput out(o);
  std::array<Frame, RateOutput::kMaxFrames> frames;
  const Estimate e = good_estimate();
  const RollValue roll{123.456, 0.0125};  // rad: many turns, not wrapped
  for (int n = 0; n < 3; ++n) {
    ASSERT_EQ(out.encode(e, frames, &roll), 9u);
    CanasMessage m;
    ASSERT_EQ(decode_canas_float(frames[6], m), Reject::kNone);
    EXPECT_EQ(m.id, 312);
    EXPECT_EQ(m.node_id, 3);
    EXPECT_EQ(m.message_code, n);
    EXPECT_EQ(be32(frames[6]), bits(static_cast<float>(roll.rad * kDeg)));
    RateState s;
    ASSERT_EQ(decode_rate_state(frames[7], s), Reject::kNone);
    RollState r;
    ASSERT_EQ(decode_roll_state(frames[8], r), Reject::kNone);
    EXPECT_EQ(frames[8].id, roll_state_id(3));
    EXPECT_EQ(r.counter, s.counter);
    EXPECT_EQ(r.counter, n);
    EXPECT_EQ(r.timestamp_us, s.timestamp_us);
    EXPECT_EQ(r.roll, roll.rad);  // float64 on the wire: exact
  }
  EXPECT_EQ(out.encode(e, frames), 7u);  // no roll angle given: neither roll frame
  EXPECT_EQ(out.rate_state_counter(), 4);
  Estimate bad = e;
  bad.quality = Quality::kInvalid;
  // Fail-silent on CANaerospace; the two gyroless frames say invalid.
  ASSERT_EQ(out.encode(bad, frames, &roll), 2u);
  RollState r;
  ASSERT_EQ(decode_roll_state(frames[1], r), Reject::kNone);
  EXPECT_EQ(r.quality, Quality::kInvalid);
  EXPECT_TRUE(std::isnan(r.roll) && std::isnan(r.roll_sigma) && std::isnan(r.roll_wrapped));
  const RollValue nan{std::nan(""), std::nan("")};
  ASSERT_EQ(out.encode(e, frames, &nan), 8u);  // no 312 for an unknown angle; NaN roll state
  ASSERT_EQ(decode_roll_state(frames[7], r), Reject::kNone);
  EXPECT_TRUE(std::isnan(r.roll));
  o.canas.roll_angle = 0;  // switched off
  RateOutput off(o);
  EXPECT_EQ(off.encode(e, frames, &roll), 8u);
  EXPECT_EQ(classify(frames[7]).type, FrameType::kRollState);
  o.send_roll_state = false;
  RateOutput no_frame(o);
  EXPECT_EQ(no_frame.encode(e, frames, &roll), 7u);
  EXPECT_EQ(classify(frames[6]).type, FrameType::kRateState);
  // Without rate-state frames, the roll state still counts +1 per frame.
  o.send_roll_state = true;
  o.send_rate_state = false;
  RateOutput roll_only(o);
  for (int n = 0; n < 2; ++n) {
    ASSERT_EQ(roll_only.encode(e, frames, &roll), 7u);
    ASSERT_EQ(decode_roll_state(frames[6], r), Reject::kNone);
    EXPECT_EQ(r.counter, n);
  }
}

TEST(RateOutput, IsFailSilentOnCanAerospaceForInvalidEstimates) {
  RateOutput out(RateOutputOptions{});
  std::array<Frame, RateOutput::kMaxFrames> frames;
  Estimate e = good_estimate();
  e.quality = Quality::kInvalid;
  ASSERT_EQ(out.encode(e, frames), 1u);
  RateState s;
  ASSERT_EQ(decode_rate_state(frames[0], s), Reject::kNone);
  EXPECT_EQ(s.quality, Quality::kInvalid);
  EXPECT_TRUE(std::isnan(s.w[0]) && std::isnan(s.alpha_sigma[2]));
  // The CANaerospace message codes did not advance: the next valid estimate sends code 0.
  e.quality = Quality::kGood;
  ASSERT_EQ(out.encode(e, frames), 7u);
  EXPECT_EQ(frames[0].data[3], 0);
  EXPECT_EQ(out.rate_state_counter(), 2);
}

TEST(RateOutput, OptionsAndCapacity) {
  RateOutputOptions o;
  o.canas.roll_accel = o.canas.pitch_accel = o.canas.yaw_accel = 0;
  RateOutput rates_only(o);
  std::array<Frame, RateOutput::kMaxFrames> frames;
  EXPECT_EQ(rates_only.encode(good_estimate(), frames), 4u);
  EXPECT_EQ(rates_only.encode(good_estimate(), std::span<Frame>(frames.data(), RateOutput::kMaxFrames - 1)), 0u);
  o.send_rate_state = false;
  o.send_canas = false;
  RateOutput none(o);
  EXPECT_EQ(none.encode(good_estimate(), frames), 0u);
}

TEST(RateState, RoundTripsAndMapsTheEstimate) {
  const Estimate e = good_estimate();
  const RateState s = rate_state_from(e, 0xABCD, 5);
  EXPECT_EQ(s.timestamp_us, 12345678u);
  EXPECT_EQ(s.flags, kFlagSignFromHint | kFlagDegraded);
  EXPECT_EQ(s.clusters_fused, 3);
  EXPECT_EQ(s.quality, Quality::kDegraded);
  EXPECT_FLOAT_EQ(s.w_sigma[1], 0.02F);
  EXPECT_FLOAT_EQ(s.alpha_sigma[2], 0.06F);
  const Frame f = make_rate_state(200, s);
  EXPECT_TRUE(is_well_formed(f));
  EXPECT_TRUE(f.fd && f.extended);
  EXPECT_EQ(f.len, 64);
  EXPECT_EQ(f.data[0], 1);
  EXPECT_EQ(f.data[1], 1);
  EXPECT_EQ(f.data[2], 3);
  EXPECT_EQ(f.data[3], 5);
  EXPECT_EQ(f.data[4], 0xCD);
  EXPECT_EQ(f.data[5], 0xAB);
  RateState d;
  ASSERT_EQ(decode_rate_state(f, d), Reject::kNone);
  EXPECT_EQ(d.counter, 0xABCD);
  EXPECT_EQ(d.timestamp_us, s.timestamp_us);
  EXPECT_EQ(d.w, s.w);
  EXPECT_EQ(d.alpha, s.alpha);
  EXPECT_EQ(d.w_sigma, s.w_sigma);
  EXPECT_EQ(d.alpha_sigma, s.alpha_sigma);
  EXPECT_FLOAT_EQ(d.w[2], 0.3F);
}

TEST(RateState, TimestampWrapsAndFlagsAreMasked) {
  Estimate e = good_estimate();
  e.t = 4294.967296 + 1.5;  // 2^32 us + 1.5 s
  EXPECT_EQ(rate_state_from(e, 0, 0).timestamp_us, 1500000u);
  e.t = -0.000001;
  EXPECT_EQ(rate_state_from(e, 0, 0).timestamp_us, 0xFFFFFFFFu);
  e.t = std::nan("");
  EXPECT_EQ(rate_state_from(e, 0, 0).timestamp_us, 0u);
  e.flags = 0xFFFF0001u;
  EXPECT_EQ(rate_state_from(e, 0, 0).flags, 1u);
  e.clusters = 1000;
  EXPECT_EQ(rate_state_from(e, 0, 0).clusters_fused, 255);
}

/// Every single-bit flip of a sealed 64-byte frame is caught: by the CRC, or by the version
/// check where the flip is in byte 0.
template <class Decoded, class Decode>
void expect_every_bit_flip_rejected(const Frame& good, Decode decode) {
  Decoded d;
  for (std::size_t bit = 0; bit < 512; ++bit) {
    Frame f = good;
    f.data[bit / 8] = static_cast<std::uint8_t>(f.data[bit / 8] ^ (1u << (bit % 8)));
    const Reject r = decode(f, d);
    EXPECT_TRUE(r == Reject::kBadCrc || r == Reject::kUnknownVersion) << bit;
  }
}

TEST(RateState, RejectsCorruption) {
  const Frame good = make_rate_state(1, rate_state_from(good_estimate(), 1, 1));
  expect_every_bit_flip_rejected<RateState>(good, decode_rate_state);
  RateState d;
  Frame f = good;
  f.len = 48;
  EXPECT_EQ(decode_rate_state(f, d), Reject::kWrongLength);
  f = good;
  f.fd = false;
  EXPECT_EQ(decode_rate_state(f, d), Reject::kWrongFormat);
  f = good;
  f.id = health_id(1);
  EXPECT_EQ(decode_rate_state(f, d), Reject::kWrongFormat);
  RateState q3 = rate_state_from(good_estimate(), 1, 1);
  q3.quality = static_cast<Quality>(3);
  EXPECT_EQ(decode_rate_state(make_rate_state(1, q3), d), Reject::kBadField);
  RateState v2 = q3;
  v2.version = 2;
  EXPECT_EQ(decode_rate_state(make_rate_state(1, v2), d), Reject::kUnknownVersion);
}

// Recomputes the CRC after a deliberate change, so that only the field checks can catch it.
void reseal(Frame& f) {
  const std::uint32_t crc = e2e_crc(f.id, std::span<const std::uint8_t, 64>(f.data).first<60>());
  for (int i = 0; i < 4; ++i) f.data[static_cast<std::size_t>(60 + i)] = static_cast<std::uint8_t>(crc >> (8 * i));
}


TEST(RollState, RoundTripsAndMapsTheEstimate) {
  const Estimate e = good_estimate();
  const double turns = 1.0e6 * 2.0 * 3.14159265358979323846;  // a million turns: 6.3e6 rad
  const RollState s = roll_state_from(e, RollValue{turns + 0.75, 0.003}, 0x1234);
  EXPECT_EQ(s.quality, Quality::kDegraded);
  EXPECT_EQ(s.flags, kFlagSignFromHint | kFlagDegraded);
  EXPECT_EQ(s.timestamp_us, 12345678u);
  EXPECT_FLOAT_EQ(s.roll_sigma, 0.003F);
  // The wrapped angle keeps float32 resolution where the unwrapped one would not.
  EXPECT_NEAR(s.roll_wrapped, 0.75, 1e-6);
  EXPECT_FLOAT_EQ(roll_state_from(e, RollValue{-4.0, 0.0}, 0).roll_wrapped,
                  static_cast<float>(-4.0 + 2.0 * 3.14159265358979323846));
  const Frame f = make_roll_state(9, s);
  EXPECT_TRUE(is_well_formed(f));
  EXPECT_TRUE(f.fd && f.extended && (f.fd_flags & kFdFlagBrs));
  EXPECT_EQ(f.id, 0x03310009u);
  EXPECT_EQ(f.len, 64);
  EXPECT_EQ(f.data[0], 1);
  EXPECT_EQ(f.data[1], 1);
  EXPECT_EQ(f.data[2], 0x34);
  EXPECT_EQ(f.data[3], 0x12);
  // Little-endian IEEE 754 binary64 at byte 16.
  std::uint64_t u = 0;
  const double v = turns + 0.75;
  std::memcpy(&u, &v, 8);
  for (std::size_t i = 0; i < 8; ++i) EXPECT_EQ(f.data[16 + i], static_cast<std::uint8_t>(u >> (8 * i)));
  for (std::size_t i = 28; i < 60; ++i) EXPECT_EQ(f.data[i], 0) << i;
  RollState d;
  ASSERT_EQ(decode_roll_state(f, d), Reject::kNone);
  EXPECT_EQ(d.counter, 0x1234);
  EXPECT_EQ(d.flags, s.flags);
  EXPECT_EQ(d.timestamp_us, s.timestamp_us);
  EXPECT_EQ(d.roll, s.roll);
  EXPECT_EQ(d.roll_sigma, s.roll_sigma);
  EXPECT_EQ(d.roll_wrapped, s.roll_wrapped);
  EXPECT_EQ(classify(f).type, FrameType::kRollState);
  EXPECT_EQ(classify(f).source, 9);
}

TEST(RollState, RejectsCorruption) {
  const Frame good = make_roll_state(1, roll_state_from(good_estimate(), RollValue{1.0, 0.1}, 7));
  expect_every_bit_flip_rejected<RollState>(good, decode_roll_state);
  RollState d;
  Frame f = good;
  f.len = 32;
  EXPECT_EQ(decode_roll_state(f, d), Reject::kWrongLength);
  f = good;
  f.fd = false;
  EXPECT_EQ(decode_roll_state(f, d), Reject::kWrongFormat);
  f = good;
  f.id = rate_state_id(1);  // a rate-state frame is not a roll-state frame, and back
  EXPECT_EQ(decode_roll_state(f, d), Reject::kWrongFormat);
  RateState rs;
  EXPECT_EQ(decode_rate_state(good, rs), Reject::kWrongFormat);
  // Field checks, behind a valid CRC: quality 3, reserved bytes.
  for (const std::size_t at : {std::size_t{1}, std::size_t{6}, std::size_t{7}, std::size_t{28},
                               std::size_t{45}, std::size_t{59}}) {
    f = good;
    f.data[at] = at == 1 ? 3 : 1;
    reseal(f);
    EXPECT_EQ(decode_roll_state(f, d), Reject::kBadField) << at;
  }
  f = good;
  f.data[0] = 2;
  reseal(f);
  EXPECT_EQ(decode_roll_state(f, d), Reject::kUnknownVersion);
}

Health some_health(std::uint8_t configured, std::uint8_t first) {
  Health h;
  h.state = DaemonState::kDegraded;
  h.clusters_configured = configured;
  h.first_index = first;
  h.frames_received = 0xDEADBEEF;
  h.frames_rejected = 12;
  h.samples_missing = 34;
  h.estimates_published = 56;
  for (std::size_t i = 0; i < h.entry_count(); ++i) {
    h.entries[i].cluster_id = static_cast<std::uint16_t>(1000 + first + i);
    h.entries[i].state = static_cast<ClusterState>((first + i) % 6);
    h.entries[i].problem_mask = static_cast<std::uint8_t>(i * 13 % 128);
  }
  return h;
}

TEST(Health, RoundTripsWithPages) {
  HealthOutput out(3);
  const std::size_t configured = 20;  // pages at 0, 9, 18
  for (int n = 0; n < 7; ++n) {
    const std::uint8_t first = out.next_first_index(configured);
    constexpr std::array<int, 3> kFirst{0, 9, 18};
    EXPECT_EQ(first, kFirst[static_cast<std::size_t>(n % 3)]);
    const Health h = some_health(static_cast<std::uint8_t>(configured), first);
    EXPECT_EQ(h.entry_count(), first == 18 ? 2u : 9u);
    const Frame f = out.encode(h);
    EXPECT_EQ(f.id, health_id(3));
    EXPECT_TRUE(is_well_formed(f));
    Health d;
    ASSERT_EQ(decode_health(f, d), Reject::kNone);
    EXPECT_EQ(d.counter, n);
    EXPECT_EQ(d.state, DaemonState::kDegraded);
    EXPECT_EQ(d.frames_received, 0xDEADBEEF);
    EXPECT_EQ(d.samples_missing, 34u);
    EXPECT_EQ(d.first_index, first);
    for (std::size_t i = 0; i < kHealthEntries; ++i) {
      const bool used = i < h.entry_count();
      EXPECT_EQ(d.entries[i].cluster_id, used ? h.entries[i].cluster_id : 0);
      EXPECT_EQ(d.entries[i].state, used ? h.entries[i].state : ClusterState::kOk);
      EXPECT_EQ(d.entries[i].problem_mask, used ? h.entries[i].problem_mask : 0);
    }
  }
  HealthOutput single(1);
  EXPECT_EQ(single.next_first_index(0), 0);
  EXPECT_EQ(single.next_first_index(9), 0);
  EXPECT_EQ(single.next_first_index(9), 0);
}

TEST(Health, RejectsBadFields) {
  Health d;
  Health h = some_health(2, 0);
  h.state = static_cast<DaemonState>(5);
  EXPECT_EQ(decode_health(make_health(1, h), d), Reject::kBadField);
  h = some_health(2, 0);
  h.entries[1].state = static_cast<ClusterState>(6);
  EXPECT_EQ(decode_health(make_health(1, h), d), Reject::kBadField);
  h = some_health(2, 0);
  Frame f = make_health(1, h);
  f.data[24 + 4 * 5] = 1;  // an entry past the configured count must be zero
  reseal(f);
  EXPECT_EQ(decode_health(f, d), Reject::kBadField);
  f = make_health(1, some_health(2, 0));
  f.data[7] = 1;  // reserved
  reseal(f);
  EXPECT_EQ(decode_health(f, d), Reject::kBadField);
  f = make_health(1, some_health(2, 0));
  f.data[24 + 3] = 0x80;  // problem mask has 7 bits
  reseal(f);
  EXPECT_EQ(decode_health(f, d), Reject::kBadField);
  expect_every_bit_flip_rejected<Health>(make_health(1, some_health(2, 0)), decode_health);
}

}  // namespace
}  // namespace gyroless::can

namespace gyroless::can {
namespace {

// The CANaerospace example of docs/protocol.md: q = 10 deg/s from node 1, message code 0.
TEST(CanAerospace, DocumentedExample) {
  const Frame f = make_canas_float(303, 1, 0, 10.0F);
  const std::array<std::uint8_t, 8> expected{0x01, 0x02, 0x00, 0x00, 0x41, 0x20, 0x00, 0x00};
  EXPECT_TRUE(std::equal(expected.begin(), expected.end(), f.data.begin()));
}

}  // namespace
}  // namespace gyroless::can
