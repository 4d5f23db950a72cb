// Logging that suits where stderr goes. Under systemd, stderr is a stream to journald and
// $JOURNAL_STREAM holds its "device:inode"; then each line is written as "<N>message" with the
// syslog priority N (journald parses the prefix, SyslogLevelPrefix= defaults to yes) and no
// timestamp or level text, since the journal records both. On a terminal or a pipe: the
// coloured, time-stamped stderr sink gyrolessd has always had.
#pragma once

#include <spdlog/common.h>
#include <spdlog/details/log_msg.h>
#include <spdlog/sinks/base_sink.h>

#include <memory>
#include <mutex>
#include <string>

namespace gyroless {

/// syslog(3) priority of an spdlog level: trace/debug 7 (LOG_DEBUG), info 6 (LOG_INFO),
/// warn 4 (LOG_WARNING), error 3 (LOG_ERR), critical 2 (LOG_CRIT); off (never logged) 6.
int syslog_priority(spdlog::level::level_enum level) noexcept;

/// True when journal_stream (the value of $JOURNAL_STREAM, "DEV:INODE" in decimal, as systemd
/// sets it) names the file fd refers to. A null, malformed or stale value (stderr redirected
/// after systemd started us) is false.
bool journal_stream_matches(const char* journal_stream, int fd) noexcept;

/// journal_stream_matches(getenv("JOURNAL_STREAM"), STDERR_FILENO).
bool stderr_is_journal() noexcept;

/// The journal sink: "<N>" + the message for each line of the message, written straight to fd
/// (write(2), EINTR retried). The logger's pattern is deliberately ignored (set_pattern is a
/// no-op) so that a logger-wide set_pattern() with a timestamp cannot put a second timestamp
/// into the journal. The line buffer is reused: no allocation per message once it has grown
/// to the longest message.
class JournalSink final : public spdlog::sinks::base_sink<std::mutex> {
 public:
  explicit JournalSink(int fd) noexcept : fd_(fd) {}

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override;
  void flush_() override {}
  void set_pattern_(const std::string& /*pattern*/) override {}
  void set_formatter_(std::unique_ptr<spdlog::formatter> /*formatter*/) override {}

 private:
  int fd_;
  spdlog::memory_buf_t line_;
};

/// The pattern of the terminal sink: ISO time with milliseconds, program, coloured level.
inline constexpr const char* kTerminalLogPattern = "%Y-%m-%dT%H:%M:%S.%e gyrolessd [%^%l%$] %v";

/// A JournalSink on stderr when stderr_is_journal(), else spdlog's coloured stderr sink with
/// kTerminalLogPattern. Both are thread-safe (_mt).
std::shared_ptr<spdlog::sinks::sink> make_log_sink();

}  // namespace gyroless
