// RATES.csv: one row per fused estimate, body frame (docs/file-formats.md).
//
//   t,p,q,r,pdot,qdot,rdot,sigma_p,sigma_q,sigma_r,sigma_pdot,sigma_qdot,sigma_rdot,clusters,
//   quality,flags
//
// rad/s and rad/s^2. Numbers are formatted deterministically (t "%.9f", the rest "%.9g") so that
// golden files diff cleanly. Rows whose estimate is unusable (quality 2 = invalid) are still
// written, so that the time base is complete, but their 12 numeric values are "nan": they are
// not an estimate and must not be mistaken for one.
//
// The writer writes to "<final>.partial" and renames it to the final name only on commit(),
// i.e. when the whole input was processed without error.
#pragma once

#include "gyroless/estimator/estimate.hpp"

#include <cstdio>
#include <filesystem>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>

namespace gyroless {

inline constexpr std::string_view kRatesHeader =
    "t,p,q,r,pdot,qdot,rdot,sigma_p,sigma_q,sigma_r,sigma_pdot,sigma_qdot,sigma_rdot,clusters,"
    "quality,flags";

/// Longest row format_rates_row can produce, with the newline.
inline constexpr std::size_t kMaxRatesRow = 1024;  // t "%.9f" alone may take ~320 bytes

/// The two columns the motion-model filter adds ([filter] mode forward / smoother): the roll
/// angle and its 1 sigma, rad.
inline constexpr std::string_view kRatesRollColumns = ",roll,sigma_roll";

/// Formats one RATES.csv row, newline included, into `out` (>= kMaxRatesRow bytes). Returns
/// its length. Never allocates. With `roll` (rad, 1 sigma rad), the two filter columns follow
/// the flags (nan on an invalid row).
std::size_t format_rates_row(const Estimate& e, std::span<char> out,
                             const double* roll = nullptr) noexcept;

/// The output could not be created, written or renamed.
class OutputError : public std::runtime_error {
 public:
  enum class Kind { kCreate, kWrite };
  OutputError(Kind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
  Kind kind() const noexcept { return kind_; }

 private:
  Kind kind_;
};

/// An output file that is written as "<final>.partial" and renamed to its final name only by
/// commit(): the common part of every replay output (RATES.csv, candump logs).
class PartialOutputFile {
 public:
  /// "<final>.partial"
  static std::filesystem::path partial_path(const std::filesystem::path& final_path);

  /// Creates (truncates) "<final>.partial", writes `header` (may be empty), and removes a stale
  /// file under the final name, so that a failed run never leaves an old result that looks
  /// current. Throws OutputError(kCreate).
  PartialOutputFile(std::filesystem::path final_path, std::string_view header);
  ~PartialOutputFile();  // closes the file; without commit() it stays "<final>.partial"
  PartialOutputFile(const PartialOutputFile&) = delete;
  PartialOutputFile& operator=(const PartialOutputFile&) = delete;

  /// Flushes, syncs and closes the file and keeps it as "<final>.partial". Throws
  /// OutputError(kWrite) if any write failed.
  void close_partial();
  /// Flushes, syncs, closes and renames "<final>.partial" to the final name. Throws
  /// OutputError(kWrite) if any write failed or the rename failed.
  void commit();

  bool failed() const noexcept { return failed_; }
  const std::filesystem::path& final_path() const noexcept { return final_; }
  const std::filesystem::path& partial() const noexcept { return partial_; }

 protected:
  std::FILE* stream() const noexcept { return file_; }
  /// Records a failed write (errno `err`); every later write is refused.
  void fail(int err) noexcept {
    failed_ = true;
    errno_ = err;
  }

 private:
  void close();

  std::filesystem::path final_;
  std::filesystem::path partial_;
  std::FILE* file_{nullptr};
  bool failed_{false};
  int errno_{0};
};

class RatesCsvWriter : public PartialOutputFile {
 public:
  /// Creates "<final>.partial" with the RATES.csv header (see PartialOutputFile).
  /// With `roll_columns`, the header and every row carry the filter's roll, sigma_roll.
  explicit RatesCsvWriter(std::filesystem::path final_path, bool roll_columns = false)
      : PartialOutputFile(std::move(final_path),
                          std::string(kRatesHeader) +
                              (roll_columns ? std::string(kRatesRollColumns) : std::string()) + "\n"),
        roll_columns_(roll_columns) {}

  /// Appends one row. Returns false once a write has failed (see error()); never throws.
  /// `roll` = {angle, sigma} (rad) is written when the writer has the roll columns.
  bool write(const Estimate& e, const double* roll = nullptr) noexcept;
  std::uint64_t rows() const noexcept { return rows_; }
  bool roll_columns() const noexcept { return roll_columns_; }

 private:
  std::uint64_t rows_{0};
  bool roll_columns_{false};
};

}  // namespace gyroless
