#!/usr/bin/env bash
# Fails on a Markdown heading repeated within one file: two headings with the same text (at any
# level, # ... ######) give GitHub anchors that collide, and usually mean a section was pasted
# twice (docs/hil.md once held its replay / fault / run / study / tests sections twice).
#
#   check_headings.sh [ROOT]          every ROOT/docs/*.md and ROOT/README.md (ROOT defaults
#                                     to the repository this script is in)
#   check_headings.sh FILE.md ...     just these files
#
# Only ATX headings count (up to 3 spaces, 1-6 '#', then a space or the end of the line), and
# none inside fenced code blocks (``` or ~~~). The text is compared after trimming, dropping a
# closing '#' sequence and collapsing runs of blanks. Prints
#   FILE:LINE: duplicated heading "X" (first at LINE)
# for each repeat. Exit 0 no repeat, 1 a repeat, 2 usage / a file cannot be read.
set -euo pipefail

files=()
if [ $# -eq 0 ] || { [ $# -eq 1 ] && [ -d "$1" ]; }; then
  root=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}
  [ -d "$root/docs" ] || { echo "check_headings: $root/docs: no such directory" >&2; exit 2; }
  cd "$root"   # messages name docs/X.md and README.md
  shopt -s nullglob
  files=(docs/*.md)
  [ -f README.md ] && files+=(README.md)
  [ ${#files[@]} -gt 0 ] || { echo "check_headings: no Markdown files under $root/docs" >&2; exit 2; }
else
  files=("$@")
fi

status=0
for f in "${files[@]}"; do
  if [ ! -f "$f" ] || [ ! -r "$f" ]; then
    echo "check_headings: $f: cannot read" >&2
    exit 2
  fi
  # awk (POSIX: Debian's mawk is enough) prints one line per repeated heading.
  out=$(awk -v file="$f" '
    function trim(s) { sub(/^[ \t]+/, "", s); sub(/[ \t]+$/, "", s); return s }
    {
      line = $0
      sub(/\r$/, "", line)
      # Fences: up to 3 spaces, then 3+ backticks or tildes; closed by the same character,
      # at least as many times, and nothing else on the line.
      if (match(line, /^ ? ? ?(```+|~~~+)/)) {
        fence = trim(substr(line, 1, RLENGTH))
        ch = substr(fence, 1, 1)
        if (!in_fence) {
          if (ch == "~" || index(substr(line, RLENGTH + 1), "`") == 0) {
            in_fence = 1; fence_ch = ch; fence_len = length(fence)
          }
          next
        }
        if (ch == fence_ch && length(fence) >= fence_len && trim(substr(line, RLENGTH + 1)) == "") {
          in_fence = 0
        }
        next
      }
      if (in_fence) next
      if (!match(line, /^ ? ? ?#+/)) next
      hashes = trim(substr(line, 1, RLENGTH))
      if (length(hashes) > 6) next
      rest = substr(line, RLENGTH + 1)
      if (rest != "" && rest !~ /^[ \t]/) next      # "#include", "#5": not a heading
      text = trim(rest)
      if (text ~ /^#+$/) text = ""                   # "## ##": an empty heading
      sub(/[ \t]+#+$/, "", text)                     # closing sequence: "## Title ##"
      gsub(/[ \t]+/, " ", text)
      if (text in first) {
        printf "%s:%d: duplicated heading \"%s\" (first at %d)\n", file, NR, text, first[text]
      } else {
        first[text] = NR
      }
    }
  ' "$f")
  if [ -n "$out" ]; then
    printf '%s\n' "$out"
    status=1
  fi
done
exit "$status"
