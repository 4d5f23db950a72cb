#include "gyroless/hil/progress.hpp"

#include <cstdio>

#include <unistd.h>

namespace gyroless::hil {

Progress::Progress(bool force) : tty_(::isatty(2) == 1) { enabled_ = force || tty_; }

Progress::~Progress() { done(); }

void Progress::update(const std::string& text) {
  if (!enabled_) return;
  if (tty_) {
    std::fprintf(stderr, "\r%s\x1b[K", text.c_str());
    open_ = true;
  } else {
    std::fprintf(stderr, "%s\n", text.c_str());
  }
  std::fflush(stderr);
}

void Progress::done() {
  if (open_) std::fputc('\n', stderr);
  open_ = false;
}

}  // namespace gyroless::hil
