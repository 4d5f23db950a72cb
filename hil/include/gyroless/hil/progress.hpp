// Progress of long runs on stderr ("trial 7/20", "replay 42 %"), only when stderr is a terminal
// or when forced (--progress). On a terminal the line is rewritten in place.
#pragma once

#include <string>

namespace gyroless::hil {

class Progress {
 public:
  /// Shown when `force` or when stderr is a terminal.
  explicit Progress(bool force);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  bool enabled() const noexcept { return enabled_; }
  bool tty() const noexcept { return tty_; }
  void update(const std::string& text);  // "trial 7/20 (m = 100)"
  void done();                           // ends the line

 private:
  bool enabled_{false};
  bool tty_{false};
  bool open_{false};
};

}  // namespace gyroless::hil
