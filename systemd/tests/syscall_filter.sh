#!/usr/bin/env bash
# CTest systemd_syscall_filter (label hil): does the unit's sandbox fit the real daemon?
# Runs gyrolessd in live mode on vcan0 (hil/vm/with-vcan) under strace, with simulated sample
# frames played in (canplayer), a SIGHUP reload and a SIGTERM stop, then checks on the host that
#   * every system call it made is allowed by the unit's
#     SystemCallFilter=@system-service ~@privileged @resources (expanded by this machine's
#     systemd-analyze syscall-filter), and
#   * every socket it created is one of the unit's RestrictAddressFamilies= (read from
#     systemd/gyrolessd@.service.in: AF_CAN AF_UNIX).
# A call outside the filter would fail with EPERM under systemd (SystemCallErrorNumber=EPERM).
# Usage: syscall_filter.sh GYROLESSD GYROLESS_HIL WORK_DIR   (WORK_DIR not under /tmp)
# Exit 77 (skipped) without strace or systemd-analyze.
set -euo pipefail
daemon=$1 hil=$2 work=$3
here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/../.." && pwd)
command -v strace >/dev/null || { echo "strace not installed: skipped"; exit 77; }
command -v systemd-analyze >/dev/null || { echo "systemd-analyze not installed: skipped"; exit 77; }
rm -rf "$work" && mkdir -p "$work" && cd "$work"

"$hil" -q simulate --scenario rocket --clusters 2 --duration 0.2 \
    --adc-bits 16 --sensitivity-v-per-g 0.0125 --out sim

"$src/hil/vm/with-vcan" --timeout 600 -- bash -c '
  set -u
  # LeakSanitizer stops the world with ptrace at exit, which fails under strace (the sanitizer
  # build then aborts with 134); leaks are checked by every other test of that build.
  ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0" \
    strace -f -qq -o trace.txt "$0" --config sim/config.toml > daemon.log 2>&1 & tracer=$!
  for i in $(seq 300); do grep -q "live:" daemon.log 2>/dev/null && break; sleep 0.1; done
  pid=$(pgrep -P $tracer)   # signals go to the daemon, not to strace
  canplayer -I sim/samples.log
  sleep 1
  kill -HUP $pid; sleep 2
  kill -TERM $pid; wait $tracer; echo "exit $?" > exit.txt' "$daemon"

grep -E "SIGHUP|reload|SIGTERM|stopping" daemon.log | head -5
grep -q "reloaded\|SIGHUP" daemon.log || { echo "FAIL: the daemon did not see the SIGHUP"; exit 1; }
grep -qx 'exit 0' exit.txt || { echo "FAIL: gyrolessd under strace: $(cat exit.txt)"; exit 1; }

/usr/bin/python3 - trace.txt "$src/systemd/gyrolessd@.service.in" <<'PY'
import re, subprocess, sys
out = subprocess.run(["systemd-analyze", "syscall-filter"], capture_output=True, text=True,
                     check=True).stdout
groups, cur = {}, None
for line in out.splitlines():
    if line.startswith("@"):
        cur = line.strip(); groups[cur] = []
    elif cur and line.strip() and not line.strip().startswith("#"):
        groups[cur].append(line.strip())
def expand(name):
    if not name.startswith("@"):
        return {name}
    s = set()
    for m in groups.get(name, []):
        s |= expand(m)
    return s
allowed = expand("@system-service") - expand("@privileged") - expand("@resources")
used, families = {}, set()
call = re.compile(r"^\d+\s+(?:<\.\.\. )?([a-z_0-9]+)[( ]")
for line in open(sys.argv[1]):
    m = call.match(line)
    if m:
        used[m.group(1)] = used.get(m.group(1), 0) + 1
    f = re.search(r"\bsocket\((AF_[A-Z0-9]+|PF_[A-Z0-9]+)", line)
    if f:
        families.add(f.group(1).replace("PF_", "AF_"))
used.pop("exit", None)  # strace's "+++ exited" bookkeeping is not a call
bad = sorted(n for n in used if n not in allowed)
print("syscall_filter: %d distinct system calls, %d calls traced" % (len(used), sum(used.values())))
print("syscall_filter: socket families: %s" % " ".join(sorted(families)))
ok = True
if bad:
    ok = False
    print("FAIL: outside SystemCallFilter=@system-service ~@privileged @resources: %s"
          % ", ".join("%s (%d)" % (n, used[n]) for n in bad))
restricted = set()
for line in open(sys.argv[2]):
    if line.startswith("RestrictAddressFamilies="):
        restricted |= set(line.split("=", 1)[1].split())
print("syscall_filter: the unit allows %s" % " ".join(sorted(restricted)))
extra = families - restricted
if extra:
    ok = False
    print("FAIL: socket families outside RestrictAddressFamilies=: %s" % " ".join(sorted(extra)))
if "AF_CAN" not in families:
    ok = False
    print("FAIL: no AF_CAN socket traced: the trace does not cover the live mode")
if not {"recvmmsg", "recvmsg", "read"} & set(used) or not {"sendmsg", "sendmmsg", "write", "sendto"} & set(used):
    ok = False
    print("FAIL: no receive/send calls traced")
sys.exit(0 if ok else 1)
PY
echo "syscall_filter: OK"
