#!/usr/bin/env bash
# deploy/stack.sh as an operator uses it: up --separate (realtime, its own domain), status, a
# command through lmtctl, down -- and afterwards none of the processes it started is left. Then
# the same as deployed by default, co-located (the plant and both controllers in one process,
# lmt-drive; domain 186), whose recorder is then killed: stack.sh status and lmtctl status say
# the run is not recorded. Then the default secured (domain 187): lmt-drive authenticates as its
# one identity, drive, and an operator's lmtctl takes it as the owner of the axis commands.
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

st=0
"$repo/deploy/stack.sh" up --separate --colocate --domain "$domain" --run-dir "$run_dir" 2>/dev/null || st=$?
[ "$st" = 2 ] || { echo "--separate with --colocate: exit $st, not 2"; exit 1; }
"$repo/deploy/stack.sh" up --separate --domain "$domain" --run-dir "$run_dir" --start 2023-03-02T04:00:00Z
pids=$(cat "$run_dir"/pids/*.pid)
[ "$(echo "$pids" | wc -w)" -eq 5 ] || { echo "expected 5 pid files"; exit 1; }
"$repo/deploy/stack.sh" status --domain "$domain" --run-dir "$run_dir"
# The recorder rotates and retains by default, and its health is in the status.
tr '\0' ' ' <"/proc/$(cat "$run_dir/pids/lmt-telemetry.pid")/cmdline" | grep -q -- "--rotate-mb 1024 --keep-gib 50 --min-free-mb 1024" ||
  { echo "lmt-telemetry was not given the default rotation and retention"; exit 1; }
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
"$repo/deploy/stack.sh" up --domain "$domain" --run-dir "$run_dir" --start 2023-03-02T04:00:00Z \
  --rotate-mb 64 --keep-gib 2 --min-free-mb 0
names=$(cd "$run_dir/pids" && echo *.pid)
[ "$names" = "lmt-drive.pid lmt-ephemeris.pid lmt-telemetry.pid" ] || { echo "default (co-located): pid files $names"; exit 1; }
pids=$(cat "$run_dir"/pids/*.pid)
"$repo/deploy/stack.sh" status --domain "$domain" --run-dir "$run_dir"
"$bin/lmtctl" --domain "$domain" track --star Regulus
"$bin/lmtctl" --domain "$domain" --timeout 90 wait on-target || { echo "--colocate: not on target"; exit 1; }
"$bin/lmtctl" --domain "$domain" --json status | grep -q '"mode":"TRACKING"' || { echo "--colocate: not tracking"; exit 1; }
"$bin/lmtctl" --domain "$domain" --json status | grep -q '"recording":"RECORDING"' || { echo "--colocate: not recording"; exit 1; }
# The recorder dies: stack.sh status says the run is not recorded (exit 5), and so does lmtctl.
rec_pid=$(cat "$run_dir/pids/lmt-telemetry.pid")
tr '\0' ' ' <"/proc/$rec_pid/cmdline" | grep -q -- "--rotate-mb 64 --keep-gib 2 --min-free-mb 0" ||
  { echo "--colocate: --rotate-mb/--keep-gib/--min-free-mb not passed to lmt-telemetry"; exit 1; }
kill -KILL "$rec_pid"
st=0
out="$("$repo/deploy/stack.sh" status --colocate --domain "$domain" --run-dir "$run_dir")" || st=$?
echo "$out"
[ "$st" = 5 ] && echo "$out" | grep -q "THE RUN IS NOT BEING RECORDED" || { echo "status did not notice the dead recorder (exit $st)"; exit 1; }
# lmt-ephemeris outlives the recorder and says it fell silent (recorder_silent, 3 s after its last
# health): a new lmtctl shows SILENT, never NONE.
silent=0
for _ in $(seq 1 40); do
  "$bin/lmtctl" --domain "$domain" --json status | grep -q '"recording":"SILENT"' && { silent=1; break; }
  sleep 0.25
done
[ "$silent" = 1 ] || { echo "lmtctl does not say the dead recorder is SILENT"; exit 1; }
"$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir"
for p in $pids; do
  state=$(awk '{print $3}' "/proc/$p/stat" 2>/dev/null || echo gone)
  if [ "$state" != gone ] && [ "$state" != Z ]; then echo "--colocate: process $p still running after down"; exit 1; fi
done
grep -q "lmt-axis-controller stopped after" "$run_dir/logs/lmt-drive.log" ||
  { echo "--colocate: lmt-drive's controller did not stop in order"; exit 1; }
# After a clean down: "stopped cleanly", exit 4 (not 3, a crash; not 5, not recorded).
st=0
out="$("$repo/deploy/stack.sh" status --domain "$domain" --run-dir "$run_dir")" || st=$?
echo "$out"
[ "$st" = 4 ] && echo "$out" | grep -q "stopped cleanly" || { echo "status after down: exit $st"; exit 1; }

# Secured by default co-located: one process, one identity (drive), which an operator's lmtctl
# takes as the owner of the axis controller's commands; an observer may not command it.
domain=187
rm -rf "$run_dir"
run_dir="$(mktemp -d)"
"$repo/deploy/stack.sh" up --secure --domain "$domain" --run-dir "$run_dir" --start 2023-03-02T04:00:00Z --without lmt-telemetry
names=$(cd "$run_dir/pids" && echo *.pid)
[ "$names" = "lmt-drive.pid lmt-ephemeris.pid" ] || { echo "--secure: pid files $names"; exit 1; }
grep -q "DDS Security: identity 'drive'" "$run_dir/logs/lmt-drive.log" || { echo "--secure: lmt-drive is not 'drive'"; exit 1; }
ks="$run_dir/keystore"
"$bin/lmtctl" --keystore "$ks" --identity operator --domain "$domain" --timeout 30 controller idc ||
  { echo "--secure: the operator's command to the drive failed"; exit 1; }
"$bin/lmtctl" --keystore "$ks" --identity observer --domain "$domain" --json status | grep -q '"mode":"IDLE"' ||
  { echo "--secure: the observer does not read the drive's status"; exit 1; }
st=0
"$bin/lmtctl" --keystore "$ks" --identity observer --domain "$domain" --timeout 5 controller nbc-stsm 2>/dev/null || st=$?
[ "$st" = 2 ] || { echo "--secure: an observer's command: exit $st, not 2"; exit 1; }
"$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir"
echo "stack.sh: up --separate, status, track, down, the run's record; the same co-located (the default), a dead" \
  "recorder noticed; secured co-located as drive: ok"
