#!/usr/bin/python3
"""systemd's side of Type=notify and WatchdogSec=, played against the real gyrolessd.

Runs on a real SocketCAN stack (hil/vm/with-vcan): binds an AF_UNIX datagram socket in the
abstract namespace, starts `gyrolessd --config CONFIG` with NOTIFY_SOCKET and WATCHDOG_USEC
pointing at it, exactly as systemd would, and checks:

  normal run     READY=1 arrives, and when it does the daemon's CAN receive filters are
                 already registered on the interface (/proc/net/can/rcvlist_*); STATUS= lines
                 arrive; WATCHDOG=1 comes every half WATCHDOG_USEC (median of the intervals
                 within 0.4 .. 0.6 of it) and never with a gap of a whole WATCHDOG_USEC (that
                 would get the service killed); SIGTERM gives STOPPING=1 and exit status 0.
  stalled loop   with --test-stall-after S the pings continue until about S and then stop:
                 no ping for 3 whole periods while the process is still alive, which is what
                 makes systemd kill and restart a stuck daemon.
  foreign pid    WATCHDOG_PID naming another process: READY=1 but no pings.

Usage: notify_watchdog.py GYROLESSD CONFIG.toml [INTERFACE]
Environment (optional): GYROLESS_NOTIFY_WATCHDOG_USEC (default 2000000),
GYROLESS_NOTIFY_STALL_S (default 4), GYROLESS_NOTIFY_READY_TIMEOUT_S (default 60).
Exit status 0 when every check passed, 1 otherwise; the daemon's log is printed on failure.
"""

import glob
import os
import re
import select
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time

WATCHDOG_USEC = int(os.environ.get("GYROLESS_NOTIFY_WATCHDOG_USEC", "2000000"))
W = WATCHDOG_USEC / 1e6
STALL_S = float(os.environ.get("GYROLESS_NOTIFY_STALL_S", "4"))
READY_TIMEOUT_S = float(os.environ.get("GYROLESS_NOTIFY_READY_TIMEOUT_S", "60"))

failures = []


def check(ok, what):
    print(("  ok    " if ok else "  FAIL  ") + what, flush=True)
    if not ok:
        failures.append(what)
    return ok


def can_receivers(iface):
    """Receive-list entries registered on iface (every CAN_RAW filter of every socket)."""
    files = glob.glob("/proc/net/can/rcvlist_*")
    if not files:
        return None
    pattern = re.compile(r"^\s+" + re.escape(iface) + r"\s+[0-9A-Fa-f]+\s")
    count = 0
    for name in files:
        with open(name) as f:
            count += sum(1 for line in f if pattern.match(line))
    return count


class Daemon:
    """gyrolessd with its own notify socket; messages are (monotonic time, {field: value})."""

    def __init__(self, exe, config, extra_args=(), extra_env=None, tag="run"):
        self.name = "gyroless-notify-%d-%s" % (os.getpid(), tag)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind("\0" + self.name)
        env = {k: v for k, v in os.environ.items()
               if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "JOURNAL_STREAM")}
        env["NOTIFY_SOCKET"] = "@" + self.name
        env["WATCHDOG_USEC"] = str(WATCHDOG_USEC)
        env.update(extra_env or {})
        self.log = tempfile.TemporaryFile(mode="w+")
        self.messages = []
        self.start = time.monotonic()
        self.proc = subprocess.Popen([exe, "--config", config, *extra_args], env=env,
                                     stdin=subprocess.DEVNULL, stdout=self.log,
                                     stderr=subprocess.STDOUT)

    def pump(self, until, stop=None):
        """Collects messages until the monotonic time `until`, or until stop(msg) is true
        (returns that message), or the process exits (returns None)."""
        while True:
            left = until - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([self.sock], [], [], min(left, 0.05))
            if ready:
                data = self.sock.recv(4096)
                now = time.monotonic()
                fields = {}
                for line in data.decode("utf-8", "replace").split("\n"):
                    key, _, value = line.partition("=")
                    fields[key] = value
                msg = (now, fields)
                self.messages.append(msg)
                if stop is not None and stop(msg):
                    return msg
            elif self.proc.poll() is not None:
                return None

    def times(self, key):
        return [t for t, f in self.messages if key in f]

    def statuses(self):
        return [f["STATUS"] for _, f in self.messages if "STATUS" in f]

    def finish(self, sig=signal.SIGTERM, timeout=15.0):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self.pump(time.monotonic() + 0.2)  # what was sent on the way out
        return rc

    def dump_log(self):
        self.log.seek(0)
        text = self.log.read()
        print("---- gyrolessd output (%s) ----\n%s---- end ----" % (self.name, text[-6000:]))

    def close(self):
        self.sock.close()
        self.log.close()


def wait_ready(d, iface):
    """Waits for READY=1; returns (latency s, receivers when READY arrived) or None."""
    msg = d.pump(time.monotonic() + READY_TIMEOUT_S, stop=lambda m: m[1].get("READY") == "1")
    if msg is None:
        return None
    return msg[0] - d.start, can_receivers(iface)


def ping_stats(pings, t0):
    """Intervals between consecutive pings, the first measured from t0 (READY)."""
    points = [t0] + pings
    gaps = [b - a for a, b in zip(points, points[1:])]
    return gaps


def run_normal(exe, config, iface):
    print("normal run: WATCHDOG_USEC=%d" % WATCHDOG_USEC, flush=True)
    before = can_receivers(iface)
    if not check(before is not None, "/proc/net/can/rcvlist_* exist (can check the bind)"):
        return
    d = Daemon(exe, config, tag="normal")
    n_fail = len(failures)
    try:
        r = wait_ready(d, iface)
        if not check(r is not None, "READY=1 within %.0f s" % READY_TIMEOUT_S):
            return
        latency, at_ready = r
        t_ready = d.times("READY")[0]
        print("  READY=1 after %.3f s; CAN receive filters on %s: %d before start, %d at READY"
              % (latency, iface, before, at_ready))
        check(at_ready > before, "the daemon's CAN sockets were bound when READY=1 arrived")
        d.pump(t_ready + 3.2 * W)
        pings = [t for t in d.times("WATCHDOG") if t > t_ready]
        gaps = ping_stats(pings, t_ready)
        if check(len(pings) >= 4, "%d WATCHDOG=1 pings in %.1f s after READY (>= 4)"
                 % (len(pings), 3.2 * W)):
            med = statistics.median(gaps[1:])
            print("  ping intervals: median %.3f s = %.2f x WATCHDOG_USEC, max %.3f s = %.2f x"
                  % (med, med / W, max(gaps), max(gaps) / W))
            check(0.4 * W <= med <= 0.6 * W, "median ping interval is half WATCHDOG_USEC (0.4..0.6)")
            check(max(gaps) < W, "no gap between pings reaches WATCHDOG_USEC")
        statuses = d.statuses()
        print("  STATUS lines: %s" % statuses[:5])
        check(len(statuses) >= 1 and all(s for s in statuses), "non-empty STATUS= lines arrive")
        check(d.proc.poll() is None, "the daemon is still running")
        rc = d.finish(signal.SIGTERM)
        check("1" in [f.get("STOPPING") for _, f in d.messages], "SIGTERM: STOPPING=1 arrives")
        check(rc == 0, "SIGTERM: exit status 0 (got %s)" % rc)
    finally:
        d.finish(signal.SIGKILL)
        if len(failures) > n_fail:
            d.dump_log()
        d.close()


def run_stall(exe, config, iface):
    print("stalled loop: --test-stall-after %g, WATCHDOG_USEC=%d" % (STALL_S, WATCHDOG_USEC),
          flush=True)
    d = Daemon(exe, config, extra_args=["--test-stall-after", "%g" % STALL_S], tag="stall")
    n_fail = len(failures)
    try:
        r = wait_ready(d, iface)
        if not check(r is not None, "READY=1 within %.0f s" % READY_TIMEOUT_S):
            return
        t_ready = d.times("READY")[0]
        # The stall begins STALL_S after the start (or after READY, if the daemon counts from
        # there); watch 4 more periods after the later of the two.
        end = t_ready + STALL_S + 4 * W
        d.pump(end)
        pings = d.times("WATCHDOG")
        if not check(len(pings) >= 2, "%d pings before the stall (>= 2)" % len(pings)):
            return
        last = pings[-1]
        quiet = end - last
        print("  READY at %.3f s, %d pings, last at %.3f s after start, then silence for %.3f s"
              % (t_ready - d.start, len(pings), last - d.start, quiet))
        check(last - d.start >= STALL_S - W,
              "pings continued until the stall (last ping >= STALL_S - WATCHDOG_USEC)")
        check(quiet >= 3 * W, "no ping for 3 x WATCHDOG_USEC after the stall")
        check(d.proc.poll() is None, "the stalled daemon is still alive (systemd would kill it)")
    finally:
        d.finish(signal.SIGKILL)
        if len(failures) > n_fail:
            d.dump_log()
        d.close()


def run_foreign_pid(exe, config, iface):
    print("WATCHDOG_PID=1 (another process)", flush=True)
    d = Daemon(exe, config, extra_env={"WATCHDOG_PID": "1"}, tag="foreign")
    n_fail = len(failures)
    try:
        r = wait_ready(d, iface)
        if not check(r is not None, "READY=1 within %.0f s" % READY_TIMEOUT_S):
            return
        t_ready = d.times("READY")[0]
        d.pump(t_ready + 1.5 * W)
        check(not d.times("WATCHDOG"), "no WATCHDOG=1 in 1.5 x WATCHDOG_USEC")
        rc = d.finish(signal.SIGTERM)
        check(rc == 0, "SIGTERM: exit status 0 (got %s)" % rc)
    finally:
        d.finish(signal.SIGKILL)
        if len(failures) > n_fail:
            d.dump_log()
        d.close()


def main():
    if len(sys.argv) not in (3, 4):
        print(__doc__, file=sys.stderr)
        return 2
    exe, config = sys.argv[1], sys.argv[2]
    iface = sys.argv[3] if len(sys.argv) == 4 else "vcan0"
    run_normal(exe, config, iface)
    run_stall(exe, config, iface)
    run_foreign_pid(exe, config, iface)
    if failures:
        print("notify_watchdog: %d check(s) failed" % len(failures))
        return 1
    print("notify_watchdog: OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
