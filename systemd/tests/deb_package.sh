#!/bin/sh
# CTest systemd_deb_package (label packaging): `cpack -G DEB` builds gyroless_<version>_<arch>.deb
# whose control says Package: gyroless with computed Depends, whose conffiles list
# /etc/gyroless/example.toml, and whose file list has the programs, the unit, the example
# config and the docs at the paths docs/systemd.md gives.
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
set -- "$tmp"/out/gyroless_*.deb
[ -f "$1" ] || { ls -la "$tmp/out" >&2; fail "no gyroless_*.deb produced"; }
deb=$1
echo "deb_package: $(basename "$deb"), $(stat -c %s "$deb") bytes"

dpkg-deb -f "$deb" Package | grep -qx gyroless || fail "Package is not gyroless"
depends=$(dpkg-deb -f "$deb" Depends)
echo "deb_package: Depends: $depends"
echo "$depends" | grep -q 'libc6' || fail "Depends was not computed (no libc6)"
dpkg-deb -f "$deb" Maintainer | grep -q . || fail "no Maintainer"
dpkg-deb -f "$deb" Description | grep -q . || fail "no Description"
dpkg-deb -e "$deb" "$tmp/control"
grep -qx /etc/gyroless/example.toml "$tmp/control/conffiles" || fail "example.toml is not a conffile"
for s in postinst prerm postrm; do [ -x "$tmp/control/$s" ] || fail "no executable $s"; done

dpkg-deb -c "$deb" | awk '{print $NF}' | sed 's|^\./|/|' >"$tmp/files"
for f in /usr/bin/gyrolessd /usr/bin/gyroless-hil '/usr/lib/systemd/system/gyrolessd@.service' \
         /etc/gyroless/example.toml /usr/share/doc/gyroless/systemd.md \
         /usr/share/doc/gyroless/copyright /usr/share/doc/gyroless/examples/realtime.conf; do
  grep -qxF "$f" "$tmp/files" || fail "$f is not in the package"
done
[ "$have_cal" = 0 ] || grep -qx /usr/bin/gyroless-cal "$tmp/files" || fail "gyroless-cal missing"
if grep -E '^/usr/(local|etc)/|^/tmp/|^/work/' "$tmp/files" >&2; then fail "paths outside the Debian layout"; fi
dpkg-deb --fsys-tarfile "$deb" | tar -xO './usr/lib/systemd/system/gyrolessd@.service' |
  grep -qx 'ExecStart=/usr/bin/gyrolessd --config /etc/gyroless/%i.toml' ||
  fail "the packaged unit does not run /usr/bin/gyrolessd on /etc/gyroless/%i.toml"
echo "deb_package: OK ($(wc -l <"$tmp/files") entries)"
