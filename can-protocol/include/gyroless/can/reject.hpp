// Why a frame was rejected, and counters by kind.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace gyroless::can {

/// Every reason a frame can be rejected. Stable values (they go into logs and the health
/// frame's counters); new kinds are only ever appended.
enum class Reject : std::uint8_t {
  kNone = 0,            // not rejected
  kWrongLength,         // data length is not the frame type's (DLC)
  kWrongFormat,         // classic where CAN FD is required or vice versa, or a remote frame
  kUnknownVersion,      // format version byte not supported
  kBadCrc,              // end-to-end CRC mismatch
  kBadField,            // a field holds a value its definition does not allow
  kUnknownCluster,      // the cluster id is not configured
  kCounterRepeat,       // sample counter equal to the previous frame's (duplicate / replay)
  kCounterJump,         // sample counter went backwards or jumped by more than the allowed gap
  kTimestampBackwards,  // sensor timestamp did not advance although the counter did
  kPhaseUnlocked,       // the cluster says its vibration drive is not phase locked
  kImpossiblePhase,     // drive phase advance disagrees with the configured frequency
  kCountOutOfRange,     // an ADC count outside the configured ADC range
  kSaturated,           // a sensor is saturated (status bit or a count at the ADC rail)
  kSensorFault,         // a sensor reports a self-test fault
  kSegmentMissing,      // classic segment sequence has a gap: the sample is lost
  kSegmentDuplicate,    // classic segment repeated (identical): dropped, assembly continues
  kSegmentOutOfOrder,   // classic segment not expected here (orphan, reordered)
  kTimestampJump,       // sensor timestamp advanced, but not by the counter advance's periods
};
inline constexpr std::size_t kRejectKinds = 19;  // including kNone

/// Short machine name: "bad-crc".
const char* reject_name(Reject r) noexcept;
/// Human text: "end-to-end CRC mismatch".
const char* to_string(Reject r) noexcept;

/// Counts by kind. counts[0] (kNone) stays 0.
struct RejectCounters {
  std::array<std::uint64_t, kRejectKinds> counts{};

  void add(Reject r) noexcept {
    if (r != Reject::kNone) ++counts[static_cast<std::size_t>(r)];
  }
  std::uint64_t operator[](Reject r) const noexcept {
    return counts[static_cast<std::size_t>(r)];
  }
  std::uint64_t total() const noexcept {
    std::uint64_t sum = 0;
    for (const std::uint64_t c : counts) sum += c;
    return sum;
  }
};

}  // namespace gyroless::can
