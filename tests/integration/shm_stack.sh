#!/usr/bin/env bash
# deploy/stack.sh up --shm (issue 26): the separate-process stack delivers between its processes
# through iceoryx's shared memory, not loopback UDP. In a network namespace of its own (its own lo,
# whose packet counters are this test's alone) and a mount namespace of its own (a private /tmp
# and /dev/shm: RouDi's sockets and memory, so it never meets another RouDi), twice on the same
# domain: --separate over loopback UDP, then --separate --shm. Each time the mount slews and
# holds, and lo's packets are counted over 3 s of the 1 kHz loop. With --shm, Cyclone's own trace
# shows the loop's writers on iceoryx, and lo carries less than a tenth of the UDP run's packets
# (what is left is discovery and the checks' lmtctl). down leaves no process, RouDi last.
# Writers iceoryx cannot carry (the commands' keep-all, TrackReference's 4096 for a late
# controller) reach their readers all the same (dds/qos.hpp, iceoryx_carries): the recorder has
# the slew's OperatorCommand and acks, and the lockstep stack with its ephemeris starts every time
# (before, it did not in 5 of 12 runs: the controller never had a TrackReference).
# Needs root (ip netns, unshare); every process it started is gone when it ends, and so is the
# namespace, also on failure.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
bin="$1"
ns="lmt-shm-$$"
if [ "${LMT_SHM_INNER:-}" != 1 ]; then
  command -v iox-roudi >/dev/null || { echo "shm_stack: iox-roudi is not installed (deploy/setup.sh)"; exit 1; }
  cleanup() {
    local p
    for p in $(ip netns pids "$ns" 2>/dev/null); do kill -KILL "$p" 2>/dev/null || true; done
    ip netns del "$ns" 2>/dev/null || true
  }
  trap cleanup EXIT
  ip netns add "$ns"
  ip netns exec "$ns" ip link set lo up
  LMT_SHM_INNER=1 ip netns exec "$ns" unshare --mount --propagation private "$0" "$@"
  exit $?
fi

# Inside: a private /tmp and /dev/shm, gone with this mount namespace.
mount -t tmpfs -o size=256m tmpfs /dev/shm
mount -t tmpfs -o size=256m tmpfs /tmp
export LMT_BIN="$bin"
domain=188
fail() { echo "shm_stack: $*" >&2; for f in /tmp/run-*/logs/*.log; do [ -f "$f" ] && { echo "---- $f" >&2; tail -n 12 "$f" >&2; }; done; exit 1; }
packets() { cat /sys/class/net/lo/statistics/tx_packets; }
rows() {  # rows RUN_DIR TOPIC: the rows of TOPIC in the run's recording
  "$bin/lmt-telemetry" info --db "$(ls "$1"/telemetry/*.db | head -n 1)" |
    python3 -c "import json, sys; print(json.load(sys.stdin)['rows'].get('$2', 0))"
}
# Cyclone's shared-memory trace of every process (its writers and readers on iceoryx).
cat >/tmp/trace.xml <<'XML'
<CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any"><Tracing><Category>shm</Category>
<OutputFile>/tmp/trace-${CYCLONEDDS_PID}.log</OutputFile></Tracing></Domain></CycloneDDS>
XML
export CYCLONEDDS_URI="file://$repo/deploy/cyclonedds.xml,file:///tmp/trace.xml"

run() {  # run NAME STACK_ARGS...: up, slew and hold, lo's packets/s over 3 s, down; prints the rate
  local name="$1" run_dir="/tmp/run-$1" pids p0 p1 state p
  shift
  "$repo/deploy/stack.sh" up "$@" --domain "$domain" --run-dir "$run_dir" --start 2023-03-02T04:00:00Z \
    --without lmt-ephemeris >&2 || fail "$name: up"
  pids=$(cat "$run_dir"/pids/*.pid)
  "$bin/lmtctl" --domain "$domain" --timeout 60 slew --az 2 --alt 10 >&2 || fail "$name: the slew"
  "$bin/lmtctl" --domain "$domain" --json status | grep -q '"mode":"HOLDING"' || fail "$name: not holding after its slew"
  p0=$(packets)
  sleep 3
  p1=$(packets)
  "$bin/lmtctl" --domain "$domain" --json status | grep -q '"mode":"HOLDING"' || fail "$name: not holding after 3 s"
  "$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir" >&2 || fail "$name: down"
  for t in OperatorCommand CommandAck; do
    [ "$(rows "$run_dir" "$t")" -ge 1 ] || fail "$name: the recorder has no $t row (the slew's)"
  done
  for p in $pids; do
    state=$(awk '{print $3}' "/proc/$p/stat" 2>/dev/null || echo gone)
    [ "$state" = gone ] || [ "$state" = Z ] || fail "$name: process $p still running after down"
  done
  echo $(((p1 - p0) / 3))
}

udp=$(run udp --separate)
echo "shm_stack: --separate over loopback UDP: lo carried $udp packets/s while the mount held"
rm -f /tmp/trace-*.log
shm=$(run shm --separate --shm)
echo "shm_stack: --separate --shm: lo carried $shm packets/s while the mount held"
ls /tmp/run-shm/pids/ 2>/dev/null | grep -q . && fail "--shm: pid files left after down"
grep -q "RouDi is ready for clients" /tmp/run-shm/logs/iox-roudi.log || fail "--shm: RouDi's log does not say it was ready"
for topic in AxisState AxisCommand; do
  grep -l "topic name will be DDS:Cyclone:$topic" /tmp/trace-*.log >/dev/null ||
    fail "--shm: Cyclone's trace shows no $topic writer or reader on iceoryx"
done
# The default, co-located drive: its loop never leaves the process, and its streams go to the
# recorder in batches of 10 writes (deploy/cyclonedds-batch.xml, service::Outlet): lo carries a
# fraction of what the separate processes send over UDP, and the recorder has every state.
colocated=$(run colocated)
steps=$(grep -o "lmt-plant stopped at step [0-9]*" /tmp/run-colocated/logs/lmt-drive.log | grep -o "[0-9]*$")
states=$(rows /tmp/run-colocated AxisState)
echo "shm_stack: co-located: lo carried $colocated packets/s while the mount held; $states AxisState rows of $steps steps"
grep -q "its streams go to other processes every 10 writes" /tmp/run-colocated/logs/lmt-drive.log ||
  fail "co-located: lmt-drive does not say that it batches its streams"
[ $((colocated * 3)) -lt "$udp" ] || fail "co-located: lo carried $colocated packets/s, not less than a third of UDP's $udp"
[ "$states" -ge "$steps" ] || fail "co-located: the recorder has $states AxisState rows of the plant's $steps steps"

# Lockstep with the ephemeris, three times: each starts (stack.sh up waits for the controller's
# steps, which wait for the TrackReference covering the start) and the recorder has the references.
for i in 1 2 3; do
  run_dir="/tmp/run-lockstep-$i"
  "$repo/deploy/stack.sh" up --separate --shm --mode lockstep --domain "$domain" --run-dir "$run_dir" \
    --scenario "$repo/deploy/scenarios/regulus-mirror.json" >&2 || fail "--shm lockstep, run $i: up"
  "$repo/deploy/stack.sh" down --domain "$domain" --run-dir "$run_dir" >&2 || fail "--shm lockstep, run $i: down"
  n=$(rows "$run_dir" TrackReference)
  [ "$n" -ge 100 ] || fail "--shm lockstep, run $i: the recorder has $n TrackReference rows"
  echo "shm_stack: --separate --shm --mode lockstep, run $i: started, $n TrackReference rows recorded"
done
[ "$udp" -gt 1000 ] || fail "the UDP run carried only $udp packets/s: the 1 kHz loop did not run over lo"
[ $((shm * 10)) -lt "$udp" ] || fail "--shm carried $shm packets/s on lo, not less than a tenth of UDP's $udp"
echo "shm_stack: the loop over iceoryx (Cyclone's trace); lo $shm packets/s against $udp over UDP ($((udp / (shm > 0 ? shm : 1)))x fewer): ok"
