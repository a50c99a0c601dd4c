#!/usr/bin/env bash
# deploy/stack.sh with a fleet (issue 15): `up --mounts lmt1,lmt2` on its own domain (83), lmt2 with
# its own config, co-located as deployed by default (one lmt-drive and one ephemeris per mount); lmtctl status --all sees both, a slew of one leaves the other as it was; down
# leaves none of the processes; the one record holds both mounts. Bad --mounts / --mount-config
# are refused (exit 2) and start nothing.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
bin="$1"
domain=83
run_dir="$(mktemp -d)"
export LMT_BIN="$bin"
cleanup() {
  "$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir" >/dev/null 2>&1 || true
  rm -rf "$run_dir"
}
trap cleanup EXIT
fail() { echo "fleet_stack_sh: $*" >&2; exit 1; }

# Refusals: exit 2, nothing started.
for bad in "--mounts lmt1,,lmt2" "--mounts lmt1,lmt1" "--mounts lmt1,a/b" "--mounts lmt1 --mount-config lmt9=/tmp" \
  "--mounts lmt1 --mount-config lmt1" "--mounts lmt1 --mount-config lmt1=/nonexistent"; do
  st=0
  # shellcheck disable=SC2086
  "$repo/deploy/stack.sh" up --domain "$domain" --run-dir "$run_dir" $bad 2>"$run_dir/err" || st=$?
  [ "$st" -eq 2 ] || fail "'up $bad' exited $st, not 2"
  grep -q -- "--mount" "$run_dir/err" || fail "'up $bad': the message names no flag: $(cat "$run_dir/err")"
done
[ -z "$(ls "$run_dir/pids" 2>/dev/null)" ] || fail "a refused 'up' left pid files"

# lmt2's config: another site.
cfg2="$run_dir/config-lmt2"
cp -r "$repo/deploy/config" "$cfg2"
sed -i 's/"longitude_deg": -101.951965/"longitude_deg": -98.951965/' "$cfg2/site.json"
grep -q -- '-98.951965' "$cfg2/site.json" || fail "could not edit lmt2's site"

"$repo/deploy/stack.sh" up --domain "$domain" --run-dir "$run_dir" --mounts lmt1,lmt2 --mount-config "lmt2=$cfg2"
n=$(ls "$run_dir"/pids/*.pid | wc -l)
[ "$n" -eq 5 ] || fail "expected 5 pid files (one recorder, lmt-drive and lmt-ephemeris per mount), found $n"
for d in lmt-drive lmt-ephemeris; do
  for m in lmt1 lmt2; do
    [ -f "$run_dir/pids/$d@$m.pid" ] || fail "no pid file for $d@$m"
    tr '\0' ' ' <"/proc/$(cat "$run_dir/pids/$d@$m.pid")/cmdline" | grep -q -- "--mount-id $m " || fail "$d@$m lacks --mount-id $m"
  done
done
for d in lmt-ephemeris lmt-drive; do
  tr '\0' ' ' <"/proc/$(cat "$run_dir/pids/$d@lmt2.pid")/cmdline" | grep -q -- "--config-dir $cfg2" ||
    fail "$d@lmt2 does not run with lmt2's config"
done
"$repo/deploy/stack.sh" status --domain "$domain" --run-dir "$run_dir" | tee "$run_dir/status.txt"
[ "$(grep -c ' running  pid' "$run_dir/status.txt")" -eq 5 ] || fail "status does not show 5 running instances"

all="$("$bin/lmtctl" --domain "$domain" --json status --all)"
echo "$all" | grep -q '"count":2' || fail "status --all does not show 2 mounts: $all"
"$bin/lmtctl" --domain "$domain" status --all

"$bin/lmtctl" --domain "$domain" --mount-id lmt2 --timeout 30 slew --az 30 --alt 50 || fail "lmt2 did not slew"
sleep 1
"$bin/lmtctl" --domain "$domain" --mount-id lmt2 --json status | grep -q '"mode":"HOLDING"' || fail "lmt2 does not hold after its slew"
"$bin/lmtctl" --domain "$domain" --mount-id lmt1 --json status | grep -q '"mode":"IDLE"' || fail "lmt1 moved on lmt2's slew"

pids=$(cat "$run_dir"/pids/*.pid)
"$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir"
for p in $pids; do
  state=$(awk '{print $3}' "/proc/$p/stat" 2>/dev/null || echo gone)
  if [ "$state" != gone ] && [ "$state" != Z ]; then fail "process $p still running after down"; fi
done
dbs=("$run_dir"/telemetry/*.db)
[ "${#dbs[@]}" -eq 1 ] && [ -f "${dbs[0]}" ] || fail "expected one record in $run_dir/telemetry"
mounts=$("$bin/lmt-telemetry" export --db "${dbs[0]}" --topic ControllerStatus --format csv | cut -d, -f1 | sort -u | grep -c '^lmt[12]$')
[ "$mounts" -eq 2 ] || fail "the record holds $mounts of the 2 mounts' status"

# --fleet-ephemeris: every mount's ephemeris in one process (lmt-run), each answering for its mount.
st=0
"$repo/deploy/stack.sh" up --domain "$domain" --run-dir "$run_dir" --fleet-ephemeris 2>"$run_dir/err" || st=$?
[ "$st" -eq 2 ] && grep -q -- "--fleet-ephemeris: only with --mounts" "$run_dir/err" ||
  fail "'up --fleet-ephemeris' without --mounts exited $st: $(cat "$run_dir/err")"
"$repo/deploy/stack.sh" up --domain "$domain" --run-dir "$run_dir" --mounts lmt1,lmt2 --fleet-ephemeris
n=$(ls "$run_dir"/pids/*.pid | wc -l)
[ "$n" -eq 4 ] || fail "--fleet-ephemeris: expected 4 pid files (recorder, two drives, the fleet's ephemeris), found $n"
fleet="$(tr '\0' ' ' <"/proc/$(cat "$run_dir/pids/lmt-ephemeris@fleet.pid")/cmdline")"
for m in lmt1 lmt2; do
  echo "$fleet" | grep -q -- "--mount-id $m " || fail "the fleet's ephemeris has no part for $m: $fleet"
  ok=0
  for _ in $(seq 50); do
    "$bin/lmtctl" --domain "$domain" --mount-id "$m" --json status | grep -q '"sky":{' && { ok=1; break; }
    sleep 0.2
  done
  [ "$ok" = 1 ] || fail "--fleet-ephemeris: no SkyReadout of $m (its ephemeris part)"
done
pids=$(cat "$run_dir"/pids/*.pid)
"$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir"
for p in $pids; do
  state=$(awk '{print $3}' "/proc/$p/stat" 2>/dev/null || echo gone)
  if [ "$state" != gone ] && [ "$state" != Z ]; then fail "--fleet-ephemeris: process $p still running after down"; fi
done
echo "fleet_stack_sh: up --mounts, status --all, a slew of one mount, down, one record of both, --fleet-ephemeris: ok"
