# The shared part of scripts/carry_store.sh and scripts/carry_stores.sh (sourced, not run).
# carry_args "$@": after the two positional arguments, [MINUTES] and "--"; sets minutes and cmd_start
# (how many arguments to shift before the command), or exits 2 with a usage line.
carry_args() {
  local usage=$1; shift
  if [ $# -lt 4 ]; then echo "usage: $0 $usage" >&2; exit 2; fi
  minutes=10; cmd_start=2
  if [ "$3" != "--" ]; then minutes=$3; cmd_start=3; fi
  if [ "${@:$((cmd_start + 1)):1}" != "--" ]; then echo "$0: expected -- before the command" >&2; exit 2; fi
  cmd_start=$((cmd_start + 1))
  case $minutes in ''|*[!0-9]*) echo "$0: MINUTES must be a whole number, got '$minutes'" >&2; exit 2;; esac
}
# carry_run COMMAND ...: runs COMMAND with do_pack (defined by the caller) every $minutes minutes
# while it runs and once when it ends; exits with the command's status.
carry_run() {
  # the loop's sleep runs in the background so that TERM reaches the loop at once, and its trap ends
  # the sleep too (a sleep left behind would hold the loop's output open)
  ( trap 'kill $nap 2>/dev/null; exit 0' TERM
    while :; do sleep $((minutes * 60)) & nap=$!; wait $nap; do_pack; done ) &
  local loop=$!
  "$@"
  local rc=$?
  kill "$loop" 2>/dev/null
  wait "$loop" 2>/dev/null
  do_pack
  exit $rc
}
