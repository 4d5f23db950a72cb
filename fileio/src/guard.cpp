#include "gyroless/fileio/guard.hpp"

#include <mutex>
#include <vector>

namespace gyroless::fileio {
namespace {

struct Input {
  dev_t dev;
  ino_t ino;
  std::string path;
};

std::mutex& registry_mutex() {
  static std::mutex m;
  return m;
}
std::vector<Input>& registry() {
  static std::vector<Input> r;
  return r;
}

const char* kind_of(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  return "not a regular file";
}

}  // namespace

void register_input(const std::filesystem::path& path, const struct stat& info) {
  const std::lock_guard<std::mutex> lock(registry_mutex());
  for (const Input& i : registry())
    if (i.dev == info.st_dev && i.ino == info.st_ino) return;
  registry().push_back({info.st_dev, info.st_ino, path.string()});
}

void register_input(const std::filesystem::path& path) {
  struct stat info {};
  if (::stat(path.c_str(), &info) == 0) register_input(path, info);
}

std::string output_problem(const std::filesystem::path& path) {
  struct stat info {};
  if (::stat(path.c_str(), &info) != 0) return {};  // absent (or unreachable: creating it says why)
  const std::string name = path.string();
  if (!S_ISREG(info.st_mode)) {
    return name + ": refusing to write the output: it exists and is " + kind_of(info.st_mode) +
           ", not a regular file";
  }
  const std::lock_guard<std::mutex> lock(registry_mutex());
  for (const Input& i : registry()) {
    if (i.dev == info.st_dev && i.ino == info.st_ino) {
      return name + ": refusing to write the output: it is the input " + i.path +
             (i.path == name ? "" : " (the same file)");
    }
  }
  return {};
}

void forget_inputs_for_tests() {
  const std::lock_guard<std::mutex> lock(registry_mutex());
  registry().clear();
}

}  // namespace gyroless::fileio
