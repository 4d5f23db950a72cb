#!/bin/sh
# CTest systemd_deb_package (label packaging): `cpack -G DEB` builds two packages (docs/systemd.md):
# gyroless_<version>_<arch>.deb, the daemon, its unit, sysctl drop-in, conffiles and docs, whose
# computed Depends hold no calibration library (Ceres, LAPACK, ...), and gyroless-tools, with
# gyroless-cal and gyroless-hil. Then its maintainer scripts run against a scratch root: no
# restart on a first install, try-restart on an upgrade unless /etc/default/gyroless says no,
# and purge (only purge) removes the instances' enablement links.
# Usage: deb_package.sh BUILD_DIR HAVE_CAL(0|1)      Exit 77 (skipped) without dpkg-deb.
set -eu
build=$1
have_cal=$2
command -v dpkg-deb >/dev/null || { echo "dpkg-deb not installed: skipped"; exit 77; }
command -v dpkg-shlibdeps >/dev/null || { echo "dpkg-shlibdeps (dpkg-dev) not installed: skipped"; exit 77; }
tmp=$(mktemp -d "${TMPDIR:-/tmp}/gyroless-deb-XXXXXX")
trap 'rm -rf "$tmp"' EXIT
fail() { echo "deb_package: FAIL: $*" >&2; exit 1; }

(cd "$build" && cpack -G DEB -B "$tmp/out" --config "$build/CPackConfig.cmake") >"$tmp/cpack.log" 2>&1 ||
  { cat "$tmp/cpack.log" >&2; fail "cpack -G DEB failed"; }
one() {  # one PATTERN: the single .deb matching it
  set -- "$tmp"/out/$1
  [ $# -eq 1 ] && [ -f "$1" ] || { ls -la "$tmp/out" >&2; fail "no single $1 produced"; }
  echo "$1"
}
deb=$(one 'gyroless_*.deb')
tools=$(one 'gyroless-tools_*.deb')
echo "deb_package: $(basename "$deb"), $(stat -c %s "$deb") bytes; $(basename "$tools"), $(stat -c %s "$tools") bytes"

# The daemon package: only what a flight computer needs.
dpkg-deb -f "$deb" Package | grep -qx gyroless || fail "Package is not gyroless"
depends=$(dpkg-deb -f "$deb" Depends)
echo "deb_package: gyroless Depends: $depends"
echo "$depends" | grep -q 'libc6' || fail "Depends was not computed (no libc6)"
for lib in libtomlplusplus libspdlog libfmt libstdc++; do
  echo "$depends" | grep -q "$lib" || fail "gyroless does not depend on $lib"
done
if echo "$depends" | grep -E -q 'ceres|atlas|cholmod|spqr|glog|lapack|blas'; then
  fail "gyroless (the daemon) depends on the calibration's libraries: $depends"
fi
dpkg-deb -f "$deb" Maintainer | grep -q . || fail "no Maintainer"
dpkg-deb -f "$deb" Description | head -1 | grep -q 'daemon' || fail "no daemon synopsis"
dpkg-deb -e "$deb" "$tmp/control"
grep -qx /etc/gyroless/example.toml "$tmp/control/conffiles" || fail "example.toml is not a conffile"
grep -qx /etc/default/gyroless "$tmp/control/conffiles" || fail "/etc/default/gyroless is not a conffile"
for s in postinst prerm postrm; do [ -x "$tmp/control/$s" ] || fail "no executable $s"; done

dpkg-deb -c "$deb" | awk '{print $NF}' | sed 's|^\./|/|' >"$tmp/files"
for f in /usr/bin/gyrolessd '/usr/lib/systemd/system/gyrolessd@.service' \
         /usr/lib/sysctl.d/60-gyroless.conf /etc/gyroless/example.toml /etc/default/gyroless \
         /usr/share/doc/gyroless/systemd.md /usr/share/doc/gyroless/copyright \
         /usr/share/doc/gyroless/examples/realtime.conf; do
  grep -qxF "$f" "$tmp/files" || fail "$f is not in the gyroless package"
done
for f in /usr/bin/gyroless-cal /usr/bin/gyroless-hil; do
  if grep -qxF "$f" "$tmp/files"; then fail "$f is in the daemon package"; fi
done
if grep -E '^/usr/(local|etc)/|^/tmp/|^/work/' "$tmp/files" >&2; then fail "paths outside the Debian layout"; fi
dpkg-deb --fsys-tarfile "$deb" | tar -xO './usr/lib/systemd/system/gyrolessd@.service' |
  grep -qx 'ExecStart=/usr/bin/gyrolessd --config /etc/gyroless/%i.toml' ||
  fail "the packaged unit does not run /usr/bin/gyrolessd on /etc/gyroless/%i.toml"

# The tools package: the ground side, with the calibration's libraries.
dpkg-deb -f "$tools" Package | grep -qx gyroless-tools || fail "Package is not gyroless-tools"
tdepends=$(dpkg-deb -f "$tools" Depends)
echo "deb_package: gyroless-tools Depends: $tdepends"
[ "$have_cal" = 0 ] || echo "$tdepends" | grep -q 'libgoogle-glog\|libcholmod\|libatlas\|liblapack' ||
  fail "gyroless-tools does not depend on the calibration's libraries"
dpkg-deb -c "$tools" | awk '{print $NF}' | sed 's|^\./|/|' >"$tmp/tfiles"
grep -qxF /usr/bin/gyroless-hil "$tmp/tfiles" || fail "gyroless-hil is not in gyroless-tools"
[ "$have_cal" = 0 ] || grep -qxF /usr/bin/gyroless-cal "$tmp/tfiles" || fail "gyroless-cal missing"
grep -qxF /usr/share/doc/gyroless-tools/copyright "$tmp/tfiles" || fail "gyroless-tools has no copyright"
if grep -qxF /usr/bin/gyrolessd "$tmp/tfiles"; then fail "gyrolessd is in gyroless-tools"; fi

# The maintainer scripts, run against a scratch root (DPKG_ROOT, as dpkg --root sets it) with a
# stand-in systemctl that records its calls.
root="$tmp/root"
mkdir -p "$root/run/systemd/system" "$root/etc/default" "$root/bin" \
         "$root/etc/systemd/system/multi-user.target.wants"
cat >"$root/bin/systemctl" <<'SH'
#!/bin/sh
echo "$*" >>"$DPKG_ROOT/systemctl.log"
case "$*" in *list-units*) echo "gyrolessd@main.service loaded active running x"; esac
exit 0
SH
chmod +x "$root/bin/systemctl"
run_script() { DPKG_ROOT="$root" PATH="$root/bin:$PATH" sh "$tmp/control/$1" "$2" ${3:+"$3"} 2>>"$root/stderr"; }
: >"$root/systemctl.log"
run_script postinst configure                         # a first install: nothing restarted
grep -q try-restart "$root/systemctl.log" && fail "postinst restarted instances on a first install"
echo GYROLESS_RESTART_ON_UPGRADE=yes >"$root/etc/default/gyroless"
run_script postinst configure 0.0.9                   # an upgrade: restarted
grep -q "try-restart gyrolessd@\*.service" "$root/systemctl.log" || fail "postinst did not try-restart on upgrade"
: >"$root/systemctl.log"
echo GYROLESS_RESTART_ON_UPGRADE=no >"$root/etc/default/gyroless"
run_script postinst configure 0.0.9                   # an upgrade before a flight: left alone
grep -q try-restart "$root/systemctl.log" && fail "postinst restarted instances with GYROLESS_RESTART_ON_UPGRADE=no"
grep -q "1 running gyrolessd@ instance(s) keep the old binary" "$root/stderr" ||
  fail "postinst did not say which instances keep the old binary"
ln -s /usr/lib/systemd/system/gyrolessd@.service "$root/etc/systemd/system/multi-user.target.wants/gyrolessd@main.service"
ln -s /usr/lib/systemd/system/other.service "$root/etc/systemd/system/multi-user.target.wants/other.service"
run_script postrm remove
[ -L "$root/etc/systemd/system/multi-user.target.wants/gyrolessd@main.service" ] ||
  fail "postrm remove dropped the enablement (only purge may)"
run_script postrm purge
[ -e "$root/etc/systemd/system/multi-user.target.wants/gyrolessd@main.service" ] &&
  fail "postrm purge left the gyrolessd@main enablement link"
[ -L "$root/etc/systemd/system/multi-user.target.wants/other.service" ] ||
  fail "postrm purge removed another unit's link"
echo "deb_package: OK ($(wc -l <"$tmp/files") + $(wc -l <"$tmp/tfiles") entries; maintainer scripts checked)"
