#!/usr/bin/env bash
# deploy/stack.sh as an operator uses it: up (realtime, its own domain), status, a command through
# lmtctl, down -- and afterwards none of the processes it started is left. Then the same with
# --colocate (the plant and both controllers in one process, lmt-drive; domain 186).
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
bin="$1"
domain=126
run_dir="$(mktemp -d)"
export LMT_BIN="$bin"
cleanup() {
  "$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir" >/dev/null 2>&1 || true
  rm -rf "$run_dir"
}
trap cleanup EXIT

"$repo/deploy/stack.sh" up --domain "$domain" --run-dir "$run_dir" --start 2023-03-02T04:00:00Z
pids=$(cat "$run_dir"/pids/*.pid)
[ "$(echo "$pids" | wc -w)" -eq 5 ] || { echo "expected 5 pid files"; exit 1; }
"$repo/deploy/stack.sh" status --domain "$domain" --run-dir "$run_dir"
"$bin/lmtctl" --domain "$domain" track --star Regulus
"$bin/lmtctl" --domain "$domain" --timeout 90 wait on-target || { echo "not on target"; exit 1; }
"$bin/lmtctl" --domain "$domain" --json status | grep -q '"mode":"TRACKING"' || { echo "not tracking"; exit 1; }
if "$repo/deploy/stack.sh" up --domain "$domain" --run-dir "$run_dir" 2>/dev/null; then
  echo "a second 'up' in the same run dir was accepted"; exit 1
fi
"$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir"
for p in $pids; do  # gone, or a zombie waiting for its reaper (it no longer runs)
  state=$(awk '{print $3}' "/proc/$p/stat" 2>/dev/null || echo gone)
  if [ "$state" != gone ] && [ "$state" != Z ]; then echo "process $p still running after down"; exit 1; fi
done
# The recorder held the run: one file under telemetry/, intact, with the states and the track.
dbs=("$run_dir"/telemetry/*.db)
[ "${#dbs[@]}" -eq 1 ] && [ -f "${dbs[0]}" ] || { echo "expected one record in $run_dir/telemetry"; exit 1; }
info="$("$bin/lmt-telemetry" info --db "${dbs[0]}")"
echo "$info" | grep -q '"integrity": "ok"' || { echo "record not intact: $info"; exit 1; }
states=$("$bin/lmt-telemetry" export --db "${dbs[0]}" --topic AxisState --format csv | wc -l)
[ "$states" -gt 500 ] || { echo "only $states AxisState rows recorded"; exit 1; }
# grep reads the whole export (not -q): under pipefail, an early exit would fail the exporter with SIGPIPE.
"$bin/lmt-telemetry" export --db "${dbs[0]}" --topic ControllerStatus --format jsonl | grep '"mode":"MODE_TRACKING"' >/dev/null ||
  { echo "no TRACKING status recorded"; exit 1; }
"$bin/lmt-telemetry" export --db "${dbs[0]}" --topic OperatorCommand --format csv | grep ',track,' >/dev/null ||
  { echo "the track command was not recorded"; exit 1; }

domain=186
rm -rf "$run_dir"
run_dir="$(mktemp -d)"
"$repo/deploy/stack.sh" up --colocate --domain "$domain" --run-dir "$run_dir" --start 2023-03-02T04:00:00Z
names=$(cd "$run_dir/pids" && echo *.pid)
[ "$names" = "lmt-drive.pid lmt-ephemeris.pid lmt-telemetry.pid" ] || { echo "--colocate: pid files $names"; exit 1; }
pids=$(cat "$run_dir"/pids/*.pid)
"$repo/deploy/stack.sh" status --colocate --domain "$domain" --run-dir "$run_dir"
"$bin/lmtctl" --domain "$domain" track --star Regulus
"$bin/lmtctl" --domain "$domain" --timeout 90 wait on-target || { echo "--colocate: not on target"; exit 1; }
"$bin/lmtctl" --domain "$domain" --json status | grep -q '"mode":"TRACKING"' || { echo "--colocate: not tracking"; exit 1; }
"$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir"
for p in $pids; do
  state=$(awk '{print $3}' "/proc/$p/stat" 2>/dev/null || echo gone)
  if [ "$state" != gone ] && [ "$state" != Z ]; then echo "--colocate: process $p still running after down"; exit 1; fi
done
grep -q "lmt-axis-controller stopped after" "$run_dir/logs/lmt-drive.log" ||
  { echo "--colocate: lmt-drive's controller did not stop in order"; exit 1; }
echo "stack.sh: up, status, track, down, the run's record; the same co-located: ok"
