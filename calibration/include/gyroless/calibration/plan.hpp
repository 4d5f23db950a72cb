// The spin-table test plan: which mount, axis tilt and table rate hold over which span of a
// calibration recording (docs/calibration.md, "The plan file").
//
// The file is TOML. Every problem is a CalibrationError whose message starts with "file:line:".
// Degrees and deg/s exist only in the file (keys ending in _deg, _deg_s); everything here is SI.
#pragma once

#include "gyroless/core/cluster.hpp"
#include "gyroless/core/types.hpp"

#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace gyroless::calibration {

/// Every error of the calibration module: bad plan, bad recording, failed or unobservable fit,
/// bad calibration file. The message names the file:line, segment or frame it is about.
class CalibrationError : public std::runtime_error {
 public:
  enum class Kind {
    kPlan,          // the plan file is invalid (exit 78)
    kInput,         // a file cannot be opened or read (exit 66)
    kData,          // the recording does not support a calibration (exit 65)
    kUnobservable,  // the plan leaves parameters unobservable (exit 65)
    kSolve,         // Ceres did not converge to a usable solution (exit 65)
    kModel,         // the fit leaves structure the model cannot explain (exit 65)
    kFile,          // a calibration file is invalid (exit 78)
  };
  CalibrationError(Kind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
  Kind kind() const noexcept { return kind_; }

 private:
  Kind kind_;
};

/// How the cluster sits on the table. table_from_cluster maps cluster axes into the table
/// frame (z = table axis): v_T = R v_C.
struct PlanMount {
  std::string name;
  int line{0};                               // line of its [[mount]] header
  std::string axis;                          // "+x" ... "-z", or "" when given as a rotation
  Mat3 table_from_cluster{Mat3::Identity()}; // nominal rotation (the fit refines it)
  Vec3 offset_m{Vec3::Zero()};               // nominal F0 position from the axis, table frame
};

/// One span of the recording with constant mount, tilt and table rate.
struct PlanSegment {
  int line{0};                     // line of its [[segment]] header
  std::size_t mount{0};            // index into TestPlan::mounts
  double start_s{0.0};             // on the recording's sensor time stamps
  double end_s{0.0};
  double tilt_rad{0.0};            // table axis from the local vertical
  double rate_radps{0.0};          // table rate (0: static)
  std::optional<double> angle_rad; // indexed table angle (static) or angle at the segment centre
  bool is_static() const noexcept { return rate_radps == 0.0; }
};

/// The ADC that turns the sample frames' counts into m/s^2 (docs/protocol.md, "Counts").
struct PlanAdc {
  int bits{16};
  double range_v{10.0};
  double sensitivity_v_per_g{0.0125};  // 16 bit, 10 V, 12.5 mV/g: 12.2 mg step, +-400 g
};

struct TestPlan {
  std::string file{"<plan>"};
  int format_version{1};
  std::uint16_t cluster_id{1};
  std::uint8_t encoder_table_id{1};       // source of the table-encoder frames
  double local_g_mps2{kStandardGravity};
  double noise_mps2{0.49033};             // white noise per channel, 1 sigma (datasheet)
  PlanAdc adc{};
  ClusterGeometry geometry{};             // nominal cluster geometry
  std::vector<PlanMount> mounts;
  std::vector<PlanSegment> segments;
  std::string sha256;                     // of the plan file's bytes (parse_plan)

  /// "plan.toml:12".
  std::string where(int line) const;
  /// "segment 3 (plan.toml:40)".
  std::string describe_segment(std::size_t index) const;
};

/// Parses a plan file; throws CalibrationError (kInput if unreadable, not a regular file or
/// larger than fileio::kMaxTextFileBytes; kPlan if invalid).
TestPlan parse_plan(const std::filesystem::path& file);
/// Parses plan text; `name` is used in messages.
TestPlan parse_plan_text(std::string_view text, const std::string& name);

/// The plan as a file (what `gyroless-cal simulate` writes); parse_plan_text reads it back.
std::string format_plan(const TestPlan& plan);

/// Rotation for "+x", "-x", "+y", "-y", "+z", "-z": the named cluster axis onto table +z.
std::optional<Mat3> axis_mount_rotation(std::string_view axis) noexcept;

/// The plan that makes every parameter observable (docs/calibration.md): a horizontal table
/// axis, three mounts (+x, +y, +z on the axis) with distinct offsets, and per mount four static
/// indexed positions (0, 90, 180, 270 deg) and the rates +-r for each r in rates_radps.
/// Segments last segment_s, separated by gap_s (the table ramps or is re-mounted there).
struct StandardPlanOptions {
  std::uint16_t cluster_id{1};
  double segment_s{2.0};
  double gap_s{0.2};
  std::vector<double> rates_radps{12.0, 25.0};
  double tilt_rad{kPi / 2.0};
  int mounts{3};
};
TestPlan standard_plan(const StandardPlanOptions& options = {});

}  // namespace gyroless::calibration
