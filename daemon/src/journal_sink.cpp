#include "gyroless/daemon/journal_sink.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <system_error>

namespace gyroless {

int syslog_priority(spdlog::level::level_enum level) noexcept {
  switch (level) {
    case spdlog::level::trace: return 7;
    case spdlog::level::debug: return 7;
    case spdlog::level::info: return 6;
    case spdlog::level::warn: return 4;
    case spdlog::level::err: return 3;
    case spdlog::level::critical: return 2;
    case spdlog::level::off: return 6;
    case spdlog::level::n_levels: return 6;
  }
  return 6;
}

bool journal_stream_matches(const char* journal_stream, int fd) noexcept {
  if (journal_stream == nullptr) return false;
  const char* const end = journal_stream + std::strlen(journal_stream);
  std::uint64_t dev = 0;
  std::uint64_t ino = 0;
  const auto r1 = std::from_chars(journal_stream, end, dev);
  if (r1.ec != std::errc{} || r1.ptr == journal_stream || r1.ptr == end || *r1.ptr != ':') {
    return false;
  }
  const char* const second = r1.ptr + 1;
  const auto r2 = std::from_chars(second, end, ino);
  if (r2.ec != std::errc{} || r2.ptr == second || r2.ptr != end) return false;
  struct stat st {};
  if (::fstat(fd, &st) != 0) return false;
  return static_cast<std::uint64_t>(st.st_dev) == dev &&
         static_cast<std::uint64_t>(st.st_ino) == ino;
}

bool stderr_is_journal() noexcept {
  return journal_stream_matches(std::getenv("JOURNAL_STREAM"), STDERR_FILENO);
}

void JournalSink::sink_it_(const spdlog::details::log_msg& msg) {
  const char prefix[3] = {'<', static_cast<char>('0' + syslog_priority(msg.level)), '>'};
  line_.clear();
  // Every line gets the priority: journald treats each newline-terminated line as an entry.
  const char* p = msg.payload.data();
  const char* const end = p + msg.payload.size();
  do {
    const void* nl = std::memchr(p, '\n', static_cast<std::size_t>(end - p));
    const char* const stop = nl != nullptr ? static_cast<const char*>(nl) : end;
    line_.append(prefix, prefix + 3);
    line_.append(p, stop);
    line_.push_back('\n');
    p = nl != nullptr ? stop + 1 : end;
  } while (p < end);

  const char* out = line_.data();
  std::size_t left = line_.size();
  while (left > 0) {
    const ssize_t n = ::write(fd_, out, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      return;  // nowhere left to report a logging failure; drop the message
    }
    out += n;
    left -= static_cast<std::size_t>(n);
  }
}

std::shared_ptr<spdlog::sinks::sink> make_log_sink() {
  if (stderr_is_journal()) return std::make_shared<JournalSink>(STDERR_FILENO);
  auto sink = std::make_shared<spdlog::sinks::stderr_color_sink_mt>();
  sink->set_pattern(kTerminalLogPattern);
  return sink;
}

}  // namespace gyroless
