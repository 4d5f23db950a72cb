// SdNotifier against a real AF_UNIX datagram socket, bound in a temporary directory and in the
// abstract namespace: what systemd would receive, byte for byte. A datagram sent on a local
// AF_UNIX socket is queued at the receiver before sendto() returns, so every check reads with
// MSG_DONTWAIT and nothing here depends on timing.
#include "gyroless/daemon/sd_notify.hpp"

#include "counting_allocator.hpp"

#include <gtest/gtest.h>

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <optional>
#include <string>

namespace gyroless {
namespace {

// The systemd side: a bound datagram socket.
class Listener {
 public:
  // path starting with '@' = abstract namespace.
  explicit Listener(const std::string& name) : name_(name) {
    fd_ = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    EXPECT_GE(fd_, 0) << std::strerror(errno);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::memcpy(addr.sun_path, name.data(), name.size());
    auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + name.size());
    if (name[0] == '@') {
      addr.sun_path[0] = '\0';
    } else {
      len += 1;
    }
    EXPECT_EQ(::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), len), 0)
        << name << ": " << std::strerror(errno);
  }
  ~Listener() {
    if (fd_ >= 0) ::close(fd_);
  }
  Listener(const Listener&) = delete;
  Listener& operator=(const Listener&) = delete;

  // The next queued datagram, or nullopt when none is queued.
  std::optional<std::string> next() const {
    char buf[4096];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, MSG_DONTWAIT);
    if (n < 0) {
      EXPECT_TRUE(errno == EAGAIN || errno == EWOULDBLOCK) << std::strerror(errno);
      return std::nullopt;
    }
    return std::string(buf, static_cast<std::size_t>(n));
  }

  // Reads and drops every queued datagram without allocating; returns how many.
  int drain() const {
    char buf[1024];
    int count = 0;
    while (::recv(fd_, buf, sizeof buf, MSG_DONTWAIT) >= 0) ++count;
    return count;
  }

 private:
  std::string name_;
  int fd_ = -1;
};

class TempDir {
 public:
  TempDir() {
    std::string templ = (std::filesystem::temp_directory_path() / "gyroless-notify-XXXXXX").string();
    const char* made = ::mkdtemp(templ.data());
    EXPECT_NE(made, nullptr);
    path_ = templ;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

std::string abstract_name(const char* tag) {
  return "@gyroless-notify-test-" + std::to_string(::getpid()) + "-" + tag;
}

// Every message kind arrives exactly as sd_notify(3) spells it.
void expect_protocol(SdNotifier& n, const Listener& l) {
  ASSERT_TRUE(n.enabled());
  EXPECT_TRUE(n.ready());
  EXPECT_EQ(l.next(), "READY=1");
  EXPECT_TRUE(n.status("running: 2 clusters, 0 drops"));
  EXPECT_EQ(l.next(), "STATUS=running: 2 clusters, 0 drops");
  EXPECT_TRUE(n.watchdog());
  EXPECT_EQ(l.next(), "WATCHDOG=1");
  EXPECT_TRUE(n.stopping());
  EXPECT_EQ(l.next(), "STOPPING=1");
  EXPECT_TRUE(n.notify("ERRNO=5\nSTATUS=raw"));
  EXPECT_EQ(l.next(), "ERRNO=5\nSTATUS=raw");
  EXPECT_EQ(n.last_errno(), 0);
  EXPECT_EQ(l.next(), std::nullopt);
}

TEST(SdNotifier, PathSocketReceivesReadyStatusWatchdog) {
  TempDir dir;
  const std::string path = (dir.path() / "notify").string();
  Listener l(path);
  SdNotifier n = SdNotifier::from_values(path.c_str(), "2000000", nullptr, ::getpid());
  EXPECT_TRUE(n.watchdog_enabled());
  EXPECT_EQ(n.watchdog_interval(), std::chrono::microseconds{2000000});
  expect_protocol(n, l);
}

TEST(SdNotifier, AbstractSocketReceivesReadyStatusWatchdog) {
  const std::string name = abstract_name("abstract");
  Listener l(name);
  SdNotifier n = SdNotifier::from_values(name.c_str(), "500000", nullptr, ::getpid());
  EXPECT_TRUE(n.watchdog_enabled());
  EXPECT_EQ(n.watchdog_interval(), std::chrono::microseconds{500000});
  expect_protocol(n, l);
}

TEST(SdNotifier, ReloadingCarriesTheMonotonicClock) {
  const std::string name = abstract_name("reload");
  Listener l(name);
  SdNotifier n = SdNotifier::from_values(name.c_str(), nullptr, nullptr, ::getpid());
  timespec before{};
  timespec after{};
  ::clock_gettime(CLOCK_MONOTONIC, &before);
  ASSERT_TRUE(n.reloading());
  ::clock_gettime(CLOCK_MONOTONIC, &after);
  const auto msg = l.next();
  ASSERT_TRUE(msg.has_value());
  const std::string prefix = "RELOADING=1\nMONOTONIC_USEC=";
  ASSERT_EQ(msg->rfind(prefix, 0), 0U) << *msg;
  const std::string digits = msg->substr(prefix.size());
  ASSERT_FALSE(digits.empty());
  EXPECT_EQ(digits.find_first_not_of("0123456789"), std::string::npos) << digits;
  const auto usec = std::stoull(digits);
  const auto to_us = [](const timespec& t) {
    return static_cast<unsigned long long>(t.tv_sec) * 1000000ULL +
           static_cast<unsigned long long>(t.tv_nsec) / 1000ULL;
  };
  EXPECT_GE(usec, to_us(before));
  EXPECT_LE(usec, to_us(after));
}

TEST(SdNotifier, WatchdogPidOfAnotherProcessDisablesTheWatchdog) {
  const std::string name = abstract_name("otherpid");
  Listener l(name);
  const std::string other = std::to_string(::getpid() + 1);
  SdNotifier n = SdNotifier::from_values(name.c_str(), "2000000", other.c_str(), ::getpid());
  EXPECT_TRUE(n.enabled());  // notifications still go to systemd
  EXPECT_FALSE(n.watchdog_enabled());
  EXPECT_EQ(n.watchdog_interval(), std::chrono::microseconds{0});
  EXPECT_FALSE(n.watchdog());
  EXPECT_EQ(l.next(), std::nullopt);  // no WATCHDOG=1 sent
  EXPECT_TRUE(n.ready());
  EXPECT_EQ(l.next(), "READY=1");

  const std::string self = std::to_string(::getpid());
  SdNotifier mine = SdNotifier::from_values(name.c_str(), "2000000", self.c_str(), ::getpid());
  EXPECT_TRUE(mine.watchdog_enabled());
  EXPECT_TRUE(mine.watchdog());
  EXPECT_EQ(l.next(), "WATCHDOG=1");
}

TEST(SdNotifier, MalformedWatchdogValuesDisableOnlyTheWatchdog) {
  const std::string name = abstract_name("badusec");
  Listener l(name);
  for (const char* usec : {"", "0", "-5", "abc", "12x", " 100"}) {
    SdNotifier n = SdNotifier::from_values(name.c_str(), usec, nullptr, ::getpid());
    EXPECT_TRUE(n.enabled()) << '"' << usec << '"';
    EXPECT_FALSE(n.watchdog_enabled()) << '"' << usec << '"';
  }
  SdNotifier bad_pid = SdNotifier::from_values(name.c_str(), "1000", "x1", ::getpid());
  EXPECT_FALSE(bad_pid.watchdog_enabled());
}

TEST(SdNotifier, UnsupportedAddressesDisableTheNotifier) {
  const std::string too_long = "/" + std::string(sizeof(sockaddr_un{}.sun_path), 'x');
  for (const char* addr : {"", "@", "relative/path", "vsock:2:1234", too_long.c_str()}) {
    SdNotifier n = SdNotifier::from_values(addr, "1000000", nullptr, ::getpid());
    EXPECT_FALSE(n.enabled()) << addr;
    EXPECT_FALSE(n.watchdog_enabled()) << addr;
    EXPECT_FALSE(n.ready());
  }
}

TEST(SdNotifier, UnsetEnvironmentMeansDisabledAndNoOps) {
  ::unsetenv("NOTIFY_SOCKET");
  ::setenv("WATCHDOG_USEC", "1000000", 1);  // ignored without a socket
  SdNotifier n = SdNotifier::from_environment();
  EXPECT_FALSE(n.enabled());
  EXPECT_FALSE(n.watchdog_enabled());
  EXPECT_EQ(n.watchdog_interval(), std::chrono::microseconds{0});
  EXPECT_FALSE(n.ready());
  EXPECT_FALSE(n.status("x"));
  EXPECT_FALSE(n.watchdog());
  EXPECT_FALSE(n.stopping());
  EXPECT_FALSE(n.reloading());
  EXPECT_FALSE(n.notify("READY=1"));
  EXPECT_EQ(n.last_errno(), 0);  // a no-op, not a failure
  SdNotifier def;
  EXPECT_FALSE(def.enabled());
  EXPECT_FALSE(def.ready());
  ::unsetenv("WATCHDOG_USEC");
}

TEST(SdNotifier, FromEnvironmentReadsAndOnlyUnsetsWhenAsked) {
  const std::string name = abstract_name("env");
  Listener l(name);
  const std::string self = std::to_string(::getpid());
  ::setenv("NOTIFY_SOCKET", name.c_str(), 1);
  ::setenv("WATCHDOG_USEC", "3000000", 1);
  ::setenv("WATCHDOG_PID", self.c_str(), 1);
  {
    SdNotifier n = SdNotifier::from_environment();
    EXPECT_TRUE(n.watchdog_enabled());
    EXPECT_EQ(n.watchdog_interval(), std::chrono::seconds{3});
    EXPECT_TRUE(n.ready());
    EXPECT_EQ(l.next(), "READY=1");
  }
  EXPECT_NE(std::getenv("NOTIFY_SOCKET"), nullptr);
  EXPECT_NE(std::getenv("WATCHDOG_USEC"), nullptr);
  EXPECT_NE(std::getenv("WATCHDOG_PID"), nullptr);
  SdNotifier n = SdNotifier::from_environment(/*unset_environment=*/true);
  EXPECT_TRUE(n.watchdog_enabled());
  EXPECT_EQ(std::getenv("NOTIFY_SOCKET"), nullptr);
  EXPECT_EQ(std::getenv("WATCHDOG_USEC"), nullptr);
  EXPECT_EQ(std::getenv("WATCHDOG_PID"), nullptr);
  EXPECT_TRUE(n.watchdog());  // the notifier keeps working after the unset
  EXPECT_EQ(l.next(), "WATCHDOG=1");
}

TEST(SdNotifier, StatusIsOneLineAndTruncatedToTheBuffer) {
  const std::string name = abstract_name("status");
  Listener l(name);
  SdNotifier n = SdNotifier::from_values(name.c_str(), nullptr, nullptr, ::getpid());
  EXPECT_TRUE(n.status("first line\nREADY=1"));
  EXPECT_EQ(l.next(), "STATUS=first line");  // a newline cannot smuggle in another field
  const std::string long_text(2 * SdNotifier::kBufferSize, 'a');
  EXPECT_TRUE(n.status(long_text));
  const auto msg = l.next();
  ASSERT_TRUE(msg.has_value());
  EXPECT_EQ(msg->size(), SdNotifier::kBufferSize);
  EXPECT_EQ(*msg, "STATUS=" + std::string(SdNotifier::kBufferSize - 7, 'a'));
}

TEST(SdNotifier, AMissingListenerIsAFailedSendNotACrash) {
  TempDir dir;
  const std::string path = (dir.path() / "nobody").string();
  SdNotifier n = SdNotifier::from_values(path.c_str(), "1000000", nullptr, ::getpid());
  ASSERT_TRUE(n.enabled());
  EXPECT_FALSE(n.ready());
  EXPECT_EQ(n.last_errno(), ENOENT);
  {
    Listener l(path);  // systemd (re)binds the socket: the next send gets through
    EXPECT_TRUE(n.watchdog());
    EXPECT_EQ(n.last_errno(), 0);
    EXPECT_EQ(l.next(), "WATCHDOG=1");
  }
  EXPECT_FALSE(n.watchdog());  // the bound socket is gone (closed; the file remains)
  EXPECT_EQ(n.last_errno(), ECONNREFUSED);
}

TEST(SdNotifier, MoveTransfersTheSocket) {
  const std::string name = abstract_name("move");
  Listener l(name);
  SdNotifier a = SdNotifier::from_values(name.c_str(), "1000", nullptr, ::getpid());
  SdNotifier b = std::move(a);
  EXPECT_FALSE(a.enabled());  // NOLINT(bugprone-use-after-move): moved-from is disabled
  EXPECT_TRUE(b.watchdog_enabled());
  EXPECT_TRUE(b.ready());
  EXPECT_EQ(l.next(), "READY=1");
  SdNotifier c;
  c = std::move(b);
  EXPECT_TRUE(c.watchdog());
  EXPECT_EQ(l.next(), "WATCHDOG=1");
}

TEST(SdNotifier, NoAllocationPerCall) {
  const std::string name = abstract_name("alloc");
  Listener l(name);
  SdNotifier n = SdNotifier::from_values(name.c_str(), "1000000", nullptr, ::getpid());
  const std::string text = "running: 7 clusters, 123456 frames in, 0 dropped";
  const long before = test::allocation_count();
  int sent = 0;
  int received = 0;
  for (int i = 0; i < 100; ++i) {
    sent += n.watchdog() ? 1 : 0;
    sent += n.status(text) ? 1 : 0;
    sent += n.reloading() ? 1 : 0;
    sent += n.ready() ? 1 : 0;
    received += l.drain();  // keep the receiver's short queue from filling (EAGAIN)
  }
  const long after = test::allocation_count();
  EXPECT_EQ(after - before, 0);
  EXPECT_EQ(sent, 400);
  EXPECT_EQ(received, 400);
}

}  // namespace
}  // namespace gyroless
