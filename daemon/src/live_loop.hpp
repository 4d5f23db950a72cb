// gyrolessd live mode, internal: the event loop's class and what its files share. The loop
// itself is in live.cpp (signals, reload, ticks, stats, run), the interface sockets in
// live_ports.cpp (open, down and back, receive, send, error frames), the real-time setup in
// realtime.cpp. See live.hpp and docs/daemon.md.
#pragma once

#include "gyroless/daemon/engine.hpp"
#include "gyroless/daemon/live.hpp"
#include "gyroless/daemon/sd_notify.hpp"
#include "gyroless/socketcan/socket.hpp"

#include <linux/can/error.h>

#include <spdlog/spdlog.h>

#include <array>
#include <cerrno>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace gyroless::live {

// Error classes the input sockets subscribe to (linux/can/error.h). Arbitration loss is left
// out: it is normal operation for a transmitter, not a fault.
constexpr std::uint32_t kErrorMask = CAN_ERR_TX_TIMEOUT | CAN_ERR_CRTL | CAN_ERR_PROT |
                                     CAN_ERR_TRX | CAN_ERR_ACK | CAN_ERR_BUSOFF |
                                     CAN_ERR_BUSERROR | CAN_ERR_RESTARTED;
constexpr std::int64_t kSendBudgetNs = 2'000'000;  // ENOBUFS retry budget per output burst
constexpr double kLinkCheckS = 0.25;               // how often a down interface is probed
constexpr std::size_t kBatch = 64;                 // frames per recvmmsg
constexpr int kMaxBatchesPerWake = 16;             // then the other descriptors get a turn
constexpr double kErrorLogPeriodS = 1.0;           // error-frame / send-error log rate limit

enum : std::uint64_t { kTagSignal = 1, kTagDeadline = 2, kTagTick = 3, kTagOutput = 4 };
constexpr std::uint64_t kTagInput0 = 100;

/// Kernel filters for the configured clusters (3 per cluster, or the frame kinds only).
std::vector<socketcan::Filter> cluster_filters(const Config& cfg);
socketcan::Options input_options(const Config& cfg);
socketcan::Options output_options();

/// One interface socket.
struct Port {
  std::string iface;
  bool input{true};
  socketcan::Socket sock;
  bool up{false};
  double next_check{0.0};
  double last_error_log{-1e9};
  double last_error_frame_log{-1e9};
  std::uint64_t unlogged_errors{0};  // error frames since the last error-frame log line
};

/// "kind N, kind M" of the non-zero rejection counts, or "none".
std::string rejected_by_kind(const can::RejectCounters& r);
const char* state_name(can::DaemonState s) noexcept;
inline bool is_link_gone(int e) noexcept { return e == ENETDOWN || e == ENODEV || e == ENXIO; }

class Live final : public OutputSink, public EngineObserver {
 public:
  Live(const Config& config, const LiveOptions& options, spdlog::logger& log)
      : config_(config), options_(options), log_(log) {}

  int run();

  // OutputSink
  void begin_burst() noexcept override { burst_deadline_ns_ = monotonic_ns() + kSendBudgetNs; }
  void send(const can::Frame& frame) noexcept override;
  void send_burst(std::span<const can::Frame> frames) noexcept override;
  // EngineObserver
  void cluster_stale(std::size_t index, std::uint16_t id, bool stale) noexcept override;
  void rejected(std::uint16_t cluster, can::Reject why) noexcept override;
  void state_changed(can::DaemonState state) noexcept override;
  void fdir_event(const Pipeline::ClusterFdirEvent& event) noexcept override;

 private:
  bool open_port(Port& p, const Config& cfg, std::string* why);
  void report_receive_buffer(const Port& p, const Config& cfg);
  void collect_overflow(Port& p, double now, bool refresh);
  void add_to_epoll(Port& p, std::uint64_t tag);
  void mark_down(Port& p, int err, double now);
  void check_links(double now);
  bool read_port(std::size_t index);
  void drain_inputs();
  void error_frame(Port& p, const can::Frame& f, double now);
  void summarise_errors(Port& p, double now);
  void on_signal();
  void reload();
  void on_tick_timer();
  void arm_deadline();
  double arm_tick();
  void log_stats(double now, bool final_line = false);
  /// With the forward filter: what it did since the last call (one line, a warning where its
  /// model explained fewer than half of the estimates).
  void log_filter_activity();
  void set_status(const std::string& s);
  std::string describe_ports() const;
  [[noreturn]] void stall();

  Config config_;
  LiveOptions options_;
  spdlog::logger& log_;
  LiveCounters counters_;
  std::unique_ptr<Engine> engine_;
  std::vector<Port> inputs_;
  Port output_;
  SdNotifier notifier_;
  int epoll_{-1};
  int signal_fd_{-1};
  int deadline_fd_{-1};
  int tick_fd_{-1};
  double armed_deadline_{-1.0};
  double start_{0.0};
  double next_stats_{0.0};
  double next_link_check_{0.0};
  double next_ping_{0.0};
  double ping_period_{0.0};
  double stats_t_{0.0};
  LiveCounters stats_prev_;
  PipelineCounters filter_prev_;  // the pipeline's counters at the last stats line (its filter's)
  std::int64_t burst_deadline_ns_{0};
  bool stop_{false};
  std::array<socketcan::ReceivedFrame, kBatch> batch_{};
  std::array<double, can::kRejectKinds> reject_logged_{};
  double last_drop_log_{-1e9};
  std::string status_;
};

}  // namespace gyroless::live
