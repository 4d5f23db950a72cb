#include "gyroless/hil/replay.hpp"

#include "gyroless/can/candump.hpp"
#include "gyroless/fileio/guard.hpp"
#include "gyroless/hil/exit_codes.hpp"
#include "gyroless/hil/output.hpp"
#include "gyroless/hil/progress.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/fmt/fmt.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstring>
#include <fstream>

namespace gyroless::hil {

LoadedLog load_log(const std::string& path) {
  LoadedLog out;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    spdlog::error("replay: cannot open {}: {}", path, std::strerror(errno));
    out.open_error = true;
    return out;
  }
  fileio::register_input(path);  // --json / --sent-log may not replace it
  can::CandumpReader reader(in, path);
  can::LogRecord rec;
  std::string error;
  std::uint64_t shown = 0;
  for (;;) {
    const auto st = reader.next(rec, error);
    if (st == can::CandumpReader::Status::kEnd) break;
    if (st == can::CandumpReader::Status::kReadError) {
      spdlog::error("replay: {}", error);
      out.read_error = true;
      break;
    }
    if (st == can::CandumpReader::Status::kBadLine) {
      if (shown++ < 100) spdlog::error("replay: {}", error);
      ++out.bad_lines;
      continue;
    }
    if (!out.frames.empty() && rec.timestamp_us < out.frames.back().timestamp_us) {
      // A log is played in file order; an earlier stamp is due at once (lateness shows it).
      spdlog::debug("replay: {}:{}: timestamp earlier than the previous frame's", path,
                    reader.line());
    }
    out.frames.push_back({rec.timestamp_us, rec.frame});
  }
  return out;
}

std::string format_replay_summary(const PacingStats& s, double speed) {
  return fmt::format(
      "replay: {} frames in {:.3f} s (log {:.3f} s, speed {}): sent {}, dropped {}, errors {}, "
      "retries {}; lateness max {:.1f} us, p99 {:.1f} us, mean {:.1f} us",
      s.lateness.count(), s.wall_s, s.log_span_s, speed, s.sent, s.dropped, s.errors, s.retries,
      static_cast<double>(s.lateness.max_ns()) * 1e-3,
      static_cast<double>(s.lateness.quantile_ns(0.99)) * 1e-3, s.lateness.mean_ns() * 1e-3);
}

std::string format_replay_json(const PacingStats& s, const ReplayOptions& o,
                               std::uint64_t bad_lines) {
  return fmt::format(
      "{{\n  \"format\": \"gyroless-replay 1\",\n  \"log\": \"{}\",\n  \"iface\": \"{}\",\n"
      "  \"speed\": {},\n  \"frames\": {},\n  \"bad_lines\": {},\n  \"sent\": {},\n"
      "  \"dropped\": {},\n  \"errors\": {},\n  \"first_errno\": {},\n  \"retries\": {},\n"
      "  \"actions\": {},\n  \"wall_s\": {},\n  \"log_span_s\": {},\n"
      "  \"lateness_us\": {{\"max\": {}, \"p99\": {}, \"p50\": {}, \"mean\": {}}}\n}}\n",
      o.log_path, o.iface, o.speed, s.lateness.count(), bad_lines, s.sent, s.dropped, s.errors,
      s.first_errnum, s.retries, s.actions, s.wall_s, s.log_span_s,
      static_cast<double>(s.lateness.max_ns()) * 1e-3,
      static_cast<double>(s.lateness.quantile_ns(0.99)) * 1e-3,
      static_cast<double>(s.lateness.quantile_ns(0.5)) * 1e-3, s.lateness.mean_ns() * 1e-3);
}

ReplayOutcome replay_log(const ReplayOptions& o, std::vector<PacedAction> actions) {
  ReplayOutcome out;
  LoadedLog log = load_log(o.log_path);
  if (log.open_error) {
    out.exit_code = kExitNoInput;
    return out;
  }
  if (log.read_error) {
    out.exit_code = kExitIo;
    return out;
  }
  out.bad_lines = log.bad_lines;
  std::unique_ptr<FrameSink> sink;
  try {
    sink = open_can_sink(o.iface);
  } catch (const std::exception& e) {
    spdlog::error("replay: {}", e.what());
    out.exit_code = kExitUnavailable;
    return out;
  }
  Progress progress(o.progress);
  PacingSettings ps;
  ps.speed = o.speed;
  ps.retry_budget_ns = static_cast<std::int64_t>(std::llround(o.retry_budget_ms * 1e6));
  ps.start_delay_ns = static_cast<std::int64_t>(std::llround(o.start_delay_s * 1e9));
  int last_pct = -1;
  if (progress.enabled())
    ps.on_progress = [&](std::size_t done, std::size_t total) {
      const int pct = static_cast<int>(100 * done / total);
      // A terminal gets every per cent; a log (--progress) every 10 %.
      if (pct != last_pct && (progress.tty() || pct % 10 == 0))
        progress.update(fmt::format("replay {:3d} % ({} / {} frames)", pct, done, total));
      last_pct = pct;
    };
  MonotonicClock clock;
  std::vector<std::int64_t> sent_at;
  spdlog::info("replay: {} frames from {} onto {} at speed {}", log.frames.size(), o.log_path,
               o.iface, o.speed);
  out.stats = play(log.frames, actions, clock, *sink, ps,
                   o.sent_log_path.empty() ? nullptr : &sent_at);
  progress.done();
  spdlog::info("{}", format_replay_summary(out.stats, o.speed));
  if (out.stats.errors > 0)
    spdlog::warn("replay: {} frames not sent: {}", out.stats.errors,
                 std::strerror(out.stats.first_errnum));
  try {
    if (!o.json_path.empty()) {
      AtomicFile f(o.json_path);
      f.write(format_replay_json(out.stats, o, log.bad_lines));
      f.commit();
    }
    if (!o.sent_log_path.empty()) {
      AtomicFile f(o.sent_log_path);
      std::string buf;
      char line[can::kMaxCandumpLine];
      for (std::size_t i = 0; i < log.frames.size(); ++i) {
        if (sent_at[i] == 0) continue;
        can::LogRecord r;
        r.timestamp_us = static_cast<std::uint64_t>(sent_at[i] / 1000);
        r.set_interface(o.iface);
        r.frame = log.frames[i].frame;
        const std::size_t n = can::format_candump_line(r, line);
        buf.append(line, n);
        buf += '\n';
      }
      f.write(buf);
      f.commit();
    }
  } catch (const OutputError& e) {
    spdlog::error("replay: {}", e.what());
    out.exit_code = kExitCantCreate;
    return out;
  }
  out.exit_code = log.bad_lines > 0 ? kExitDataErr : kExitOk;
  return out;
}

CLI::App* add_replay_command(CLI::App& app, ReplayOptions& o) {
  CLI::App* cmd = app.add_subcommand(
      "replay",
      "Play a candump log onto a CAN interface at its own pace (absolute deadlines), or "
      "--speed times faster; report frames sent/dropped and the lateness (max, p99)");
  cmd->footer(R"(
Exit codes: 0 every line was played (frames that could not be sent are counted, not fatal);
65 bad lines in the log (skipped, the rest played); 66 the log cannot be opened; 69 the
interface cannot be opened; 73 --json/--sent-log cannot be written; 74 read error.
See docs/hil.md.)");
  cmd->add_option("log", o.log_path, "candump log (candump -l / -L format)")->required();
  cmd->add_option("--iface", o.iface, "CAN interface to send on (the log's names are ignored)")
      ->default_val("vcan0");
  cmd->add_option("--speed", o.speed, "Play this many times faster than the log (0.5 = half)")
      ->check(CLI::PositiveNumber)
      ->default_val(1.0);
  cmd->add_option("--retry-budget-ms", o.retry_budget_ms,
                  "How long a frame may wait for a full transmit queue (ENOBUFS) before it "
                  "counts as dropped, ms")
      ->check(CLI::NonNegativeNumber)
      ->default_val(20.0);
  cmd->add_option("--start-delay", o.start_delay_s, "Wait this long before the first frame, s")
      ->check(CLI::NonNegativeNumber)
      ->default_val(0.0);
  cmd->add_option("--json", o.json_path, "Write the statistics as JSON here");
  cmd->add_option("--sent-log", o.sent_log_path,
                  "Write the frames actually sent, stamped with the send time (CLOCK_REALTIME)");
  cmd->add_flag("--progress", o.progress,
                "Show progress on stderr even when it is not a terminal");
  return cmd;
}

int run_replay(const ReplayOptions& o) { return replay_log(o).exit_code; }

}  // namespace gyroless::hil
