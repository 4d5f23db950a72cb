#!/bin/sh
# CTest systemd_install_tree (label packaging): `cmake --install` into a temporary DESTDIR with
# prefix /usr, the layout of the .deb, must produce exactly the expected files, and the unit
# must name the installed paths. Then a self-contained prefix (no DESTDIR) must keep the
# configuration inside the prefix and say so in the unit.
# Usage: install_tree.sh CMAKE BUILD_DIR HAVE_CAL(0|1)
set -eu
cmake=$1
build=$2
have_cal=$3
src=$(cd "$(dirname "$0")/../.." && pwd)
tmp=$(mktemp -d "${TMPDIR:-/tmp}/gyroless-install-XXXXXX")
trap 'rm -rf "$tmp"' EXIT
fail() { echo "install_tree: FAIL: $*" >&2; exit 1; }

# 1. The .deb layout: DESTDIR + /usr.
DESTDIR="$tmp/root" "$cmake" --install "$build" --prefix /usr >"$tmp/install.log" 2>&1 ||
  { cat "$tmp/install.log" >&2; fail "cmake --install failed"; }

{
  echo usr/bin/gyrolessd
  echo usr/bin/gyroless-hil
  [ "$have_cal" = 1 ] && echo usr/bin/gyroless-cal
  echo 'usr/lib/systemd/system/gyrolessd@.service'
  echo usr/lib/sysctl.d/60-gyroless.conf
  echo etc/gyroless/example.toml
  echo etc/default/gyroless
  echo usr/share/doc/gyroless-tools/copyright
  echo usr/share/doc/gyroless/README.md
  echo usr/share/doc/gyroless/copyright
  for d in "$src"/docs/*.md; do echo "usr/share/doc/gyroless/$(basename "$d")"; done
  echo usr/share/doc/gyroless/examples/example.toml
  echo usr/share/doc/gyroless/examples/realtime.conf
  echo usr/share/doc/gyroless/examples/gyroless.toml
} | LC_ALL=C sort >"$tmp/expected"
(cd "$tmp/root" && find . -type f -o -type l) | sed 's|^\./||' | LC_ALL=C sort >"$tmp/actual"
if ! diff -u "$tmp/expected" "$tmp/actual" >"$tmp/diff"; then
  cat "$tmp/diff" >&2
  fail "installed files differ from the expected list (- missing, + unexpected)"
fi
echo "install_tree: $(wc -l <"$tmp/actual") files, as expected"

unit="$tmp/root/usr/lib/systemd/system/gyrolessd@.service"
grep -qx 'ExecStart=/usr/bin/gyrolessd --config /etc/gyroless/%i.toml' "$unit" ||
  fail "unit ExecStart does not name /usr/bin/gyrolessd and /etc/gyroless/%i.toml"
grep -qx 'ReadOnlyPaths=-/etc/gyroless' "$unit" || fail "unit ReadOnlyPaths is not -/etc/gyroless"
grep -qx 'Documentation=file:/usr/share/doc/gyroless/systemd.md' "$unit" ||
  fail "unit Documentation= is not the installed docs/systemd.md"
[ -f "$tmp/root/usr/share/doc/gyroless/systemd.md" ] || fail "docs/systemd.md not installed"
if grep -n '@[A-Z_]*@' "$unit" >&2; then fail "unsubstituted @VARIABLE@ in the unit"; fi
for exe in gyrolessd gyroless-hil; do
  [ -x "$tmp/root/usr/bin/$exe" ] || fail "$exe is not executable"
done
"$tmp/root/usr/bin/gyrolessd" --version >/dev/null || fail "installed gyrolessd --version failed"
cmp -s "$src/systemd/example.toml" "$tmp/root/etc/gyroless/example.toml" ||
  fail "etc/gyroless/example.toml is not systemd/example.toml"

# 2. A self-contained prefix: everything, the configuration included, stays under it.
"$cmake" --install "$build" --prefix "$tmp/stage" >"$tmp/install2.log" 2>&1 ||
  { cat "$tmp/install2.log" >&2; fail "cmake --install --prefix failed"; }
unit2="$tmp/stage/lib/systemd/system/gyrolessd@.service"
grep -qx "ExecStart=$tmp/stage/bin/gyrolessd --config $tmp/stage/etc/gyroless/%i.toml" "$unit2" ||
  fail "prefix install: unit does not name $tmp/stage/bin and $tmp/stage/etc/gyroless"
[ -f "$tmp/stage/etc/gyroless/example.toml" ] || fail "prefix install: no etc/gyroless/example.toml"
[ -f "$tmp/stage/etc/default/gyroless" ] || fail "prefix install: no etc/default/gyroless"
[ ! -e "$tmp/root/usr/etc" ] || fail "a /usr/etc appeared in the .deb layout"
# 3. Each component alone: the daemon's files need no tool, the tools need no daemon files.
DESTDIR="$tmp/daemon" "$cmake" --install "$build" --prefix /usr --component daemon >/dev/null 2>&1 ||
  fail "cmake --install --component daemon failed"
DESTDIR="$tmp/tools" "$cmake" --install "$build" --prefix /usr --component tools >/dev/null 2>&1 ||
  fail "cmake --install --component tools failed"
[ -x "$tmp/daemon/usr/bin/gyrolessd" ] && [ ! -e "$tmp/daemon/usr/bin/gyroless-hil" ] ||
  fail "the daemon component is not gyrolessd without the tools"
[ -x "$tmp/tools/usr/bin/gyroless-hil" ] && [ ! -e "$tmp/tools/usr/bin/gyrolessd" ] ||
  fail "the tools component is not the tools without gyrolessd"
echo "install_tree: OK"
