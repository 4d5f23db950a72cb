// gyrolessd live mode: the interface sockets. Opening them with their kernel filters, an
// interface that goes down and comes back, receiving in batches, sending (one sendmmsg per
// output, with the ENOBUFS retry budget), and the bus's error frames. See live_loop.hpp.
#include "live_loop.hpp"

#include "gyroless/can/ids.hpp"

#include <sys/epoll.h>

#include <algorithm>
#include <chrono>
#include <cstring>

namespace gyroless::live {

/// Kernel filters for the configured clusters: the sample frame and the 8 classic segments of
/// each (3 filters per cluster); with more clusters than 512 filters allow, the frame kinds
/// only, and the intake ignores the other clusters.
std::vector<socketcan::Filter> cluster_filters(const Config& cfg) {
  std::vector<socketcan::Filter> f;
  const auto add = [&f](std::uint32_t kind, std::uint32_t kind_mask, std::uint32_t source,
                        std::uint32_t source_mask) {
    f.push_back({(kind << 16) | source, (kind_mask << 16) | source_mask, true, false});
  };
  if (cfg.clusters.size() * 3 <= 510) {
    for (const ClusterConfig& c : cfg.clusters) {
      add(can::kKindSample, 0x1FFF, c.id, 0xFFFF);
      add(can::kKindSegment0, 0x1FFC, c.id, 0xFFFF);      // segments 0..3
      add(can::kKindSegment0 + 4, 0x1FFC, c.id, 0xFFFF);  // segments 4..7
    }
  } else {
    add(can::kKindSample, 0x1FFF, 0, 0);
    add(can::kKindSegment0, 0x1FFC, 0, 0);
    add(can::kKindSegment0 + 4, 0x1FFC, 0, 0);
  }
  return f;
}

socketcan::Options input_options(const Config& cfg) {
  socketcan::Options o;
  o.filters = cluster_filters(cfg);
  o.error_mask = kErrorMask;
  o.timestamps = socketcan::Timestamps::kSocket;
  o.rx_overflow_counter = true;
  o.receive_buffer_bytes = cfg.can.receive_buffer_bytes;  // capped by rmem_max if unprivileged
  o.batch_capacity = kBatch;
  return o;
}

socketcan::Options output_options() {
  socketcan::Options o;
  o.filters = std::vector<socketcan::Filter>{};  // send only
  o.timestamps = socketcan::Timestamps::kNone;
  o.rx_overflow_counter = false;
  o.loopback = true;  // other local sockets (candump, a second daemon) see our frames
  o.batch_capacity = 1;
  return o;
}

std::string Live::describe_ports() const {
  std::string in;
  for (const Port& p : inputs_) in += (in.empty() ? "" : ",") + p.iface + (p.up ? "" : "(down)");
  return in + " -> " + output_.iface + (output_.up ? "" : "(down)");
}

bool Live::open_port(Port& p, const Config& cfg, std::string* why) {
  auto r = socketcan::Socket::open(p.iface, p.input ? input_options(cfg) : output_options());
  if (!r) {
    if (why != nullptr) *why = r.error.message();
    return false;
  }
  p.sock = std::move(*r.socket);
  p.up = true;
  if (p.input) report_receive_buffer(p, cfg);
  return true;
}

void Live::report_receive_buffer(const Port& p, const Config& cfg) {
  // The kernel doubles what it is asked for; without CAP_NET_ADMIN it caps the request at
  // net.core.rmem_max (SO_RCVBUF), silently.
  const long asked = 2L * cfg.can.receive_buffer_bytes;
  const int granted = p.sock.receive_buffer_bytes();
  if (granted < 0) return;
  if (granted >= asked) {
    log_.info("{}: receive buffer {} bytes ([can] receive_buffer_bytes = {}, doubled by the kernel)",
              p.iface, granted, cfg.can.receive_buffer_bytes);
    return;
  }
  log_.warn("{}: receive buffer {} bytes, less than the {} asked for ([can] receive_buffer_bytes = "
            "{}, doubled by the kernel): net.core.rmem_max caps it without CAP_NET_ADMIN. A stall "
            "of the daemon loses frames {:.1f} times sooner; install /usr/lib/sysctl.d/"
            "60-gyroless.conf (the package does) or raise net.core.rmem_max (docs/daemon.md)",
            p.iface, granted, asked, cfg.can.receive_buffer_bytes,
            static_cast<double>(asked) / static_cast<double>(std::max(granted, 1)));
}

void Live::collect_overflow(Port& p, double now, bool refresh) {
  // SO_RXQ_OVFL comes with frames queued after the drops; at the end of a burst only a fresh
  // read of the counter (SO_MEMINFO) sees the last ones.
  if (refresh) p.sock.refresh_overflow();
  const std::uint32_t lost = p.sock.take_new_overflow();
  if (lost == 0) return;
  counters_.rx_overflow += lost;
  if (now - p.last_error_log >= kErrorLogPeriodS) {
    p.last_error_log = now;
    log_.warn("{}: the kernel dropped {} received frame(s): receive queue full ({} so far)", p.iface,
              lost, counters_.rx_overflow);
  }
}

void Live::add_to_epoll(Port& p, std::uint64_t tag) {
  epoll_event ev{};
  ev.events = p.input ? static_cast<std::uint32_t>(EPOLLIN) : 0u;  // the output socket only reports errors (EPOLLERR)
  ev.data.u64 = tag;
  if (::epoll_ctl(epoll_, EPOLL_CTL_ADD, p.sock.fd(), &ev) != 0) {
    log_.error("{}: epoll_ctl(ADD): {}", p.iface, std::strerror(errno));
  }
}

void Live::mark_down(Port& p, int err, double now) {
  if (!p.up) return;
  if (p.sock.is_open()) ::epoll_ctl(epoll_, EPOLL_CTL_DEL, p.sock.fd(), nullptr);
  p.sock.close();
  p.up = false;
  p.next_check = now;  // probe at the next tick
  ++counters_.link_down;
  log_.warn("{}: {} ({}); {} reopened when the interface is back", p.iface,
            err == ENETDOWN ? "interface went down" : "socket failed", std::strerror(err),
            p.input ? "sample input" : "output");
  set_status("waiting for " + p.iface + " (" + std::strerror(err) + "): " + describe_ports());
}

void Live::check_links(double now) {
  const auto probe = [&](Port& p, std::uint64_t tag) {
    if (p.up || now < p.next_check) return;
    p.next_check = now + kLinkCheckS;
    const socketcan::LinkState s = socketcan::query_link(p.iface);
    if (!s.usable()) return;
    std::string why;
    if (!open_port(p, config_, &why)) {
      if (now - p.last_error_log >= kErrorLogPeriodS * 10) {
        p.last_error_log = now;
        log_.warn("{}: is up again but cannot be reopened: {}", p.iface, why);
      }
      return;
    }
    add_to_epoll(p, tag);
    ++counters_.reopened;
    if (p.input) engine_->abandon_partial_payloads();  // the sequence checks count the loss
    log_.info("{}: interface is back, {} socket reopened", p.iface, p.input ? "input" : "output");
    set_status(std::string(state_name(engine_->state(now))) + ": " + describe_ports());
  };
  for (std::size_t i = 0; i < inputs_.size(); ++i) probe(inputs_[i], kTagInput0 + i);
  probe(output_, kTagOutput);
}

void Live::send(const can::Frame& frame) noexcept {
  if (!output_.up) {
    ++counters_.send_errors;
    return;
  }
  const std::int64_t left = std::max<std::int64_t>(0, burst_deadline_ns_ - monotonic_ns());
  const socketcan::SendResult r = output_.sock.send_with_retry(frame, std::chrono::nanoseconds(left));
  switch (r.status) {
    case socketcan::SendStatus::kSent: ++counters_.frames_out; return;
    case socketcan::SendStatus::kWouldBlock: {
      ++counters_.frames_dropped;
      const double now = monotonic_s();
      if (now - last_drop_log_ >= kErrorLogPeriodS) {
        last_drop_log_ = now;
        log_.warn("{}: transmit queue full ({}) for {} ms: output frame dropped ({} so far)",
                  output_.iface, std::strerror(r.errnum), kSendBudgetNs / 1'000'000,
                  counters_.frames_dropped);
      }
      return;
    }
    case socketcan::SendStatus::kError: {
      ++counters_.send_errors;
      const double now = monotonic_s();
      if (is_link_gone(r.errnum)) {
        mark_down(output_, r.errnum, now);
      } else if (now - output_.last_error_log >= kErrorLogPeriodS) {
        output_.last_error_log = now;
        log_.error("{}: send: {} (frame {:08X}, {} bytes{}); {} send errors so far", output_.iface,
                   std::strerror(r.errnum), frame.id, frame.len,
                   frame.fd && !output_.sock.fd_capable() ? ", CAN FD on a classic interface" : "",
                   counters_.send_errors);
      }
      return;
    }
  }
}

void Live::send_burst(std::span<const can::Frame> frames) noexcept {
  if (!output_.up) {
    counters_.send_errors += frames.size();
    return;
  }
  // One sendmmsg for the output's frames (in a guest, or on a busy core, the system calls are
  // most of the daemon's cost); the frame the kernel refused and those after it go through
  // send(), with its retry budget, its drop and error counts and its link-down handling.
  const socketcan::SendManyResult r = output_.sock.send_many(frames);
  counters_.frames_out += r.sent;
  if (r.sent == frames.size()) return;
  begin_burst();
  for (std::size_t i = r.sent; i < frames.size(); ++i) send(frames[i]);
}

void Live::error_frame(Port& p, const can::Frame& f, double now) {
  ++counters_.error_frames;
  const std::uint32_t cls = f.id;
  std::string what;
  if (cls & CAN_ERR_BUSOFF) {
    ++counters_.bus_off;
    what += " bus-off";
  }
  if (cls & CAN_ERR_CRTL) {
    ++counters_.controller;
    const std::uint8_t d = f.len > 1 ? f.data[1] : 0;
    what += " controller-problem";
    if (d & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW)) what += "(overflow)";
    if (d & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) what += "(error-passive)";
    if (d & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) what += "(warning)";
  }
  if (cls & CAN_ERR_RESTARTED) {
    ++counters_.restarted;
    what += " restarted";
  }
  if (cls & CAN_ERR_TX_TIMEOUT) what += " tx-timeout";
  if (cls & CAN_ERR_PROT) what += " protocol-violation";
  if (cls & CAN_ERR_TRX) what += " transceiver";
  if (cls & CAN_ERR_ACK) what += " no-ack";
  if (cls & CAN_ERR_BUSERROR) what += " bus-error";
  if (cls & (CAN_ERR_BUSOFF | CAN_ERR_RESTARTED)) engine_->abandon_partial_payloads();
  // The first error frame is logged at once, then at most one line per kErrorLogPeriodS: the
  // frames in between are summarised (a bus that goes bus-off 1000 times logs a few lines).
  if (now - p.last_error_frame_log >= kErrorLogPeriodS) {
    p.last_error_frame_log = now;
    log_.warn("{}: error frame:{} (class 0x{:03X}); {} error frames so far ({} bus-off, {} "
              "controller, {} restarts){}",
              p.iface, what, cls, counters_.error_frames, counters_.bus_off, counters_.controller,
              counters_.restarted,
              p.unlogged_errors > 0 ? fmt::format(", {} not logged since the last line", p.unlogged_errors)
                                    : std::string());
    p.unlogged_errors = 0;
  } else {
    ++p.unlogged_errors;
  }
}

void Live::summarise_errors(Port& p, double now) {
  if (p.unlogged_errors == 0 || now - p.last_error_frame_log < kErrorLogPeriodS) return;
  p.last_error_frame_log = now;
  log_.warn("{}: {} more error frame(s) in the last {} s; {} so far ({} bus-off, {} controller, "
            "{} restarts)",
            p.iface, p.unlogged_errors, kErrorLogPeriodS, counters_.error_frames, counters_.bus_off,
            counters_.controller, counters_.restarted);
  p.unlogged_errors = 0;
}

bool Live::read_port(std::size_t index) {
  Port& p = inputs_[index];
  for (int b = 0; b < kMaxBatchesPerWake && p.up; ++b) {
    const socketcan::ReceiveResult r = p.sock.receive(batch_);
    const double now = monotonic_s();
    if (r.errnum != 0) {
      if (is_link_gone(r.errnum)) {
        mark_down(p, r.errnum, now);
        // Down and up again before we looked: reopen at once instead of at the next probe.
        check_links(now);
      } else if (now - p.last_error_log >= kErrorLogPeriodS) {
        p.last_error_log = now;
        log_.error("{}: receive: {}", p.iface, std::strerror(r.errnum));
      }
      return false;
    }
    for (std::size_t i = 0; i < r.count; ++i) {
      const can::Frame& f = batch_[i].frame;
      if (f.error) {
        error_frame(p, f, now);
      } else {
        engine_->on_frame(f, now);
      }
    }
    collect_overflow(p, now, false);
    if (r.count < batch_.size()) return false;
  }
  return p.up;  // the batch limit, not an empty queue, ended this turn
}

void Live::drain_inputs() {
  // At the stop, frames already queued are processed, not dropped unread: every frame sent
  // before SIGTERM is counted (used, rejected or lost). Bounded: a flooded bus cannot keep the
  // daemon from stopping.
  constexpr int kMaxTurns = 256;  // x 16 batches x 64 frames
  for (std::size_t i = 0; i < inputs_.size(); ++i) {
    for (int turn = 0; turn < kMaxTurns && read_port(i); ++turn) {
    }
  }
}

}  // namespace gyroless::live
