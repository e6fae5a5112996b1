#!/usr/bin/env bash
# scripts/carry_store.sh for a command that writes several campaigns, each with its own run store
# (e.g. benchmarks/rigid_twins.py: twin-1/truth/runs, twin-1/cal/runs, ...):
#   scripts/carry_stores.sh PACKDIR ROOT [MINUTES] -- COMMAND ...
# unpacks every PACKDIR/<name>.tar.gz into ROOT/<path>/runs (<name> is <path> with "/" written "+"),
# runs COMMAND, packs every ROOT/**/runs (records only) into PACKDIR/<name>.tar.gz every MINUTES
# (default 10) while it runs and once more when it ends. Commit PACKDIR at a stop; the next session
# reruns the same line and each campaign goes on where it stopped.
set -uo pipefail
. "$(dirname "$0")/carry_lib.sh"
carry_args "PACKDIR ROOT [MINUTES] -- COMMAND ..." "$@"
packdir=$1; root=$2; shift $cmd_start
BARLEYDEM=${BARLEYDEM:-barleydem}
mkdir -p "$packdir" "$root"
for pack in "$packdir"/*.tar.gz; do
  [ -f "$pack" ] || continue
  name=$(basename "$pack" .tar.gz)
  case $name in *..*|.*|*[!A-Za-z0-9._+-]*) echo "$0: $pack: not a pack name this script writes" >&2; exit 2;; esac
  $BARLEYDEM store unpack "$pack" "$root/${name//+//}/runs" || exit $?
done
do_pack() {
  find "$root" -type d -name runs -prune -print 2>/dev/null | while read -r store; do
    rel=${store#"$root"/}
    rel=${rel%/runs}
    [ "$rel" = "$store" ] && continue
    $BARLEYDEM store pack "$store" --out "$packdir/${rel//\//+}.tar.gz" --records-only >&2
  done
}
carry_run "$@"
