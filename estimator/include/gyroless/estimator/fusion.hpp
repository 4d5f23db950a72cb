// Fusion of cluster estimates into one body-frame estimate (equations.md s. 12).
#pragma once

#include "gyroless/core/mount.hpp"
#include "gyroless/estimator/estimate.hpp"

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

namespace gyroless {

enum class FusionMethod {
  kMean,         // the paper's plain mean of the cluster estimates
  kInformation,  // information-weighted, with leave-one-out outlier rejection
};
inline constexpr std::array<FusionMethod, 2> kAllFusions = {FusionMethod::kMean,
                                                            FusionMethod::kInformation};
inline constexpr std::array<std::string_view, 2> kFusionNames = {"mean", "information"};
std::optional<FusionMethod> parse_fusion(std::string_view name) noexcept;  // "mean", "information"
const char* to_string(FusionMethod m) noexcept;

/// Rotate a cluster-frame estimate into the body frame: w and alpha are free vectors, so only
/// the orientation matters (not the mount position).
Estimate to_body(const Estimate& cluster_estimate, const Mount& mount) noexcept;

struct FusionOptions {
  FusionMethod method{FusionMethod::kInformation};
  /// A cluster whose estimate differs from the fusion of the others by more than this
  /// Mahalanobis distance squared (6 dof) is rejected. 35.9 ~ p = 3e-6.
  double outlier_chi2{35.9};
  int min_clusters_for_rejection{3};
};

/// Fuses up to `capacity` estimates; all storage is reserved at construction, fuse() neither
/// allocates nor throws. Over a stream it carries the fused estimate's static part between
/// samples whose inputs computed theirs exactly (Estimate::static_exact), as the GLS stream
/// carries each cluster's: fused as the estimates are, it costs more than the fusion itself.
class Fuser {
 public:
  Fuser(std::size_t capacity, FusionOptions options);

  /// estimates: body frame. rejected (same size, may be empty): set to true for the clusters
  /// excluded as outliers or unusable. `expected` is the number of configured clusters; fewer
  /// usable ones flag the result kFlagDegraded.
  Estimate fuse(std::span<const Estimate> estimates, std::span<bool> rejected,
                int expected) noexcept;

  const FusionOptions& options() const noexcept { return options_; }

 private:
  FusionOptions options_;
  std::vector<Mat6> info_;
  std::vector<Vec6> x_;
  std::vector<double> d2_;
  std::vector<int> index_;
  static constexpr int kMaxRejectionPasses = 4;
  /// out.cov_static from the inputs used (index_), out.cov already fused.
  void fuse_static(std::span<const Estimate> estimates, int m, int used, Estimate& out) noexcept;
  static constexpr int kWhiteRefresh = 16;  // as EstimatorOptions::static_refresh_samples
  static constexpr double kWhiteTolerance = 0.02;  // relative change of a variance of cov
  /// The fused white part (cov - cov_static) of recent exact fusions of the static parts, with
  /// the variances of cov it was computed at (the vibration phases alternate between
  /// covariances of different shapes: one slot each) and which inputs it was of (bit k:
  /// estimates[k]; all bits when k >= 64).
  struct WhiteSlot {
    bool valid{false};
    int uses{0};
    std::uint64_t inputs{0};
    Vec6 variances{Vec6::Zero()};
    Mat6 white{Mat6::Zero()};
  };
  std::array<WhiteSlot, 4> white_{};
  std::size_t white_next_{0};
};

}  // namespace gyroless
