#!/bin/sh
# CTest systemd_journal_stream (label integration): what `systemctl status` and journalctl
# get from gyrolessd on a bad configuration. With $JOURNAL_STREAM naming its stderr (as
# systemd sets it), every line is "<N>message" with the syslog priority and no timestamp, the
# errors are priority 3 and name FILE:LINE, and the exit status is 78. With a stale
# JOURNAL_STREAM (another file) the terminal format comes back.
# Usage: journal_stream.sh GYROLESSD
set -eu
daemon=$1
tmp=$(mktemp -d "${TMPDIR:-/tmp}/gyroless-journal-XXXXXX")
trap 'rm -rf "$tmp"' EXIT
fail() { echo "journal_stream: FAIL: $*" >&2; echo "---- stderr ----" >&2; cat "$tmp/err" >&2; exit 1; }

cat >"$tmp/bad.toml" <<'TOML'
[estimator]
method = "gls"
fusion = "information"
max_iteratons = 8
TOML

: >"$tmp/err"
stream=$(stat -c '%d:%i' "$tmp/err")
rc=0
JOURNAL_STREAM=$stream "$daemon" --config "$tmp/bad.toml" 2>>"$tmp/err" || rc=$?
[ "$rc" -eq 78 ] || fail "exit status $rc, expected 78 (EX_CONFIG)"
[ -s "$tmp/err" ] || fail "nothing logged"
if grep -vE '^<[0-7]>' "$tmp/err" >&2; then fail "lines without a <N> priority prefix (above)"; fi
if grep -E '^<[0-7]>[0-9]{4}-[0-9]{2}-[0-9]{2}T' "$tmp/err" >&2; then
  fail "a timestamp in the journal format (the journal adds its own)"
fi
grep -qE "^<3>$tmp/bad.toml:4:[0-9]+: estimator.max_iteratons: " "$tmp/err" ||
  fail "no priority-3 line naming $tmp/bad.toml:4 and the unknown key"
echo "journal_stream: journal format: $(wc -l <"$tmp/err") lines, errors at <3>, exit 78"

# Stale: JOURNAL_STREAM names another file (stderr was redirected after systemd set it).
: >"$tmp/other"
: >"$tmp/err"
rc=0
JOURNAL_STREAM=$(stat -c '%d:%i' "$tmp/other") "$daemon" --config "$tmp/bad.toml" 2>>"$tmp/err" || rc=$?
[ "$rc" -eq 78 ] || fail "stale stream: exit status $rc, expected 78"
if grep -E '^<[0-7]>' "$tmp/err" >&2; then fail "stale JOURNAL_STREAM: <N> prefixes written"; fi
grep -qE '^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9:.]+ gyrolessd \[.*error.*\] ' "$tmp/err" ||
  fail "stale JOURNAL_STREAM: not the time-stamped terminal format"
echo "journal_stream: OK"
