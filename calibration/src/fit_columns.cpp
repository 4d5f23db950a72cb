// The calibration fit's variable parameter blocks in their fixed order, and the name of every
// tangent coordinate with the advice an unobservable one gets (docs/calibration.md,
// "Observability").
#include "fit_pass.hpp"

#include <spdlog/fmt/fmt.h>

namespace gyroless::calibration::fit {

namespace {
const char* const kSensorNames[kSensors] = {"F0", "F1", "F2", "F3", "V1", "V2", "V3"};
const char kAxis[3] = {'x', 'y', 'z'};
}  // namespace

Columns columns_of(const TestPlan& plan, Params& p, const Layout& layout) {
  const std::size_t nm = plan.mounts.size();
  const std::size_t ns = plan.segments.size();
  Columns out;
  std::vector<double*>& var = out.blocks;
  std::vector<Column>& cols = out.names;
  for (int i = 0; i < kSensors; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    var.push_back(p.s[ui].data());
    const std::string nm_i = kSensorNames[i];
    auto col_advice = [&](int c) {
      return fmt::format("add a mount that puts the cluster {} axis across the table axis, "
                         "with the axis horizontal or tilted", kAxis[c]);
    };
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        cols.push_back({fmt::format("{} sensitivity S[{}{}]", nm_i, kAxis[r], kAxis[c]),
                        col_advice(c)});
    var.push_back(p.b[ui].data());
    for (int a = 0; a < 3; ++a)
      cols.push_back({fmt::format("{} bias {}", nm_i, kAxis[a]),
                      "add static positions at more table angles (gravity both ways on "
                      "every axis)"});
  }
  for (int j = 0; j < 3; ++j) {
    var.push_back(&p.k[static_cast<std::size_t>(j)]);
    cols.push_back({fmt::format("V{} vibration amplitude x frequency", j + 1),
                    fmt::format("add rotating segments (both directions) on a mount whose table "
                                "axis is not the cluster {} axis", kAxis[j])});
  }
  var.push_back(p.spacing.data());
  for (int j = 0; j < 3; ++j)
    cols.push_back({fmt::format("spacing D_{} (F0 to F{}, V{} at its middle)", kAxis[j], j + 1,
                                j + 1),
                    fmt::format("add rotating segments on a mount whose table axis is across the "
                                "cluster {} axis", kAxis[j])});
  for (std::size_t g = 0; g < layout.group_tilt.size(); ++g) {
    if (!layout.fit_tilt[g]) continue;
    var.push_back(&p.tilt[g]);
    cols.push_back({fmt::format("table axis tilt (planned {:.6g} deg)", layout.group_tilt[g] * 180.0 / kPi),
                    "add static positions with the axis tilted, at several table angles"});
  }
  for (std::size_t m = 0; m < nm; ++m) {
    var.push_back(p.q[m].data());
    for (int a = 0; a < 3; ++a)
      cols.push_back({fmt::format("mount \"{}\" rotation about {}", plan.mounts[m].name, kAxis[a]),
                      "tilt the table axis away from the vertical on this mount (gravity fixes "
                      "the mount)"});
    var.push_back(p.o[m].data());
    for (int a = 0; a < 2; ++a)
      cols.push_back({fmt::format("mount \"{}\" offset {}", plan.mounts[m].name, kAxis[a]),
                      "add rotating segments (rate != 0) on this mount"});
  }
  for (std::size_t s = 0; s < ns; ++s) {
    if (layout.held[s]) continue;
    var.push_back(&p.theta[s]);
    cols.push_back({fmt::format("table angle of {}", plan.describe_segment(s)),
                    "tilt the table axis (gravity along the axis leaves the table angle "
                    "unobservable)"});
  }
  for (std::size_t s = 0; s < ns; ++s) {
    if (!layout.fit_rate[s]) continue;
    var.push_back(&p.rate[s]);
    cols.push_back({fmt::format("table rate of {}", plan.describe_segment(s)),
                    "make the segment longer, or record the table encoder"});
  }
  return out;
}

}  // namespace gyroless::calibration::fit
