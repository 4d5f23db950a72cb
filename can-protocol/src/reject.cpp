#include "gyroless/can/reject.hpp"

namespace gyroless::can {
namespace {

struct Names {
  const char* name;
  const char* text;
};
constexpr Names kNames[kRejectKinds] = {
    {"none", "not rejected"},
    {"wrong-length", "wrong data length (DLC) for the frame type"},
    {"wrong-format", "wrong frame format (CAN FD / classic / remote)"},
    {"unknown-version", "unknown format version"},
    {"bad-crc", "end-to-end CRC mismatch"},
    {"bad-field", "field value out of its defined range"},
    {"unknown-cluster", "cluster id not configured"},
    {"counter-repeat", "sample counter repeated (duplicate or replayed frame)"},
    {"counter-jump", "sample counter jumped (backwards or beyond the allowed gap)"},
    {"timestamp-backwards", "sensor timestamp did not advance"},
    {"phase-unlocked", "vibration drive not phase locked"},
    {"impossible-phase", "drive phase advance disagrees with the configured frequency"},
    {"count-out-of-range", "ADC count outside the configured ADC range"},
    {"saturated", "sensor saturated"},
    {"sensor-fault", "sensor self-test fault"},
    {"segment-missing", "classic segment missing: sample lost"},
    {"segment-duplicate", "classic segment duplicated"},
    {"segment-out-of-order", "classic segment out of order"},
    {"timestamp-jump", "sensor timestamp does not fit the counter advance"},
};

std::size_t index(Reject r) noexcept {
  const auto i = static_cast<std::size_t>(r);
  return i < kRejectKinds ? i : 0;
}

}  // namespace

const char* reject_name(Reject r) noexcept { return kNames[index(r)].name; }
const char* to_string(Reject r) noexcept { return kNames[index(r)].text; }

}  // namespace gyroless::can
