// Writing an output atomically: the data go to a temporary file beside it, which commit()
// flushes, syncs and renames over the output. Destroyed without commit(), the temporary is
// removed, so a failed run never leaves a truncated output under the real name. Before
// anything is written, the output and the temporary are checked against guard.hpp's rule (no
// input, no special file).
#pragma once

#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

namespace gyroless::fileio {

/// An output that cannot be written: refused by the guard, or an I/O failure.
class WriteError : public std::runtime_error {
 public:
  enum class Kind {
    kRefused,  // the output is an input of this process, or a special file (nothing written)
    kCreate,   // the temporary cannot be created
    kWrite,    // writing, syncing or renaming failed
  };
  WriteError(Kind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  Kind kind() const noexcept { return kind_; }

 private:
  Kind kind_;
};

/// Throws WriteError(kRefused) when guard.hpp's output_problem() has an objection to `path`.
void check_output(const std::filesystem::path& path);

class AtomicFile {
 public:
  /// Checks `path` and its temporary (check_output), then creates the temporary. Throws
  /// WriteError.
  explicit AtomicFile(std::filesystem::path path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  void write(std::string_view text);
  /// Flushes, syncs, closes and renames the temporary over the output. Throws WriteError.
  void commit();
  const std::filesystem::path& path() const noexcept { return path_; }
  const std::filesystem::path& temp_path() const noexcept { return temp_; }

 private:
  std::filesystem::path path_;
  std::filesystem::path temp_;
  std::FILE* file_{nullptr};
};

}  // namespace gyroless::fileio
