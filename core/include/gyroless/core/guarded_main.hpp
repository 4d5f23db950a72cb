// Every gyroless executable's main runs its body through guarded_main(): no exception ever
// escapes main (an uncaught one aborts with SIGABRT and a core dump, which systemd's
// Restart=on-failure and a flight log both read as a crash). What is left is reported on
// stderr in one line and the process exits with EX_SOFTWARE (70).
#pragma once

#include <cstdio>
#include <exception>
#include <new>

namespace gyroless {

inline constexpr int kExitInternalError = 70;  // EX_SOFTWARE

template <typename Body>
int guarded_main(const char* tool, Body&& body) noexcept {
  try {
    return body();
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s: out of memory\n", tool);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: internal error: %s\n", tool, e.what());
  } catch (...) {
    std::fprintf(stderr, "%s: internal error: unknown exception\n", tool);
  }
  return kExitInternalError;
}

}  // namespace gyroless
