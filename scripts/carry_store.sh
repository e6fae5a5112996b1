#!/usr/bin/env bash
# Run a long, resumable barleydem command so that a stop loses nothing:
#   scripts/carry_store.sh PACK STORE [MINUTES] -- COMMAND ...
# unpacks PACK (a `barleydem store pack` archive) into the run store STORE when PACK exists, runs
# COMMAND (which resumes from STORE: finished runs are read back, never run again), packs STORE into
# PACK (records only) every MINUTES (default 10) while it runs, and once more when it ends. Commit
# PACK at a stop; the next session (or machine) reruns the same line and goes on where it stopped.
set -uo pipefail
. "$(dirname "$0")/carry_lib.sh"
carry_args "PACK STORE [MINUTES] -- COMMAND ..." "$@"
pack=$1; store=$2; shift $cmd_start
BARLEYDEM=${BARLEYDEM:-barleydem}
if [ -f "$pack" ]; then
  $BARLEYDEM store unpack "$pack" "$store" || exit $?
fi
mkdir -p "$store"
do_pack() { [ -d "$store" ] && $BARLEYDEM store pack "$store" --out "$pack" --records-only >&2; }
carry_run "$@"
