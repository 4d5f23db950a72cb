// SAMPLES.csv: one row per cluster sample (docs/file-formats.md).
//
//   t,cluster,f0x,f0y,f0z,f1x,...,v3z[,extra columns...]
//
// t in s, cluster = configured cluster id, then the 21 accelerometer outputs in m/s^2 in the
// cluster frame. The reader streams: it holds one line at a time in a fixed buffer and never
// reads the whole file. Every field is parsed strictly (std::from_chars, the whole field must
// be a number, finite); a bad row is reported as "file:line: reason" and skipped, so that the
// caller can keep going with the good rows.
#pragma once

#include "gyroless/core/csv.hpp"
#include "gyroless/core/split_time.hpp"
#include "gyroless/core/types.hpp"

#include <cstdint>
#include <istream>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace gyroless {

/// The columns every SAMPLES.csv starts with, in this order (further columns are ignored).
inline constexpr std::string_view kSamplesHeader =
    "t,cluster,f0x,f0y,f0z,f1x,f1y,f1z,f2x,f2y,f2z,f3x,f3y,f3z,v1x,v1y,v1z,v2x,v2y,v2z,v3x,v3y,"
    "v3z";
inline constexpr std::size_t kSamplesColumns = 2 + kChannels;  // t, cluster, 21 channels

/// Longest line accepted (bytes, without the newline); longer lines are bad rows.
inline constexpr std::size_t kMaxSamplesLine = 64 * 1024;

struct SampleRow {
  double t{0.0};                 // s
  SplitTime time;                // the same, split exactly from the text (for the drive phase)
  std::uint16_t cluster{0};      // cluster id
  Channels y{Channels::Zero()};  // m/s^2, cluster frame
  std::uint64_t line{0};         // 1-based line in the file
};

class SamplesCsvReader {
 public:
  enum class Status {
    kRow,     // `row` holds a good row
    kBadRow,  // the line was rejected; `error` says why ("file:line: reason"); keep reading
    kFatal,   // bad header or a read error: `error` says why; nothing more can be read
    kEnd,     // end of input
  };

  /// `in` is not owned and must outlive the reader; `name` is used in messages. If
  /// `cluster_ids` is not empty, rows whose cluster is not in it are rejected.
  SamplesCsvReader(std::istream& in, std::string name,
                   std::span<const std::uint16_t> cluster_ids = {});

  /// Reads the next line (the header first). Does not allocate for good rows.
  Status next(SampleRow& row, std::string& error);

  const std::string& name() const noexcept { return name_; }
  std::uint64_t line() const noexcept { return line_; }  // last line read (1-based)
  std::size_t columns() const noexcept { return columns_; }  // header columns (0 before it)
  /// True when the last kFatal was a read error rather than a bad header.
  bool read_failed() const noexcept { return read_failed_; }

 private:
  using LineStatus = csv::LineStatus;
  LineStatus read_line(std::string_view& line);
  bool parse_header(std::string_view line, std::string& error);
  bool parse_row(std::string_view line, SampleRow& row, std::string& error);
  std::string where() const;  // "file:line: "

  std::istream& in_;
  std::string name_;
  std::vector<bool> known_;  // 65536 entries, or empty = accept every id
  std::vector<std::uint16_t> ids_;  // for messages
  std::vector<char> buffer_;
  std::uint64_t line_{0};
  std::size_t columns_{0};
  bool header_done_{false};
  bool dead_{false};
  bool read_failed_{false};
};

}  // namespace gyroless
