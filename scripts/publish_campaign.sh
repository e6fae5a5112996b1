#!/usr/bin/env bash
# Copy a finished campaign's record, tables and report, without its run folders, for committing:
#   scripts/publish_campaign.sh CAMPAIGN DEST
# `barleydem report DEST` rewrites the same report from what is copied (the design CSVs carry the
# responses); the runs themselves travel as a store pack (`barleydem store pack`).
set -euo pipefail
if [ $# -ne 2 ]; then echo "usage: $0 CAMPAIGN DEST" >&2; exit 2; fi
src=$1; dest=$2
[ -f "$src/calibration.json" ] || { echo "$0: $src/calibration.json: not a finished campaign" >&2; exit 2; }
tmp=$(mktemp -d "${dest%/}.tmp.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
for f in calibration.json report.md results.csv scenario.toml scenario.json; do
  [ -f "$src/$f" ] && cp "$src/$f" "$tmp/"
done
for d in designs report; do
  [ -d "$src/$d" ] && cp -r "$src/$d" "$tmp/"
done
rm -rf "$dest"
mv "$tmp" "$dest"
trap - EXIT
echo "$dest"
