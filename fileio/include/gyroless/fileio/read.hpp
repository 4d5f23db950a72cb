// Reading a small file whole (a configuration, a calibration file, a test plan) without ever
// blocking or running out of memory on what the path turns out to be: the file is opened
// non-blocking, must be a regular file, and may be at most a stated size. A FIFO, a device,
// a directory or a file beyond the limit is refused with a message that names it.
#pragma once

#include <sys/stat.h>

#include <cstddef>
#include <filesystem>
#include <stdexcept>
#include <string>

namespace gyroless::fileio {

/// Largest configuration, calibration or plan file any gyroless tool reads (1 MiB; ours are a
/// few kB). docs/configuration.md states it.
inline constexpr std::size_t kMaxTextFileBytes = std::size_t{1} << 20;

class FileError : public std::runtime_error {
 public:
  enum class Kind {
    kCannotOpen,  // missing, no permission, ...
    kNotRegular,  // a FIFO, device, socket or directory
    kTooLarge,    // larger than the limit
    kRead,        // read() failed part-way
  };
  FileError(Kind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  Kind kind() const noexcept { return kind_; }

 private:
  Kind kind_;
};

struct FileContents {
  std::string text;
  struct stat info {};  // of the opened file
};

/// Reads `path` whole. Opens it with O_NONBLOCK (a FIFO never blocks the caller), refuses
/// anything but a regular file and anything larger than `max_bytes` (checked on the size and
/// on what is actually read, should the file grow), and registers it as an input of this
/// process (guard.hpp), so that no output of the process may replace it. `what` names the
/// file's role in messages ("configuration file"). Throws FileError; the message starts with
/// the path.
FileContents read_regular_file(const std::filesystem::path& path, std::string_view what,
                               std::size_t max_bytes = kMaxTextFileBytes);

/// sshd's StrictModes, as a warning: "" when only the owner (root or this process's user) can
/// write the file, else what is wrong ("writable by its group and others (mode 0666)", "owned
/// by uid 1000, neither root nor this process's user"). A configuration or calibration file
/// that others can write lets them steer the daemon.
std::string permission_warning(const struct stat& info);

}  // namespace gyroless::fileio
