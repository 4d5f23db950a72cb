#include "gyroless/estimator/estimate.hpp"
#include "gyroless/estimator/estimator.hpp"
#include "gyroless/estimator/fusion.hpp"

#include <array>
#include <utility>

namespace gyroless {

std::string describe_flags(std::uint32_t flags) {
  static constexpr std::array<std::pair<std::uint32_t, const char*>, 13> names{{
      {kFlagSignAmbiguous, "sign-ambiguous"},
      {kFlagSignFromHint, "sign-from-hint"},
      {kFlagOffPhaseLock, "off-phase-lock"},
      {kFlagIllConditioned, "ill-conditioned"},
      {kFlagNotConverged, "not-converged"},
      {kFlagWarmingUp, "warming-up"},
      {kFlagInvalidInput, "invalid-input"},
      {kFlagNoRate, "no-rate"},
      {kFlagDegraded, "degraded"},
      {kFlagOutlierRejected, "outlier-rejected"},
      {kFlagPoorFit, "poor-fit"},
      {kFlagSensorIsolated, "sensor-isolated"},
      {kFlagFilterReset, "filter-reset"},
  }};
  std::string out;
  for (const auto& [bit, name] : names) {
    if ((flags & bit) == 0) continue;
    if (!out.empty()) out += '|';
    out += name;
  }
  return out.empty() ? "none" : out;
}

const char* to_string(Quality q) noexcept {
  switch (q) {
    case Quality::kGood: return "good";
    case Quality::kDegraded: return "degraded";
    case Quality::kInvalid: return "invalid";
  }
  return "?";
}

std::optional<Method> parse_method(std::string_view name) noexcept {
  for (std::size_t i = 0; i < kAllMethods.size(); ++i)
    if (name == kMethodNames[i]) return kAllMethods[i];
  return std::nullopt;
}
const char* to_string(Method m) noexcept {
  for (std::size_t i = 0; i < kAllMethods.size(); ++i)
    if (kAllMethods[i] == m) return kMethodNames[i].data();  // literals: NUL-terminated
  return "?";
}
std::optional<FusionMethod> parse_fusion(std::string_view name) noexcept {
  for (std::size_t i = 0; i < kAllFusions.size(); ++i)
    if (name == kFusionNames[i]) return kAllFusions[i];
  return std::nullopt;
}
const char* to_string(FusionMethod m) noexcept {
  for (std::size_t i = 0; i < kAllFusions.size(); ++i)
    if (kAllFusions[i] == m) return kFusionNames[i].data();
  return "?";
}

}  // namespace gyroless
