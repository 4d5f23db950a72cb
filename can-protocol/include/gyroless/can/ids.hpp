// The 29-bit identifiers of the gyroless frames (docs/protocol.md, "Identifiers").
//
//   bits 28..16  kind (13 bits): which frame
//   bits 15..0   source: the cluster id (sample frames) or the daemon's node id (outputs)
//
// The kinds are chosen so that the 11 most significant identifier bits (the "base id" that
// arbitrates first against 11-bit frames) fall into CANaerospace's user-defined ranges:
// sample, rate-state and roll-state frames at base ids 200..204 (UDH, above every
// normal-operation message), the health frame at 1810 (UDL, low priority).
#pragma once

#include "gyroless/can/frame.hpp"

#include <cstdint>

namespace gyroless::can {

inline constexpr std::uint32_t kKindSample = 0x0320;     // cluster sample, CAN FD, 64 bytes
inline constexpr std::uint32_t kKindSegment0 = 0x0324;   // classic segment k: kKindSegment0 + k
inline constexpr std::uint32_t kSegmentCount = 8;        // segments per sample (classic CAN)
inline constexpr std::uint32_t kKindRateState = 0x0330;  // rate state, CAN FD, 64 bytes
inline constexpr std::uint32_t kKindRollState = 0x0331;  // roll state (filter), CAN FD, 64 bytes
inline constexpr std::uint32_t kKindHealth = 0x1C48;     // health, CAN FD, 64 bytes

constexpr std::uint32_t sample_id(std::uint16_t cluster) noexcept {
  return (kKindSample << 16) | cluster;
}
constexpr std::uint32_t segment_id(std::uint16_t cluster, std::uint32_t index) noexcept {
  return ((kKindSegment0 + (index & 7u)) << 16) | cluster;
}
constexpr std::uint32_t rate_state_id(std::uint8_t node) noexcept {
  return (kKindRateState << 16) | node;
}
constexpr std::uint32_t roll_state_id(std::uint8_t node) noexcept {
  return (kKindRollState << 16) | node;
}
constexpr std::uint32_t health_id(std::uint8_t node) noexcept { return (kKindHealth << 16) | node; }

enum class FrameType : std::uint8_t {
  kForeign,        // not a gyroless frame (any standard-id frame, error frames, other kinds)
  kSample,         // cluster sample (CAN FD)
  kSampleSegment,  // one segment of a cluster sample (classic CAN)
  kRateState,      // gyroless rate state (CAN FD)
  kRollState,      // gyroless roll state of the motion-model filter (CAN FD)
  kHealth,         // gyroless health (CAN FD)
};

struct IdInfo {
  FrameType type{FrameType::kForeign};
  std::uint16_t source{0};  // cluster id or node id
  std::uint8_t segment{0};  // segment index (kSampleSegment)
};

/// What a frame's identifier says it is. Looks only at the identifier and the extended / error
/// flags, never at the data. Rate-state, roll-state and health identifiers with a source above 255 are
/// foreign (node ids are 8 bits).
constexpr IdInfo classify(const Frame& f) noexcept {
  if (!f.extended || f.error || f.id > kExtendedIdMask) return {};
  const std::uint32_t kind = f.id >> 16;
  const auto source = static_cast<std::uint16_t>(f.id & 0xFFFFu);
  if (kind == kKindSample) return {FrameType::kSample, source, 0};
  if (kind >= kKindSegment0 && kind < kKindSegment0 + kSegmentCount) {
    return {FrameType::kSampleSegment, source, static_cast<std::uint8_t>(kind - kKindSegment0)};
  }
  if (source > 0xFF) return {};
  if (kind == kKindRateState) return {FrameType::kRateState, source, 0};
  if (kind == kKindRollState) return {FrameType::kRollState, source, 0};
  if (kind == kKindHealth) return {FrameType::kHealth, source, 0};
  return {};
}

}  // namespace gyroless::can
