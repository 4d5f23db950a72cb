#include "gyroless/can/output.hpp"

#include "bytes.hpp"
#include "gyroless/can/crc.hpp"
#include "gyroless/can/ids.hpp"
#include "gyroless/can/sample.hpp"

#include <cmath>
#include <limits>

namespace gyroless::can {
namespace {

constexpr double kRadToDeg = 57.295779513082320876798154814105;

Frame fd_frame(std::uint32_t id) noexcept {
  Frame f;
  f.id = id;
  f.extended = true;
  f.fd = true;
  f.fd_flags = kFdFlagBrs;
  f.len = static_cast<std::uint8_t>(kPayloadSize);
  return f;
}

void seal(Frame& f) noexcept {
  const std::uint32_t crc =
      e2e_crc(f.id, std::span<const std::uint8_t, kPayloadSize>(f.data).first<kCrcOffset>());
  detail::put_u32le(f.data.data() + kCrcOffset, crc);
}

// Common checks of our FD output frames: format, kind, length, version, CRC.
Reject check_fd(const Frame& f, FrameType type, std::uint8_t version) noexcept {
  if (!f.extended || f.error || classify(f).type != type) return Reject::kWrongFormat;
  if (!f.fd || f.remote) return Reject::kWrongFormat;
  if (f.len != kPayloadSize) return Reject::kWrongLength;
  if (f.data[0] != version) return Reject::kUnknownVersion;
  const std::uint32_t crc =
      e2e_crc(f.id, std::span<const std::uint8_t, kPayloadSize>(f.data).first<kCrcOffset>());
  if (crc != detail::get_u32le(f.data.data() + kCrcOffset)) return Reject::kBadCrc;
  return Reject::kNone;
}

float to_f32(double v) noexcept { return static_cast<float>(v); }

// round(t * 1e6) modulo 2^32 (two's-complement wrap of the 64-bit count, negative times
// too); 0 for a time that is not finite or out of range.
std::uint32_t wire_timestamp(double t) noexcept {
  if (!std::isfinite(t)) return 0;
  const double us = std::nearbyint(t * 1e6);
  if (!(std::abs(us) < 9.0e18)) return 0;
  return static_cast<std::uint32_t>(static_cast<std::uint64_t>(static_cast<std::int64_t>(us)) &
                                    0xFFFFFFFFu);
}

constexpr double kTwoPi = 6.283185307179586476925286766559;

}  // namespace

// ---------------------------------------------------------------------------------------------
Frame make_canas_float(std::uint16_t id, std::uint8_t node_id, std::uint8_t message_code,
                       float value, std::uint8_t service_code) noexcept {
  Frame f;
  f.id = id & kStandardIdMask;
  f.len = 8;
  f.data[0] = node_id;
  f.data[1] = kCanasTypeFloat;
  f.data[2] = service_code;
  f.data[3] = message_code;
  detail::put_u32be(f.data.data() + 4, detail::float_bits(value));
  return f;
}

Reject decode_canas_float(const Frame& f, CanasMessage& out) noexcept {
  if (f.extended || f.fd || f.remote || f.error || f.id > kCanasMaxId) return Reject::kWrongFormat;
  if (f.len != 8) return Reject::kWrongLength;
  if (f.data[1] != kCanasTypeFloat) return Reject::kBadField;
  out.id = static_cast<std::uint16_t>(f.id);
  out.node_id = f.data[0];
  out.data_type = f.data[1];
  out.service_code = f.data[2];
  out.message_code = f.data[3];
  out.value = detail::bits_float(detail::get_u32be(f.data.data() + 4));
  return Reject::kNone;
}

// ---------------------------------------------------------------------------------------------
RateState rate_state_from(const Estimate& e, std::uint16_t counter,
                          std::uint8_t clusters_configured) noexcept {
  RateState s;
  s.quality = e.quality;
  s.clusters_fused = static_cast<std::uint8_t>(e.clusters < 0 ? 0 : (e.clusters > 255 ? 255 : e.clusters));
  s.clusters_configured = clusters_configured;
  s.counter = counter;
  s.flags = static_cast<std::uint16_t>(e.flags & 0xFFFFu);
  s.timestamp_us = wire_timestamp(e.t);
  const bool usable = e.usable();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (Eigen::Index j = 0; j < 3; ++j) {
    const auto i = static_cast<std::size_t>(j);
    s.w[i] = usable ? to_f32(e.w[j]) : nan;
    s.alpha[i] = usable ? to_f32(e.alpha[j]) : nan;
    s.w_sigma[i] = usable ? to_f32(std::sqrt(e.cov(j, j))) : nan;
    s.alpha_sigma[i] = usable ? to_f32(std::sqrt(e.cov(j + 3, j + 3))) : nan;
  }
  return s;
}

Frame make_rate_state(std::uint8_t node_id, const RateState& s) noexcept {
  Frame f = fd_frame(rate_state_id(node_id));
  std::uint8_t* p = f.data.data();
  p[0] = s.version;
  p[1] = static_cast<std::uint8_t>(s.quality);
  p[2] = s.clusters_fused;
  p[3] = s.clusters_configured;
  detail::put_u16le(p + 4, s.counter);
  detail::put_u16le(p + 6, s.flags);
  detail::put_u32le(p + 8, s.timestamp_us);
  for (std::size_t j = 0; j < 3; ++j) {
    detail::put_f32le(p + 12 + 4 * j, s.w[j]);
    detail::put_f32le(p + 24 + 4 * j, s.alpha[j]);
    detail::put_f32le(p + 36 + 4 * j, s.w_sigma[j]);
    detail::put_f32le(p + 48 + 4 * j, s.alpha_sigma[j]);
  }
  seal(f);
  return f;
}

Reject decode_rate_state(const Frame& f, RateState& out) noexcept {
  const Reject r = check_fd(f, FrameType::kRateState, kRateStateVersion);
  if (r != Reject::kNone) return r;
  const std::uint8_t* p = f.data.data();
  if (p[1] > static_cast<std::uint8_t>(Quality::kInvalid)) return Reject::kBadField;
  out.version = p[0];
  out.quality = static_cast<Quality>(p[1]);
  out.clusters_fused = p[2];
  out.clusters_configured = p[3];
  out.counter = detail::get_u16le(p + 4);
  out.flags = detail::get_u16le(p + 6);
  out.timestamp_us = detail::get_u32le(p + 8);
  for (std::size_t j = 0; j < 3; ++j) {
    out.w[j] = detail::get_f32le(p + 12 + 4 * j);
    out.alpha[j] = detail::get_f32le(p + 24 + 4 * j);
    out.w_sigma[j] = detail::get_f32le(p + 36 + 4 * j);
    out.alpha_sigma[j] = detail::get_f32le(p + 48 + 4 * j);
  }
  return Reject::kNone;
}

// ---------------------------------------------------------------------------------------------
RollState roll_state_from(const Estimate& e, const RollValue& roll, std::uint16_t counter) noexcept {
  RollState s;
  s.quality = e.quality;
  s.counter = counter;
  s.flags = static_cast<std::uint16_t>(e.flags & 0xFFFFu);
  s.timestamp_us = wire_timestamp(e.t);
  if (e.usable() && std::isfinite(roll.rad) && std::isfinite(roll.sigma_rad)) {
    s.roll = roll.rad;
    s.roll_sigma = to_f32(roll.sigma_rad);
    s.roll_wrapped = to_f32(std::remainder(roll.rad, kTwoPi));
  } else {
    s.roll = std::numeric_limits<double>::quiet_NaN();
    s.roll_sigma = std::numeric_limits<float>::quiet_NaN();
    s.roll_wrapped = std::numeric_limits<float>::quiet_NaN();
  }
  return s;
}

Frame make_roll_state(std::uint8_t node_id, const RollState& s) noexcept {
  Frame f = fd_frame(roll_state_id(node_id));
  std::uint8_t* p = f.data.data();
  p[0] = s.version;
  p[1] = static_cast<std::uint8_t>(s.quality);
  detail::put_u16le(p + 2, s.counter);
  detail::put_u16le(p + 4, s.flags);
  detail::put_u32le(p + 8, s.timestamp_us);
  detail::put_f32le(p + 12, s.roll_sigma);
  detail::put_f64le(p + 16, s.roll);
  detail::put_f32le(p + 24, s.roll_wrapped);
  seal(f);
  return f;
}

Reject decode_roll_state(const Frame& f, RollState& out) noexcept {
  const Reject r = check_fd(f, FrameType::kRollState, kRollStateVersion);
  if (r != Reject::kNone) return r;
  const std::uint8_t* p = f.data.data();
  if (p[1] > static_cast<std::uint8_t>(Quality::kInvalid)) return Reject::kBadField;
  if (p[6] != 0 || p[7] != 0) return Reject::kBadField;
  for (std::size_t i = 28; i < kCrcOffset; ++i) {
    if (p[i] != 0) return Reject::kBadField;
  }
  out.version = p[0];
  out.quality = static_cast<Quality>(p[1]);
  out.counter = detail::get_u16le(p + 2);
  out.flags = detail::get_u16le(p + 4);
  out.timestamp_us = detail::get_u32le(p + 8);
  out.roll_sigma = detail::get_f32le(p + 12);
  out.roll = detail::get_f64le(p + 16);
  out.roll_wrapped = detail::get_f32le(p + 24);
  return Reject::kNone;
}

// ---------------------------------------------------------------------------------------------
std::size_t Health::entry_count() const noexcept {
  if (first_index >= clusters_configured) return 0;
  const std::size_t left = static_cast<std::size_t>(clusters_configured - first_index);
  return left < kHealthEntries ? left : kHealthEntries;
}

Frame make_health(std::uint8_t node_id, const Health& h) noexcept {
  Frame f = fd_frame(health_id(node_id));
  std::uint8_t* p = f.data.data();
  p[0] = h.version;
  p[1] = static_cast<std::uint8_t>(h.state);
  detail::put_u16le(p + 2, h.counter);
  p[4] = h.clusters_configured;
  p[5] = h.first_index;
  detail::put_u32le(p + 8, h.frames_received);
  detail::put_u32le(p + 12, h.frames_rejected);
  detail::put_u32le(p + 16, h.samples_missing);
  detail::put_u32le(p + 20, h.estimates_published);
  const std::size_t n = h.entry_count();
  for (std::size_t i = 0; i < n; ++i) {
    std::uint8_t* e = p + 24 + 4 * i;
    detail::put_u16le(e, h.entries[i].cluster_id);
    e[2] = static_cast<std::uint8_t>(h.entries[i].state);
    e[3] = static_cast<std::uint8_t>(h.entries[i].problem_mask & 0x7Fu);
  }
  seal(f);
  return f;
}

Reject decode_health(const Frame& f, Health& out) noexcept {
  const Reject r = check_fd(f, FrameType::kHealth, kHealthVersion);
  if (r != Reject::kNone) return r;
  const std::uint8_t* p = f.data.data();
  if (p[1] > kDaemonStateMax || p[6] != 0 || p[7] != 0) return Reject::kBadField;
  Health h;
  h.version = p[0];
  h.state = static_cast<DaemonState>(p[1]);
  h.counter = detail::get_u16le(p + 2);
  h.clusters_configured = p[4];
  h.first_index = p[5];
  h.frames_received = detail::get_u32le(p + 8);
  h.frames_rejected = detail::get_u32le(p + 12);
  h.samples_missing = detail::get_u32le(p + 16);
  h.estimates_published = detail::get_u32le(p + 20);
  const std::size_t n = h.entry_count();
  for (std::size_t i = 0; i < kHealthEntries; ++i) {
    const std::uint8_t* e = p + 24 + 4 * i;
    if (i >= n) {
      if (e[0] != 0 || e[1] != 0 || e[2] != 0 || e[3] != 0) return Reject::kBadField;
      h.entries[i] = HealthEntry{0, static_cast<ClusterState>(0), 0};  // as on the wire
      continue;
    }
    if (e[2] > kClusterStateMax || (e[3] & 0x80u) != 0) return Reject::kBadField;
    h.entries[i].cluster_id = detail::get_u16le(e);
    h.entries[i].state = static_cast<ClusterState>(e[2]);
    h.entries[i].problem_mask = e[3];
  }
  out = h;
  return Reject::kNone;
}

// ---------------------------------------------------------------------------------------------
std::size_t RateOutput::encode(const Estimate& e, std::span<Frame> out,
                              const RollValue* roll) noexcept {
  if (out.size() < kMaxFrames) return 0;
  std::size_t n = 0;
  if (options_.send_canas && e.usable()) {
    const std::array<std::uint16_t, 6> ids = options_.canas.in_order();
    const std::array<double, 6> values{e.w.x(), e.w.y(), e.w.z(),
                                       e.alpha.x(), e.alpha.y(), e.alpha.z()};
    for (std::size_t i = 0; i < 6; ++i) {
      if (ids[i] == 0) continue;
      out[n++] = make_canas_float(ids[i], options_.node_id, message_codes_[i],
                                  to_f32(values[i] * kRadToDeg));
      message_codes_[i] = static_cast<std::uint8_t>(message_codes_[i] + 1u);
    }
    if (roll != nullptr && std::isfinite(roll->rad) && options_.canas.roll_angle != 0) {
      out[n++] = make_canas_float(options_.canas.roll_angle, options_.node_id, roll_message_code_,
                                  to_f32(roll->rad * kRadToDeg));
      roll_message_code_ = static_cast<std::uint8_t>(roll_message_code_ + 1u);
    }
  }
  const bool roll_state = roll != nullptr && options_.send_roll_state;
  if (options_.send_rate_state) {
    out[n++] = make_rate_state(options_.node_id,
                               rate_state_from(e, rate_state_counter_, options_.clusters_configured));
  }
  if (roll_state) {
    out[n++] = make_roll_state(options_.node_id, roll_state_from(e, *roll, rate_state_counter_));
  }
  if (options_.send_rate_state || roll_state) {
    rate_state_counter_ = static_cast<std::uint16_t>(rate_state_counter_ + 1u);
  }
  return n;
}

Frame HealthOutput::encode(Health page) noexcept {
  page.counter = counter_;
  counter_ = static_cast<std::uint16_t>(counter_ + 1u);
  return make_health(node_id_, page);
}

std::uint8_t HealthOutput::next_first_index(std::size_t clusters_configured) noexcept {
  const std::size_t pages =
      clusters_configured == 0 ? 1 : (clusters_configured + kHealthEntries - 1) / kHealthEntries;
  if (next_page_ >= pages) next_page_ = 0;
  const std::size_t first = next_page_ * kHealthEntries;
  next_page_ = next_page_ + 1 >= pages ? 0 : next_page_ + 1;
  return static_cast<std::uint8_t>(first > 255 ? 255 : first);
}

}  // namespace gyroless::can
