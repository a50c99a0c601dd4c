#!/usr/bin/env bash
# A scripted operator's run on the live stack (issue 23, item 3): for --minutes M (default 10),
# in realtime, with `stress-ng --cpu 2` beside it (unless --no-stress): tracks, offsets, law
# switches, park and unpark, estop and reset, slews, one after another as lmtctl sends them.
# Afterwards it counts, from the daemons' logs, the stalls the machine produced (the plant's
# watchdog trips, the controller's own stalls and recoveries), the drive's envelope trips
# (OVERSPEED, OVERACCEL, end-stops; target 0), the faults latched that no operator caused
# (soft-limit brakes, state jumps, illegal transitions; target 0), the safety chain's escalation
# latches on their own (the plant's watchdog escalations, the controller's stall_fault: a host
# that holds the controller past the 50 ms watchdog too often), and each command's final answer.
#
#   deploy/operator_run.sh [--domain N] [--run-dir DIR] [--minutes M] [--separate|--colocate] [--no-stress]
# (co-located, stack.sh's default, unless --separate)
# Exit 0 when no envelope trip and no unexplained latched fault was seen, 1 otherwise, 2 on bad
# usage. Every process it starts (the stack, stress-ng) is stopped on exit, by pid.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
bin="${LMT_BIN:-$repo/build/release/bin}"
domain=170
run_dir=""
minutes=10
layout=()
stress=1
usage() { sed -n 2,13p "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
while [ $# -gt 0 ]; do
  case "$1" in
    --domain) domain="${2:?}"; shift 2 ;;
    --run-dir) run_dir="${2:?}"; shift 2 ;;
    --minutes) minutes="${2:?}"; shift 2 ;;
    --colocate | --separate) layout=("$1"); shift ;;
    --no-stress) stress=0; shift ;;
    *) echo "operator_run.sh: unknown argument '$1'" >&2; usage ;;
  esac
done
[[ "$minutes" =~ ^[0-9]+$ ]] && [ "$minutes" -ge 1 ] && [ "$minutes" -le 600 ] ||
  { echo "operator_run.sh: --minutes must be an integer in 1..600, got '$minutes'" >&2; exit 2; }
[ -n "$run_dir" ] || run_dir="$(mktemp -d)"
export LMT_BIN="$bin"
stress_pid=""
cleanup() {
  [ -n "$stress_pid" ] && kill -TERM "$stress_pid" 2>/dev/null || true
  "$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir" >/dev/null 2>&1 || true
}
trap cleanup EXIT

"$repo/deploy/stack.sh" up --domain "$domain" --run-dir "$run_dir" ${layout[@]+"${layout[@]}"}
if [ "$stress" = 1 ]; then
  stress-ng --cpu 2 --timeout "$((minutes * 60 + 60))s" >/dev/null 2>&1 &
  stress_pid=$!
fi
ctl() { "$bin/lmtctl" --domain "$domain" "$@"; }
declare -A answers=()
run() {  # one operator command; its exit status counted (0 done, 2 refused/failed, 3 no answer in time)
  local st=0
  ctl "$@" >/dev/null 2>>"$run_dir/operator.err" || st=$?
  local name="$1"
  [ "$name" = --timeout ] && name="$3"  # the command word, after lmtctl's --timeout S
  run_status "$name" "$st" "$*"
}
run_status() {  # command word, exit status, the command line
  answers["$1:$2"]=$(( ${answers["$1:$2"]:-0} + 1 ))
  echo "$(date -u +%H:%M:%S) $3 -> $2" >>"$run_dir/operator.log"
}
end=$((SECONDS + minutes * 60))
laws=(tida-pbc idc nbc-stsm tida-pbc-i idc-i nbc-stsm-d)  # the paper's three and the integral laws
nl=${#laws[@]}
# Bright stars spread in right ascension: each round tracks the next one that is up now (a star
# below the altitude limit is refused by the ephemeris, and is skipped, not counted).
stars=(Regulus Arcturus Spica Capella Vega Altair Deneb Fomalhaut Alpheratz Hamal Aldebaran Betelgeuse Sirius
       Procyon Pollux Antares)
track_up() {  # track the first star from index $1 on that is up; its answer counted as any command's
  local n=${#stars[@]} j err
  for ((j = 0; j < n; j++)); do
    err=$(ctl --timeout 60 track --star "${stars[($1 + j) % n]}" --duration 600 2>&1 >/dev/null) && {
      run_status track 0 "track --star ${stars[($1 + j) % n]}"; return; }
    local st=$?
    case "$err" in *"below the altitude limit"*) continue ;; esac
    echo "$err" >>"$run_dir/operator.err"
    run_status track "$st" "track --star ${stars[($1 + j) % n]}"
    return
  done
  echo "operator run: no star of the list is up" >>"$run_dir/operator.err"
}
i=0
while [ "$SECONDS" -lt "$end" ]; do
  law="${laws[i % nl]}"
  track_up "$i"
  run --timeout 90 wait on-target
  run offset --daz $((i % 7 * 10)) --dalt -$((i % 5 * 10))
  run controller "$law"
  sleep 2
  run offset --daz 0 --dalt 0
  run --timeout 90 park
  run controller "${laws[(i + 1) % nl]}"
  run unpark
  run --timeout 60 slew --az $((90 + i % 4 * 20)) --alt $((30 + i % 3 * 15))
  run estop
  run controller "${laws[(i + 2) % nl]}"
  run reset
  run --timeout 60 slew --az $((100 + i % 4 * 20)) --alt $((35 + i % 3 * 15))
  run stop
  i=$((i + 1))
done
run stop
sleep 1

# The figures, from the logs of this run.
logs="$run_dir/logs"
count() { cat "$logs"/*.log 2>/dev/null | grep -c -E "$1" || true; }
echo "operator run: $minutes min, $i rounds, domain $domain, $([ "${layout[*]:-}" = --separate ] && echo "separate processes" || echo "co-located"), stress $( [ "$stress" = 1 ] && echo 'stress-ng --cpu 2' || echo none)"
echo "  answers (command:exit status -> count):"
for k in $(printf '%s\n' "${!answers[@]}" | sort); do echo "    $k ${answers[$k]}"; done
# The plant logs each interlock event ("interlock at step K: CODE", never rate-limited); the
# controller each Event it publishes ("event CODE: text"; a burst beyond 3 is summed in one).
trips=$(count 'interlock at step [0-9]+: (overaccel|overspeed|end_stop)')
watchdog=$(count 'interlock at step [0-9]+: watchdog')
recovered=$(count 'event recovered: ')
own=$(count 'event controller_stalled: ')
plant_own=$(count 'own stall: the step thread ran ')
escalated=$(count 'event watchdog: escalated: ')
stall_fault=$(count 'event stall_fault: ')
soft=$(count 'event soft_limit: soft limit: ')
jump=$(count 'event state_jump: ')
illegal=$(count 'event illegal_transition: ')
echo "  stalls: plant watchdog trips $watchdog, controller recoveries $recovered, controller's own stalls $own, plant's own stalls $plant_own"
echo "  envelope trips (target 0): $trips"
echo "  latched faults no operator caused (target 0): soft-limit brakes $soft, state jumps $jump, illegal transitions $illegal"
echo "  escalation latches of the safety chain (counted on their own): the plant's watchdog escalations $escalated, the controller's stall_fault $stall_fault"
[ "$trips" = 0 ] && [ "$soft" = 0 ] && [ "$jump" = 0 ] && [ "$illegal" = 0 ]
