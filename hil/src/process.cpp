#include "gyroless/hil/process.hpp"

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <thread>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

extern char** environ;

namespace gyroless::hil {
namespace {

int decode_status(int st) {
  if (WIFEXITED(st)) return WEXITSTATUS(st);
  if (WIFSIGNALED(st)) return 128 + WTERMSIG(st);
  return 128;
}

}  // namespace

Child::~Child() {
  if (pid_ > 0 && status_ < 0) {
    ::kill(pid_, SIGKILL);
    int st = 0;
    ::waitpid(pid_, &st, 0);
  }
}

Child::Child(Child&& o) noexcept : pid_(o.pid_), status_(o.status_) {
  o.pid_ = -1;
  o.status_ = -1;
}

Child& Child::operator=(Child&& o) noexcept {
  if (this != &o) {
    this->~Child();
    pid_ = o.pid_;
    status_ = o.status_;
    o.pid_ = -1;
    o.status_ = -1;
  }
  return *this;
}

Child Child::spawn(const std::vector<std::string>& argv, const SpawnIo& io) {
  if (argv.empty()) throw std::runtime_error("spawn: empty command");
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  if (!io.stdin_path.empty())
    posix_spawn_file_actions_addopen(&fa, 0, io.stdin_path.c_str(), O_RDONLY, 0);
  if (!io.stdout_path.empty())
    posix_spawn_file_actions_addopen(&fa, 1, io.stdout_path.c_str(),
                                     O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (io.stderr_path == "=stdout") {
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
  } else if (!io.stderr_path.empty()) {
    posix_spawn_file_actions_addopen(&fa, 2, io.stderr_path.c_str(),
                                     O_WRONLY | O_CREAT | O_TRUNC, 0644);
  }
  std::vector<char*> args;
  args.reserve(argv.size() + 1);
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawnp(&pid, args[0], &fa, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0)
    throw std::runtime_error("cannot start " + argv[0] + ": " + std::strerror(rc));
  Child c;
  c.pid_ = pid;
  return c;
}

bool Child::running() {
  if (pid_ <= 0 || status_ >= 0) return false;
  int st = 0;
  const pid_t r = ::waitpid(pid_, &st, WNOHANG);
  if (r == pid_) {
    status_ = decode_status(st);
    return false;
  }
  return r == 0;
}

void Child::signal(int sig) noexcept {
  if (pid_ > 0 && status_ < 0) ::kill(pid_, sig);
}

int Child::wait(double timeout_s) {
  if (pid_ <= 0) return -1;
  if (status_ >= 0) return status_;
  if (timeout_s < 0.0) {
    int st = 0;
    while (::waitpid(pid_, &st, 0) < 0 && errno == EINTR) {
    }
    status_ = decode_status(st);
    return status_;
  }
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (running()) {
    if (std::chrono::steady_clock::now() >= end) return -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return status_;
}

int run_process(const std::vector<std::string>& argv, const SpawnIo& io) {
  Child c = Child::spawn(argv, io);
  return c.wait();
}

std::string self_exe_path() {
  std::error_code ec;
  const auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : p.string();
}

std::string find_tool(const std::string& rel, const std::string& fallback) {
  const std::string self = self_exe_path();
  if (!self.empty()) {
    const std::filesystem::path p = std::filesystem::path(self).parent_path().parent_path() / rel;
    std::error_code ec;
    if (std::filesystem::is_regular_file(p, ec)) return p.string();
  }
  return fallback;
}

}  // namespace gyroless::hil
