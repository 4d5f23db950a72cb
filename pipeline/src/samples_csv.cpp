#include "gyroless/pipeline/samples_csv.hpp"

#include "gyroless/core/csv.hpp"

#include <charconv>
#include <system_error>

namespace gyroless {

namespace {

using csv::count_fields;
using csv::kBom;
using csv::next_field;
using csv::NumberError;
using csv::parse_double;
using csv::quoted;

/// Column names of SAMPLES.csv: t, cluster, f0x ... v3z.
std::string_view column_name(std::size_t i) noexcept {
  if (i == 0) return "t";
  if (i == 1) return "cluster";
  if (i < kSamplesColumns) return kChannelNames[i - 2];
  return "extra";
}

std::string number_error(std::string_view column, std::string_view field, NumberError e) {
  return "column " + std::string(column) + ": " + csv::number_error(field, e);
}

}  // namespace

SamplesCsvReader::SamplesCsvReader(std::istream& in, std::string name,
                                   std::span<const std::uint16_t> cluster_ids)
    : in_(in), name_(std::move(name)), ids_(cluster_ids.begin(), cluster_ids.end()),
      buffer_(kMaxSamplesLine + 2) {  // + '\r' + the terminating NUL getline stores
  if (!ids_.empty()) {
    known_.assign(std::size_t{1} << 16, false);
    for (const auto id : ids_) known_[id] = true;
  }
}

std::string SamplesCsvReader::where() const {
  return name_ + ":" + std::to_string(line_) + ": ";
}

SamplesCsvReader::LineStatus SamplesCsvReader::read_line(std::string_view& line) {
  return csv::read_line(in_, buffer_, line_, line);
}

bool SamplesCsvReader::parse_header(std::string_view line, std::string& error) {
  if (line.starts_with(kBom)) {
    error = where() +
            "bad header: the file starts with a UTF-8 byte-order mark; write it without one";
    return false;
  }
  const std::size_t n = count_fields(line);
  std::string_view rest = line;
  for (std::size_t i = 0; i < n; ++i) {
    const std::string_view f = next_field(rest);
    if (i >= kSamplesColumns) continue;  // extra columns: any name
    if (f != column_name(i)) {
      error = where() + "bad header: column " + std::to_string(i + 1) + " is " + quoted(f) +
              ", expected \"" + std::string(column_name(i)) + "\" (the header must start with " +
              std::string(kSamplesHeader) + ")";
      return false;
    }
  }
  if (n < kSamplesColumns) {
    error = where() + "bad header: expected at least " + std::to_string(kSamplesColumns) +
            " columns (" + std::string(kSamplesHeader) + "), got " + std::to_string(n);
    return false;
  }
  columns_ = n;
  return true;
}

bool SamplesCsvReader::parse_row(std::string_view line, SampleRow& row, std::string& error) {
  if (line.empty()) {
    error = where() + "empty line (expected " + std::to_string(columns_) + " columns)";
    return false;
  }
  const std::size_t n = count_fields(line);
  if (n != columns_) {
    error = where() + "wrong column count: expected " + std::to_string(columns_) +
            " (as in the header), got " + std::to_string(n);
    return false;
  }
  std::string_view rest = line;
  // t
  {
    const std::string_view f = next_field(rest);
    const NumberError e = parse_double(f, row.t);
    if (e != NumberError::kNone) {
      error = where() + number_error("t", f, e);
      return false;
    }
    const std::optional<SplitTime> split = SplitTime::from_decimal(f);
    row.time = split ? *split : SplitTime::from_seconds(row.t);
  }
  // cluster
  {
    const std::string_view f = next_field(rest);
    std::uint32_t id = 0;
    const auto [ptr, ec] = std::from_chars(f.data(), f.data() + f.size(), id);
    if (f.empty() || ec != std::errc{} || ptr != f.data() + f.size() || id > 65535u) {
      error = where() + "column cluster: malformed cluster id " + quoted(f) +
              " (expected an integer 0..65535)";
      return false;
    }
    row.cluster = static_cast<std::uint16_t>(id);
    if (!known_.empty() && !known_[row.cluster]) {
      std::string list;
      for (std::size_t i = 0; i < ids_.size(); ++i) {
        if (i == 8) {
          list += ", ...";
          break;
        }
        list += (i ? ", " : "") + std::to_string(ids_[i]);
      }
      error = where() + "column cluster: unknown cluster id " + std::to_string(id) +
              " (configured: " + list + ")";
      return false;
    }
  }
  // the 21 channels
  for (int c = 0; c < kChannels; ++c) {
    const std::string_view f = next_field(rest);
    double v = 0.0;
    const NumberError e = parse_double(f, v);
    if (e != NumberError::kNone) {
      error = where() + number_error(kChannelNames[static_cast<std::size_t>(c)], f, e);
      return false;
    }
    row.y[c] = v;
  }
  row.line = line_;
  return true;
}

SamplesCsvReader::Status SamplesCsvReader::next(SampleRow& row, std::string& error) {
  for (;;) {
    if (dead_) return Status::kEnd;
    std::string_view line;
    const LineStatus ls = read_line(line);
    if (ls == LineStatus::kError) {
      dead_ = true;
      read_failed_ = true;
      error = name_ + ": read error after line " + std::to_string(line_);
      return Status::kFatal;
    }
    if (!header_done_) {
      dead_ = true;  // unless the header is good
      if (ls == LineStatus::kEnd) {
        line_ = 1;
        error = where() + "empty file: missing the header " + std::string(kSamplesHeader);
        return Status::kFatal;
      }
      if (ls == LineStatus::kTooLong) {
        error = where() + "bad header: longer than " + std::to_string(kMaxSamplesLine) + " bytes";
        return Status::kFatal;
      }
      if (!parse_header(line, error)) return Status::kFatal;
      dead_ = false;
      header_done_ = true;
      continue;
    }
    if (ls == LineStatus::kEnd) {
      dead_ = true;
      return Status::kEnd;
    }
    if (ls == LineStatus::kTooLong) {
      error = where() + "line longer than " + std::to_string(kMaxSamplesLine) + " bytes";
      return Status::kBadRow;
    }
    return parse_row(line, row, error) ? Status::kRow : Status::kBadRow;
  }
}

}  // namespace gyroless
