#include "gyroless/pipeline/rates_csv.hpp"

#include "gyroless/fileio/guard.hpp"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <system_error>
#include <unistd.h>

namespace gyroless {

namespace {

/// Appends v to [p, end) as printf's "%.9f" (fixed) or "%.9g" would (std::to_chars with a
/// precision is specified to give the same text, and is much faster); non-finite values as
/// nan / inf / -inf (printf's "-nan" would depend on the sign bit). Returns the new end.
char* put_number(char* p, char* end, double v, bool fixed) noexcept {
  const auto put = [&](std::string_view s) {
    const std::size_t n = std::min(s.size(), static_cast<std::size_t>(end - p));
    std::memcpy(p, s.data(), n);
    return p + n;
  };
  if (std::isnan(v)) return put("nan");
  if (std::isinf(v)) return put(v > 0.0 ? "inf" : "-inf");
  const auto r = std::to_chars(p, end, v,
                               fixed ? std::chars_format::fixed : std::chars_format::general, 9);
  return r.ec == std::errc{} ? r.ptr : p;
}

std::string errno_text(int err) { return std::strerror(err); }

}  // namespace

std::size_t format_rates_row(const Estimate& e, std::span<char> out, const double* roll) noexcept {
  if (out.size() < kMaxRatesRow) return 0;
  char* p = out.data();
  char* const end = out.data() + out.size();
  p = put_number(p, end, e.t, true);
  const bool usable = e.usable();
  const double nan = std::nan("");
  const Vec3 ws = e.w_sigma();
  const Vec3 as = e.alpha_sigma();
  const double values[12] = {e.w.x(), e.w.y(), e.w.z(), e.alpha.x(), e.alpha.y(), e.alpha.z(),
                             ws.x(),  ws.y(),  ws.z(),  as.x(),      as.y(),      as.z()};
  for (const double v : values) {
    *p++ = ',';
    p = put_number(p, end, usable ? v : nan, false);
  }
  const int n = std::snprintf(p, static_cast<std::size_t>(end - p), ",%d,%d,%u", e.clusters,
                              static_cast<int>(e.quality), static_cast<unsigned>(e.flags));
  if (n > 0) p += n;
  if (roll != nullptr) {
    for (int k = 0; k < 2; ++k) {
      *p++ = ',';
      p = put_number(p, end, usable ? roll[k] : nan, false);
    }
  }
  *p++ = '\n';
  return static_cast<std::size_t>(p - out.data());
}

std::filesystem::path PartialOutputFile::partial_path(const std::filesystem::path& final_path) {
  std::filesystem::path p = final_path;
  p += ".partial";
  return p;
}

PartialOutputFile::PartialOutputFile(std::filesystem::path final_path, std::string_view header)
    : final_(std::move(final_path)), partial_(partial_path(final_)) {
  std::error_code ec;
  if (std::filesystem::is_directory(final_, ec)) {
    throw OutputError(OutputError::Kind::kCreate,
                      final_.string() + ": cannot create output: is a directory");
  }
  // Never over an input (the replayed file, the configuration, a calibration file) or a
  // special file, before anything is written (fileio/guard.hpp).
  for (const std::filesystem::path& p : {final_, partial_}) {
    if (std::string why = fileio::output_problem(p); !why.empty()) {
      throw OutputError(OutputError::Kind::kCreate, why);
    }
  }
  file_ = std::fopen(partial_.c_str(), "wb");
  if (file_ == nullptr) {
    throw OutputError(OutputError::Kind::kCreate,
                      partial_.string() + ": cannot create output: " + errno_text(errno));
  }
  // A large buffer: the replay writes one short row per instant.
  std::setvbuf(file_, nullptr, _IOFBF, std::size_t{1} << 20);
  if (!header.empty() && std::fwrite(header.data(), 1, header.size(), file_) != header.size()) {
    const int err = errno;
    std::fclose(file_);
    file_ = nullptr;
    throw OutputError(OutputError::Kind::kCreate,
                      partial_.string() + ": cannot write output: " + errno_text(err));
  }
  // An older result under the final name would look like the result of this run if it fails.
  if (std::filesystem::is_regular_file(final_, ec) || std::filesystem::is_symlink(final_, ec)) {
    std::filesystem::remove(final_, ec);
  }
}

PartialOutputFile::~PartialOutputFile() {
  if (file_ != nullptr) std::fclose(file_);
}

bool RatesCsvWriter::write(const Estimate& e, const double* roll) noexcept {
  if (failed() || stream() == nullptr) return false;
  char row[kMaxRatesRow];
  const double none[2] = {std::nan(""), std::nan("")};
  const std::size_t n = format_rates_row(e, row, roll_columns_ ? (roll ? roll : none) : nullptr);
  if (std::fwrite(row, 1, n, stream()) != n) {
    fail(errno);
    return false;
  }
  ++rows_;
  return true;
}

void PartialOutputFile::close() {
  if (file_ == nullptr) return;
  if (!failed_ && std::fflush(file_) != 0) {
    failed_ = true;
    errno_ = errno;
  }
  if (!failed_ && ::fsync(::fileno(file_)) != 0 && errno != EINVAL && errno != EROFS) {
    failed_ = true;  // (EINVAL/EROFS: a pipe or special file that cannot be synced)
    errno_ = errno;
  }
  if (std::fclose(file_) != 0 && !failed_) {
    failed_ = true;
    errno_ = errno;
  }
  file_ = nullptr;
  if (failed_) {
    throw OutputError(OutputError::Kind::kWrite,
                      partial_.string() + ": cannot write output: " + errno_text(errno_));
  }
}

void PartialOutputFile::close_partial() { close(); }

void PartialOutputFile::commit() {
  close();
  if (std::string why = fileio::output_problem(final_); !why.empty()) {
    throw OutputError(OutputError::Kind::kWrite, why + " (the result stays in " + partial_.string() + ")");
  }
  std::error_code ec;
  std::filesystem::rename(partial_, final_, ec);
  if (ec) {
    throw OutputError(OutputError::Kind::kWrite, "cannot rename " + partial_.string() + " to " +
                                                     final_.string() + ": " + ec.message());
  }
}

}  // namespace gyroless
