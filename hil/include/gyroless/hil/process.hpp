// Child processes for gyroless-hil (gyrolessd, candump, gnuplot, with-vcan): spawn with
// optional stdout/stderr files, signal, wait with a bound. Not for hot paths.
#pragma once

#include <string>
#include <sys/types.h>
#include <vector>

namespace gyroless::hil {

struct SpawnIo {
  std::string stdin_path;   // empty: inherit
  std::string stdout_path;  // empty: inherit
  std::string stderr_path;  // empty: inherit; "=stdout": same as stdout
};

class Child {
 public:
  Child() = default;
  ~Child();  // kills (SIGKILL) and reaps a child still running
  Child(Child&& o) noexcept;
  Child& operator=(Child&& o) noexcept;
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  /// Starts argv[0] (looked up in PATH if it has no '/'). Throws std::runtime_error when the
  /// program cannot be started (the message names it and says why).
  static Child spawn(const std::vector<std::string>& argv, const SpawnIo& io = {});

  pid_t pid() const noexcept { return pid_; }
  bool running();                 // not yet exited (reaps it if it has)
  void signal(int sig) noexcept;  // no-op once reaped
  /// Waits up to timeout_s (< 0: forever). Returns the exit status (128 + n for a signal), or
  /// -1 on timeout (the child keeps running).
  int wait(double timeout_s = -1.0);
  int status() const noexcept { return status_; }  // after it was reaped, else -1

 private:
  pid_t pid_{-1};
  int status_{-1};
};

/// Runs argv to the end; returns its exit status (or throws like spawn).
int run_process(const std::vector<std::string>& argv, const SpawnIo& io = {});

/// The directory of the running executable (/proc/self/exe), or "" if unknown.
std::string self_exe_path();

/// Finds a sibling tool of gyroless-hil in the build tree: <exe dir>/../<rel>, if it exists;
/// else `fallback` (looked up in PATH when spawned).
std::string find_tool(const std::string& rel, const std::string& fallback);

}  // namespace gyroless::hil
