#include "gyroless/fileio/read.hpp"

#include "gyroless/fileio/guard.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace gyroless::fileio {
namespace {

std::string kind_of(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  return "not a regular file";
}

std::string octal(mode_t mode) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "%04o", static_cast<unsigned>(mode & 07777));
  return buf;
}

/// Closes the descriptor on every path out.
struct Fd {
  int fd;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

}  // namespace

FileContents read_regular_file(const std::filesystem::path& path, std::string_view what,
                               std::size_t max_bytes) {
  const std::string name = path.string();
  const std::string role(what);
  const Fd f{::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC)};
  if (f.fd < 0) {
    throw FileError(FileError::Kind::kCannotOpen,
                    name + ": cannot open " + role + ": " + std::strerror(errno));
  }
  FileContents out;
  if (::fstat(f.fd, &out.info) != 0) {
    throw FileError(FileError::Kind::kCannotOpen,
                    name + ": cannot open " + role + ": fstat: " + std::strerror(errno));
  }
  if (!S_ISREG(out.info.st_mode)) {
    throw FileError(FileError::Kind::kNotRegular,
                    name + ": cannot use as " + role + ": it is " + kind_of(out.info.st_mode) +
                        ", not a regular file");
  }
  const auto too_large = [&] {
    return FileError(FileError::Kind::kTooLarge,
                     name + ": cannot use as " + role + ": larger than the limit of " +
                         std::to_string(max_bytes) + " bytes");
  };
  if (static_cast<std::uintmax_t>(out.info.st_size) > max_bytes) throw too_large();
  out.text.resize(static_cast<std::size_t>(out.info.st_size) + 1);
  std::size_t got = 0;
  for (;;) {
    if (got == out.text.size()) {
      if (got > max_bytes) throw too_large();
      out.text.resize(std::min(max_bytes + 1, 2 * got + 4096));
    }
    const ssize_t n = ::read(f.fd, out.text.data() + got, out.text.size() - got);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw FileError(FileError::Kind::kRead,
                      name + ": cannot read " + role + ": " + std::strerror(errno));
    }
    if (n == 0) break;
    got += static_cast<std::size_t>(n);
  }
  if (got > max_bytes) throw too_large();
  out.text.resize(got);
  register_input(path, out.info);
  return out;
}

std::string permission_warning(const struct stat& info) {
  std::string why;
  const bool group = (info.st_mode & S_IWGRP) != 0;
  const bool others = (info.st_mode & S_IWOTH) != 0;
  if (group || others) {
    why = std::string("writable by ") + (group && others ? "its group and others" : group ? "its group" : "others") +
          " (mode " + octal(info.st_mode) + ")";
  }
  if (info.st_uid != 0 && info.st_uid != ::geteuid()) {
    if (!why.empty()) why += ", and ";
    why += "owned by uid " + std::to_string(info.st_uid) + ", neither root nor this process's user";
  }
  return why;
}

}  // namespace gyroless::fileio
