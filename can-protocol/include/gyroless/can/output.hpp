// Output frames: CANaerospace rates, the gyroless rate-state, roll-state and health frames
// (docs/protocol.md, "Output frames"). Pure encoders and decoders plus two small stateful
// encoders that keep the message counters. No allocation, no exceptions.
#pragma once

#include "gyroless/can/frame.hpp"
#include "gyroless/can/reject.hpp"
#include "gyroless/estimator/estimate.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

namespace gyroless::can {

// ---------------------------------------------------------------------------------------------
// CANaerospace normal-operation messages (11-bit identifiers, classic CAN, 8 bytes):
//   byte 0 node id, 1 data type, 2 service code, 3 message code, 4..7 data (big-endian).

inline constexpr std::uint8_t kCanasTypeFloat = 2;  // CANaerospace data type FLOAT (IEEE 754)
inline constexpr std::uint16_t kCanasMaxId = 2031;  // highest CANaerospace identifier

/// Identifiers for the six outputs; 0 = do not send. Defaults: the CANaerospace standard
/// identifiers for the body rates (deg/s), and the first identifiers of the low-priority
/// user-defined range (1800..1899) for the angular accelerations (deg/s^2), in the same
/// pitch / roll / yaw order, because CANaerospace defines none for them.
struct CanasIds {
  std::uint16_t roll_rate{304};    // p
  std::uint16_t pitch_rate{303};   // q
  std::uint16_t yaw_rate{305};     // r
  std::uint16_t roll_accel{1801};  // p dot
  std::uint16_t pitch_accel{1800}; // q dot
  std::uint16_t yaw_accel{1802};   // r dot

  /// In p, q, r, p dot, q dot, r dot order.
  std::array<std::uint16_t, 6> in_order() const noexcept {
    return {roll_rate, pitch_rate, yaw_rate, roll_accel, pitch_accel, yaw_accel};
  }
  /// The roll angle of the motion-model filter (deg; CANaerospace "body roll angle", 312),
  /// sent only when the daemon filters ([filter] mode = "forward").
  std::uint16_t roll_angle{312};
};

struct CanasMessage {
  std::uint16_t id{0};
  std::uint8_t node_id{0};
  std::uint8_t data_type{kCanasTypeFloat};
  std::uint8_t service_code{0};
  std::uint8_t message_code{0};
  float value{0.0F};
};

/// A FLOAT normal-operation message: standard id, classic, DLC 8.
Frame make_canas_float(std::uint16_t id, std::uint8_t node_id, std::uint8_t message_code,
                       float value, std::uint8_t service_code = 0) noexcept;
/// Decodes a FLOAT message: standard id <= 2031, classic, 8 bytes, data type FLOAT.
Reject decode_canas_float(const Frame& f, CanasMessage& out) noexcept;

// ---------------------------------------------------------------------------------------------
// Rate state (CAN FD, 64 bytes, little-endian, id rate_state_id(node)):
//    0 u8 version (1)         1 u8 quality (0 good, 1 degraded, 2 invalid)
//    2 u8 clusters fused      3 u8 clusters configured
//    4 u16 counter            6 u16 flags (EstimateFlag bits 0..15)
//    8 u32 timestamp (us, the sensor time of the sample instant, low 32 bits)
//   12 f32 p q r (rad/s)     24 f32 p' q' r' (rad/s^2)
//   36 f32 sigma p q r       48 f32 sigma p' q' r'
//   60 u32 CRC-32C (data id rate_state_id(node))

inline constexpr std::uint8_t kRateStateVersion = 1;

struct RateState {
  std::uint8_t version{kRateStateVersion};
  Quality quality{Quality::kInvalid};
  std::uint8_t clusters_fused{0};
  std::uint8_t clusters_configured{0};
  std::uint16_t counter{0};
  std::uint16_t flags{0};
  std::uint32_t timestamp_us{0};
  std::array<float, 3> w{};            // rad/s
  std::array<float, 3> alpha{};        // rad/s^2
  std::array<float, 3> w_sigma{};      // rad/s
  std::array<float, 3> alpha_sigma{};  // rad/s^2
};

/// The wire values of an estimate. Invalid estimates carry NaN values and sigmas (as in
/// RATES.csv). The timestamp is round(t * 1e6) modulo 2^32; flag bits above 15 are dropped.
RateState rate_state_from(const Estimate& e, std::uint16_t counter,
                          std::uint8_t clusters_configured) noexcept;
Frame make_rate_state(std::uint8_t node_id, const RateState& s) noexcept;
/// Checks FD, extended rate-state id, length 64, version, CRC, quality <= 2.
Reject decode_rate_state(const Frame& f, RateState& out) noexcept;

// ---------------------------------------------------------------------------------------------
// Roll state (CAN FD, 64 bytes, little-endian, id roll_state_id(node)), sent with the
// motion-model filter only, right after the rate-state frame of the same estimate. Its own
// frame because the rate-state frame's 64 bytes (CAN FD's maximum) are full:
//    0 u8 version (1)         1 u8 quality (the estimate's)
//    2 u16 counter (the rate-state frame's of the same estimate)
//    4 u16 flags (EstimateFlag bits 0..15)   6 u16 reserved (0)
//    8 u32 timestamp (us, as the rate-state frame)
//   12 f32 sigma roll (rad)   16 f64 roll (rad, since the filter started, not wrapped)
//   24 f32 roll wrapped to [-pi, pi] (rad)   28..59 reserved (0)
//   60 u32 CRC-32C (data id roll_state_id(node))

inline constexpr std::uint8_t kRollStateVersion = 1;

/// The filter's roll angle for one published estimate.
struct RollValue {
  double rad{0.0};        // integrated roll rate since the filter started (not wrapped)
  double sigma_rad{0.0};  // its 1 sigma
};

struct RollState {
  std::uint8_t version{kRollStateVersion};
  Quality quality{Quality::kInvalid};
  std::uint16_t counter{0};
  std::uint16_t flags{0};
  std::uint32_t timestamp_us{0};
  float roll_sigma{0.0F};  // rad
  double roll{0.0};        // rad, not wrapped
  float roll_wrapped{0.0F};  // rad, IEEE remainder of roll by 2 pi: in [-pi, pi]
};

/// The wire values: NaN angles and sigma unless the estimate is usable and the roll finite.
RollState roll_state_from(const Estimate& e, const RollValue& roll, std::uint16_t counter) noexcept;
Frame make_roll_state(std::uint8_t node_id, const RollState& s) noexcept;
/// Checks FD, extended roll-state id, length 64, version, CRC, quality <= 2, reserved zero.
Reject decode_roll_state(const Frame& f, RollState& out) noexcept;

// ---------------------------------------------------------------------------------------------
// Health (CAN FD, 64 bytes, little-endian, id health_id(node)), sent at a low rate:
//    0 u8 version (1)         1 u8 daemon state
//    2 u16 counter            4 u8 clusters configured   5 u8 first cluster index of this page
//    6 u16 reserved (0)
//    8 u32 frames received   12 u32 frames rejected   16 u32 samples missing
//   20 u32 estimates published
//   24 9 x { u16 cluster id, u8 cluster state, u8 sensor problem mask }
//   60 u32 CRC-32C (data id health_id(node))
// Clusters first_index .. first_index + 8 are in this page; entries past the configured
// count are zero. More than 9 clusters: the sender cycles through the pages.

inline constexpr std::uint8_t kHealthVersion = 1;
inline constexpr std::size_t kHealthEntries = 9;

enum class ClusterState : std::uint8_t {
  kOk = 0,           // samples arrive and are used
  kStale = 1,        // no good sample within the stale timeout
  kExcluded = 2,     // samples arrive but fusion excludes the cluster (outlier / unusable)
  kSensorFault = 3,  // a sensor reports a fault or saturation
  kBadFrames = 4,    // frames arrive but are rejected (CRC, sequence, ...)
  kUnseen = 5,       // nothing received yet
};
inline constexpr std::uint8_t kClusterStateMax = 5;

enum class DaemonState : std::uint8_t {
  kStarting = 0,   // configured, no estimate yet
  kRunning = 1,    // estimates from every configured cluster
  kDegraded = 2,   // estimates, but from fewer clusters than configured
  kNoOutput = 3,   // no usable estimate
  kStopping = 4,   // shutting down
};
inline constexpr std::uint8_t kDaemonStateMax = 4;

struct HealthEntry {
  std::uint16_t cluster_id{0};
  ClusterState state{ClusterState::kUnseen};
  std::uint8_t problem_mask{0};  // bit i: sensor i (F0..V3) saturated or faulty
};

struct Health {
  std::uint8_t version{kHealthVersion};
  DaemonState state{DaemonState::kStarting};
  std::uint16_t counter{0};
  std::uint8_t clusters_configured{0};
  std::uint8_t first_index{0};
  std::uint32_t frames_received{0};   // all modulo 2^32
  std::uint32_t frames_rejected{0};
  std::uint32_t samples_missing{0};
  std::uint32_t estimates_published{0};
  std::array<HealthEntry, kHealthEntries> entries{};

  /// Entries of this page that describe configured clusters.
  std::size_t entry_count() const noexcept;
};

Frame make_health(std::uint8_t node_id, const Health& h) noexcept;
/// Checks FD, extended health id, length 64, version, CRC, enum ranges, reserved bytes and
/// unused entries zero. Unused entries decode as all-zero {0, kOk, 0}.
Reject decode_health(const Frame& f, Health& out) noexcept;

// ---------------------------------------------------------------------------------------------
// Stateful encoders.

struct RateOutputOptions {
  std::uint8_t node_id{1};             // CANaerospace node id 1..255; low byte of our ids
  CanasIds canas{};                    // identifiers of the six CANaerospace messages
  bool send_canas{true};               // send the CANaerospace messages
  bool send_rate_state{true};          // send the rate-state frame (CAN FD)
  bool send_roll_state{true};          // send the roll-state frame (CAN FD) when given a roll
  std::uint8_t clusters_configured{0}; // for the rate-state frame
};

/// Encodes the frames for each fused estimate: up to 7 CANaerospace messages (each with its
/// own message code, +1 per message, wrapping at 256), one rate-state frame and, with the
/// filter's roll angle, one roll-state frame. Both gyroless frames carry the same counter
/// (+1 per estimate that sends either). CANaerospace messages are fail-silent: an invalid
/// estimate sends none of them, so that displays time out instead of showing a number that
/// is not an estimate; the rate-state and roll-state frames are always sent (their quality
/// says invalid).
class RateOutput {
 public:
  static constexpr std::size_t kMaxFrames = 9;
  explicit RateOutput(const RateOutputOptions& options) noexcept : options_(options) {}

  /// Writes the frames into `out` (capacity >= kMaxFrames, else nothing is written) and
  /// returns how many. Order: p, q, r, p', q', r' messages, the roll-angle message (only with
  /// `roll`, the filter's roll angle, finite), the rate-state frame, then the roll-state
  /// frame (only with `roll`).
  std::size_t encode(const Estimate& e, std::span<Frame> out,
                     const RollValue* roll = nullptr) noexcept;

  const RateOutputOptions& options() const noexcept { return options_; }
  std::uint16_t rate_state_counter() const noexcept { return rate_state_counter_; }

 private:
  RateOutputOptions options_;
  std::array<std::uint8_t, 6> message_codes_{};
  std::uint8_t roll_message_code_{0};
  std::uint16_t rate_state_counter_{0};
};

/// Health frames with a running counter and page cycling.
class HealthOutput {
 public:
  explicit HealthOutput(std::uint8_t node_id) noexcept : node_id_(node_id) {}
  /// Encodes one health frame for `page` (the fields and all entries); `page.counter` is
  /// overwritten with the running counter (+1 per frame).
  Frame encode(Health page) noexcept;
  /// Index of the first cluster of the next page to send, given the configured count:
  /// 0, 9, 18, ... and back to 0.
  std::uint8_t next_first_index(std::size_t clusters_configured) noexcept;

 private:
  std::uint8_t node_id_;
  std::uint16_t counter_{0};
  std::size_t next_page_{0};
};

}  // namespace gyroless::can
