// The journal-aware log sink: syslog priorities, the $JOURNAL_STREAM device:inode check against
// a real file descriptor, and what the journal sink writes (read back through a pipe).
#include "gyroless/daemon/journal_sink.hpp"

#include <gtest/gtest.h>
#include <spdlog/logger.h>
#include <spdlog/sinks/ansicolor_sink.h>

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>

namespace gyroless {
namespace {

std::string dev_ino(int fd, long ino_offset = 0) {
  struct stat st {};
  EXPECT_EQ(::fstat(fd, &st), 0) << std::strerror(errno);
  return std::to_string(static_cast<unsigned long long>(st.st_dev)) + ":" +
         std::to_string(static_cast<unsigned long long>(st.st_ino) +
                        static_cast<unsigned long long>(ino_offset));
}

class Pipe {
 public:
  Pipe() { EXPECT_EQ(::pipe(fds_), 0); }
  ~Pipe() {
    for (int fd : fds_) {
      if (fd >= 0) ::close(fd);
    }
  }
  Pipe(const Pipe&) = delete;
  Pipe& operator=(const Pipe&) = delete;
  [[nodiscard]] int read_end() const { return fds_[0]; }
  [[nodiscard]] int write_end() const { return fds_[1]; }
  // Closes the write end and reads everything written.
  std::string drain() {
    ::close(fds_[1]);
    fds_[1] = -1;
    std::string out;
    char buf[4096];
    ssize_t n = 0;
    while ((n = ::read(fds_[0], buf, sizeof buf)) > 0) out.append(buf, static_cast<std::size_t>(n));
    return out;
  }

 private:
  int fds_[2] = {-1, -1};
};

TEST(JournalSink, SyslogPriorities) {
  EXPECT_EQ(syslog_priority(spdlog::level::trace), 7);
  EXPECT_EQ(syslog_priority(spdlog::level::debug), 7);
  EXPECT_EQ(syslog_priority(spdlog::level::info), 6);
  EXPECT_EQ(syslog_priority(spdlog::level::warn), 4);
  EXPECT_EQ(syslog_priority(spdlog::level::err), 3);
  EXPECT_EQ(syslog_priority(spdlog::level::critical), 2);
}

TEST(JournalSink, JournalStreamMatchesOnlyTheSameFile) {
  Pipe a;
  Pipe b;
  const std::string va = dev_ino(a.write_end());
  EXPECT_TRUE(journal_stream_matches(va.c_str(), a.write_end()));
  EXPECT_FALSE(journal_stream_matches(va.c_str(), b.write_end()));   // another pipe
  EXPECT_FALSE(journal_stream_matches(dev_ino(a.write_end(), 1).c_str(), a.write_end()));
  EXPECT_FALSE(journal_stream_matches(nullptr, a.write_end()));
  for (const char* bad : {"", ":", "12", "12:", ":34", "12:34x", "x:1", "-1:5", "1 :2"}) {
    EXPECT_FALSE(journal_stream_matches(bad, a.write_end())) << '"' << bad << '"';
  }
  EXPECT_FALSE(journal_stream_matches(va.c_str(), -1));  // fstat fails: not the journal
}

TEST(JournalSink, MakeLogSinkFollowsJournalStream) {
  const std::string mine = dev_ino(STDERR_FILENO);
  ::setenv("JOURNAL_STREAM", mine.c_str(), 1);
  EXPECT_TRUE(stderr_is_journal());
  EXPECT_NE(std::dynamic_pointer_cast<JournalSink>(make_log_sink()), nullptr);

  // Stale: systemd set it for a stream that stderr no longer is (redirected since).
  ::setenv("JOURNAL_STREAM", dev_ino(STDERR_FILENO, 1).c_str(), 1);
  EXPECT_FALSE(stderr_is_journal());
  auto terminal = make_log_sink();
  EXPECT_EQ(std::dynamic_pointer_cast<JournalSink>(terminal), nullptr);
  EXPECT_NE(std::dynamic_pointer_cast<spdlog::sinks::ansicolor_stderr_sink_mt>(terminal), nullptr);

  ::unsetenv("JOURNAL_STREAM");
  EXPECT_FALSE(stderr_is_journal());
  EXPECT_EQ(std::dynamic_pointer_cast<JournalSink>(make_log_sink()), nullptr);
}

TEST(JournalSink, WritesPriorityPrefixedLinesWithoutTimestamps) {
  Pipe p;
  auto sink = std::make_shared<JournalSink>(p.write_end());
  spdlog::logger log("gyrolessd", sink);
  log.set_level(spdlog::level::trace);
  log.set_pattern(kTerminalLogPattern);  // must not reach the journal
  log.trace("t {}", 1);
  log.debug("d");
  log.info("config {}: {} cluster(s)", "a.toml", 2);
  log.warn("w");
  log.error("e");
  log.critical("c");
  log.info("two\nlines");
  log.info("");
  EXPECT_EQ(p.drain(),
            "<7>t 1\n<7>d\n<6>config a.toml: 2 cluster(s)\n<4>w\n<3>e\n<2>c\n<6>two\n<6>lines\n"
            "<6>\n");
}

TEST(JournalSink, LevelFilteringStillApplies) {
  Pipe p;
  auto sink = std::make_shared<JournalSink>(p.write_end());
  spdlog::logger log("gyrolessd", sink);
  log.set_level(spdlog::level::warn);
  log.info("dropped");
  log.warn("kept");
  EXPECT_EQ(p.drain(), "<4>kept\n");
}

}  // namespace
}  // namespace gyroless
