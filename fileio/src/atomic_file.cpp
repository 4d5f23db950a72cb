#include "gyroless/fileio/atomic_file.hpp"

#include "gyroless/fileio/guard.hpp"

#include <unistd.h>

#include <cerrno>
#include <system_error>

namespace gyroless::fileio {
namespace {

std::string errno_text(int err) { return std::error_code(err, std::generic_category()).message(); }

}  // namespace

void check_output(const std::filesystem::path& path) {
  if (std::string why = output_problem(path); !why.empty()) {
    throw WriteError(WriteError::Kind::kRefused, why);
  }
}

AtomicFile::AtomicFile(std::filesystem::path path) : path_(std::move(path)) {
  temp_ = path_;
  temp_ += ".tmp." + std::to_string(::getpid());
  check_output(path_);
  check_output(temp_);
  file_ = std::fopen(temp_.c_str(), "wb");
  if (!file_) {
    throw WriteError(WriteError::Kind::kCreate,
                     "cannot create " + temp_.string() + ": " + errno_text(errno));
  }
  static constexpr std::size_t kBuffer = 1 << 20;
  std::setvbuf(file_, nullptr, _IOFBF, kBuffer);
}

AtomicFile::~AtomicFile() {
  if (file_) {
    std::fclose(file_);
    std::error_code ec;
    std::filesystem::remove(temp_, ec);
  }
}

void AtomicFile::write(std::string_view text) {
  if (!file_) throw WriteError(WriteError::Kind::kWrite, "write after commit: " + path_.string());
  if (std::fwrite(text.data(), 1, text.size(), file_) != text.size()) {
    throw WriteError(WriteError::Kind::kWrite,
                     "cannot write " + temp_.string() + ": " + errno_text(errno));
  }
}

void AtomicFile::commit() {
  if (!file_) return;
  const bool ok = std::fflush(file_) == 0 && ::fsync(::fileno(file_)) == 0;
  const int err = errno;
  const bool closed = std::fclose(file_) == 0;
  file_ = nullptr;
  std::error_code ec;
  if (!ok || !closed) {
    std::filesystem::remove(temp_, ec);
    throw WriteError(WriteError::Kind::kWrite, "cannot write " + temp_.string() + ": " + errno_text(err));
  }
  // The output may have been replaced by something else since the check (a FIFO made in the
  // meantime): check again right before the rename.
  if (std::string why = output_problem(path_); !why.empty()) {
    std::filesystem::remove(temp_, ec);
    throw WriteError(WriteError::Kind::kRefused, why);
  }
  std::filesystem::rename(temp_, path_, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(temp_, ignored);
    throw WriteError(WriteError::Kind::kWrite,
                     "cannot rename " + temp_.string() + " to " + path_.string() + ": " + ec.message());
  }
}

}  // namespace gyroless::fileio
