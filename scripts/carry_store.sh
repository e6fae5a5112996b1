#!/usr/bin/env bash
# Run a long, resumable barleydem command so that a stop loses nothing:
#   scripts/carry_store.sh PACK STORE [MINUTES] -- COMMAND ...
# unpacks PACK (a `barleydem store pack` archive) into the run store STORE when PACK exists, runs
# COMMAND (which resumes from STORE: finished runs are read back, never run again), packs STORE into
# PACK (records only) every MINUTES (default 10) while it runs, and once more when it ends. Commit
# PACK at a stop; the next session (or machine) reruns the same line and goes on where it stopped.
set -uo pipefail
if [ $# -lt 4 ]; then
  echo "usage: $0 PACK STORE [MINUTES] -- COMMAND ..." >&2; exit 2
fi
pack=$1; store=$2; shift 2
minutes=10
if [ "$1" != "--" ]; then minutes=$1; shift; fi
if [ "${1:-}" != "--" ]; then echo "$0: expected -- before the command" >&2; exit 2; fi
shift
case $minutes in ''|*[!0-9]*) echo "$0: MINUTES must be a whole number, got '$minutes'" >&2; exit 2;; esac
BARLEYDEM=${BARLEYDEM:-barleydem}
if [ -f "$pack" ]; then
  $BARLEYDEM store unpack "$pack" "$store" || exit $?
fi
mkdir -p "$store"
do_pack() { [ -d "$store" ] && $BARLEYDEM store pack "$store" --out "$pack" --records-only >&2; }
# the loop's sleep runs in the background so that TERM reaches the loop at once, and its trap ends
# the sleep too (a sleep left behind would hold the loop's output open)
( trap 'kill $nap 2>/dev/null; exit 0' TERM
  while :; do sleep $((minutes * 60)) & nap=$!; wait $nap; do_pack; done ) &
loop=$!
"$@"
rc=$?
kill "$loop" 2>/dev/null
wait "$loop" 2>/dev/null
do_pack
exit $rc
