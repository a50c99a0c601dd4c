#!/usr/bin/env bash
# The main job. Installs what is missing and builds, then
#  1. reproduces the paper's experiment in one process (lmt-sim): Regulus for 4 h at 1 ms under
#     each of the three laws, the Table 2 comparison, the disturbance experiment, and the liquid
#     mirror spun up beside a 10-minute track;
#  2. runs the distributed system: starts the daemons (deploy/stack.sh, realtime, the plant and
#     both controllers co-located in lmt-drive as deployed by default, sim time from
#     the seed's instant 2023-03-02T04:00:00Z) with the web console (lmt-web on
#     127.0.0.1:$LMT_DEMO_WEB_PORT, default 8080, read-only; its URL is printed), tracks Regulus
#     through lmtctl, switches the control law twice while tracking, prints the status and the
#     errors, and stops the stack;
#  3. writes reports (lmt-report: metrics, gnuplot figures, report.md) of two telemetry records:
#     lmt-sim --db's of the 10-minute track with the mirror, and lmt-telemetry's of part 2.
# Results: out/regulus-2023-03-01/, out/regulus-disturbance/, out/regulus-mirror/, the reports in
# out/report/, logs and the distributed run's record (telemetry/) in run/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/setup.sh
cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build/release -j "$(nproc)" --target lmt-sim lmt-plant lmt-ephemeris lmt-axis-controller \
  lmt-mirror-controller lmt-drive lmtctl lmt-telemetry lmt-report lmt-web
bin=build/release/bin

echo "== 1. The paper's experiment in one process (lmt-sim) =="
"$bin/lmt-sim" --scenario deploy/scenarios/regulus-2023-03-01.json --out out/regulus-2023-03-01 --threads 1
"$bin/lmt-sim" --scenario deploy/scenarios/regulus-disturbance.json --out out/regulus-disturbance
# This one also records its run (lmt-sim never appends to a record: the previous one goes first).
rm -f out/regulus-mirror/tida-pbc.db out/regulus-mirror/tida-pbc.db-wal out/regulus-mirror/tida-pbc.db-shm
"$bin/lmt-sim" --scenario deploy/scenarios/regulus-mirror.json --out out/regulus-mirror --controller tida-pbc \
  --db out/regulus-mirror/tida-pbc.db

echo
echo "== 2. The distributed system: a real tracking run over DDS (loopback) =="
domain=${LMT_DEMO_DOMAIN:-7}
run_dir=run/demo
ctl() { "$bin/lmtctl" --domain "$domain" "$@"; }
web_port=${LMT_DEMO_WEB_PORT:-8080}
LMT_BIN="$PWD/$bin" deploy/stack.sh up --domain "$domain" --mode realtime --start 2023-03-02T04:00:00Z \
  --run-dir "$run_dir" --web "$web_port"
trap 'LMT_BIN="$PWD/$bin" deploy/stack.sh down --domain "$domain" --run-dir "$run_dir"' EXIT

echo "-- the web console (read-only) while the stack runs: http://127.0.0.1:$web_port/"
echo "   from another machine: ssh -L $web_port:127.0.0.1:$web_port $(hostname), then open that URL there"
ctl track --star Regulus --duration 3600
ctl --timeout 90 wait on-target
echo "-- on target with the default law:"
ctl status
for law in idc nbc-stsm; do
  ctl controller "$law"
  sleep 3
  echo "-- 3 s after switching to $law:"
  ctl --json status
done
echo "-- the liquid mirror: spin-up to f = 1.0 m started (the full spin-up takes ~3 min; lmt-sim above has its figures)"
# The command stays IN_PROGRESS until the mirror is READY; --no-wait returns at its ETA.
ctl --no-wait mirror focal-length 1.0
sleep 3
ctl status
echo "-- what the daemons did by themselves (Events):"
ctl events

echo
echo "== 3. Reports of the telemetry records (lmt-report) =="
# Stopped first: lmt-telemetry commits the rest of its record when it stops.
LMT_BIN="$PWD/$bin" deploy/stack.sh down --domain "$domain" --run-dir "$run_dir"
trap - EXIT
"$bin/lmt-report" --db out/regulus-mirror/tida-pbc.db --out out/report/regulus-mirror
# The newest record in the run's telemetry directory is this run's (stack.sh starts a new file per run).
record="$(ls -t "$run_dir"/telemetry/lmt-*.db 2>/dev/null | head -n 1 || true)"
if [ -n "$record" ]; then
  # A run of some 15 s: its steady part is taken from 10 s on (after the law switches' transients).
  "$bin/lmt-report" --db "$record" --out out/report/demo-stack --steady-from 10
else
  echo "demo: no lmt-telemetry record in $run_dir/telemetry/: no report of the distributed run" >&2
fi
echo
echo "Reports: out/report/regulus-mirror/report.md (batch, 10 min with the mirror)"
[ -n "$record" ] && echo "         out/report/demo-stack/report.md (distributed run, record $record)"
exit 0
