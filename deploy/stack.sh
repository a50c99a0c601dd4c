#!/usr/bin/env bash
# Starts, stops and reports the LMT daemons of one DDS domain on this host (docs/ARCHITECTURE.md §1, §6).
#
#   deploy/stack.sh up|down|status [--domain N] [--mode realtime|lockstep] [--scenario FILE]
#                   [--duration S] [--start UTC] [--run-dir DIR] [--without DAEMON] [--separate|--colocate]
#                   [--mounts ID,ID,...] [--mount-config ID=DIR] [--web PORT [--web-token-file FILE]] [--indi PORT]
#                   [--secure [--keystore DIR]] [--shm] [--rotate-mb N] [--keep-gib G] [--min-free-mb M]
#
# A fleet (--mounts lmt1,lmt2): each mount gets its own plant, ephemeris, axis controller and
# mirror controller (instances named DAEMON@ID: logs/lmt-plant@lmt2.log, pids/, state/, stats/),
# all on the one domain and keyed by mount id; one lmt-telemetry records them all. Without
# --mounts the stack is the single mount lmt1 under the plain daemon names.
#
# Executables come from $LMT_BIN (default <repo>/build/release/bin). The run directory (default
# <repo>/run/domain-N) holds logs/<daemon>.log (the previous run's as .log.prev),
# pids/<daemon>.pid, telemetry/: lmt-telemetry's record, a new SQLite file per run
# (lmt-<UTC>-<pid>-NNN.db, see `lmt-telemetry info --db FILE`), and state/: where lmt-plant
# keeps the axes' position, lmt-ephemeris its current track and lmt-mirror-controller its target
# (--state-file), so that a daemon restarted after a crash carries on (outside a scenario), and
# stats/lmt-plant.json: the plant's loop counters and latency histograms (--stats-file).
#   up      starts the daemons in the order of DAEMONS, each in its own session (they outlive the
#           shell), then waits up to 60 s for every log's readiness line (the word "ready") and
#           for `lmtctl --domain N status --json --timeout 2` to succeed showing the plant's state
#           and control steps done (the controller is matched with the plant). On failure: prints
#           the logs' tails, stops what it started, exits 1. Refuses (exit 1) when a daemon
#           recorded in the run directory still runs.
#           --web PORT also starts lmt-web (the web console) on 127.0.0.1:PORT, last, and waits for
#           its readiness line; with --web-token-file it accepts commands carrying that token,
#           without it it is read-only. `down` and `status` include it when its pid file exists.
#           --indi PORT also starts indiserver -p PORT with the INDI driver (indi_lmt_telescope, on
#           the stack's domain and first mount), last. indiserver 1.9.9 has no bind-address option
#           and listens on every address, and INDI has no login, so first an nftables table of its
#           own, inet lmt_indi_PORT, drops every TCP packet to PORT that does not come in on lo
#           (made again from scratch if a crashed run left it: one transaction, idempotent).
#           That needs root and nft: without them stack.sh refuses --indi (exit 1, saying why)
#           and starts nothing, rather than leave the mount commandable from the network.
#           `down` stops indiserver and its driver (its process group) and deletes the table.
#   down    SIGTERM to each recorded pid that is still the daemon started (its command line names
#           it), up to 5 s to stop, then SIGKILL; removes the pid files. Exit 0 also when nothing
#           runs.
#           Co-located by default (issue 26): lmt-plant, lmt-axis-controller and
#           lmt-mirror-controller run as one process per mount, lmt-drive (services/drive: the
#           same daemons and topics, Cyclone's intra-process delivery); its log is
#           logs/lmt-drive.log. --separate runs them as three processes (what each costs:
#           tests/bench/README.md); --colocate is the default said aloud. down and status follow
#           what the run directory ran (its pid files) unless told.
#   status  each daemon running (with its pid) or not, and for one that is not, the last error its
#           log holds (lmt-telemetry: "recording stopped: ..."; a dead recorder is said loudly: the
#           run is not being recorded). Exit 0: all run (and record); 3: crashed (a daemon that
#           `up` started is not running and `down` did not stop it); 4: stopped cleanly (`down`
#           stopped the stack, or none was started in the run directory); 5: not recorded (every
#           daemon runs but the recorder, lmt-telemetry).
# The record (up): lmt-telemetry rotates its file at --rotate-mb N MiB (default 1024, about 40 min
# at 1 kHz) and keeps at most --keep-gib G GiB of rotated files in telemetry/ (default 50, about a
# day and a half), deleting the oldest; below --min-free-mb M MiB free (default 1024) it raises the
# ERROR Event disk_low and says DEGRADED (common/telemetry/README.md, "Rotation and retention").
# --secure (up): DDS Security (issue 14): each daemon authenticates as its own identity from the
# keystore (--keystore DIR, default <run-dir>/keystore; when it has no keystore, a development
# one is made there with deploy/pki.sh init, and said so); the readiness check's lmtctl is the
# keystore's `observer`. Co-located, lmt-drive is one process and so one identity, `drive`:
# deploy/pki.sh grants it exactly the union of the plant's and the two controllers' topics.
# --shm (up): Cyclone delivers between this host's processes through iceoryx's shared memory
# (deploy/cyclonedds-shm.xml) instead of loopback UDP: iox-roudi, which owns that memory, is
# started first and stopped last, and is host-wide (its sockets in /tmp, its memory in /dev/shm),
# so one --shm stack per host (or per mount namespace). What it measured: tests/bench/README.md.
# Bad usage: exit 2.
set -euo pipefail

# Start order; `down` stops them in reverse. The recorder first and last, so that it holds the
# whole run.
DAEMONS=(lmt-telemetry lmt-plant lmt-ephemeris lmt-axis-controller lmt-mirror-controller)
# One of these for the whole domain (every mount); the others run once per mount.
SHARED_DAEMONS=(iox-roudi lmt-telemetry lmt-weather lmt-web indiserver)

# Realtime scheduling (issue 11; tests/bench/README.md has what each lever measured): the plant's
# step thread at SCHED_FIFO $PLANT_RT_PRIORITY with its memory locked, and every daemon's DDS receive
# thread at SCHED_FIFO 70 (--rt-recv, deploy/cyclonedds-rt.xml). Where that is not permitted the
# daemons warn and run at normal scheduling. The two controllers run whole under
# `chrt -f $CONTROLLER_RT_PRIORITY` (until their control threads raise themselves with --rt-priority):
# a plant at SCHED_FIFO beside controllers at SCHED_OTHER sees them stall under a CPU load, and
# its watchdog brakes. LMT_RT_PLANT=0 / LMT_RT_RECV=0 / LMT_RT_CONTROLLERS=0 leave one out.
PLANT_RT_PRIORITY=${LMT_PLANT_RT_PRIORITY:-80}
CONTROLLER_RT_PRIORITY=${LMT_CONTROLLER_RT_PRIORITY:-60}
RT_PLANT="${LMT_RT_PLANT:-1}"
RT_RECV="${LMT_RT_RECV:-1}"
RT_CONTROLLERS="${LMT_RT_CONTROLLERS:-1}"
# LMT_PLANT_CPU=N: the whole plant process (its step thread and its DDS receive thread) on CPU N,
# so that the receive thread wakes the step thread on its own core (measured as a lever).
PLANT_CPU="${LMT_PLANT_CPU:-}"
# LMT_RECORDER_NICE=N: lmt-telemetry under `nice -n N` (its receive thread keeps its SCHED_FIFO;
# its SQLite work yields to the loop).
RECORDER_NICE="${LMT_RECORDER_NICE:-0}"

# The record's rotation and retention (--rotate-mb, --keep-gib, --min-free-mb).
ROTATE_MB=1024
KEEP_GIB=50
MIN_FREE_MB=1024

READY_TIMEOUT_S="${LMT_READY_TIMEOUT_S:-60}"  # more for a large fleet on a small machine
STOP_TIMEOUT_S=5

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${LMT_BIN:-$repo/build/release/bin}"

usage() {
  cat <<EOF
usage: deploy/stack.sh up|down|status [--domain N] [--mode realtime|lockstep] [--scenario FILE]
                       [--duration S] [--start UTC] [--run-dir DIR]
  --domain N       DDS domain id, 0..230 (default 0)
  --mode M         realtime or lockstep (default realtime)           (up)
  --scenario FILE  scenario JSON, passed to every daemon             (up)
  --duration S     sim seconds, passed to every daemon               (up)
  --start UTC      sim time starts at this instant (no scenario; lmt-plant) (up)
  --run-dir DIR    logs/ and pids/ (default <repo>/run/domain-N)
  --without NAME   do not start this daemon (e.g. lmt-telemetry, to measure what it costs) (up)
  --separate       the plant and both controllers as three processes (default: co-located in one,
                   lmt-drive, the deployment that meets the loop's targets)
  --colocate       the default, said aloud (up); down/status follow the run's pid files
  --mounts IDS     a fleet: comma-separated mount ids, each with its own plant, ephemeris and
                   controllers; one recorder for all (default: the single mount lmt1)  (up)
  --mount-config ID=DIR  mount ID's daemons take --config-dir DIR (default deploy/config)  (up)
  --web PORT       also start lmt-web, the web console, on 127.0.0.1:PORT (up)
  --weather SRC    also start lmt-weather (realtime only): SRC a file or FIFO the station writes,
                   or 'site' for site.json's values (common/weather/README.md)  (up)
  --web-token-file FILE  the operator token lmt-web accepts commands with (up; without: read-only)
  --indi PORT      also start indiserver on PORT with the INDI driver, its port kept to loopback by an
                   nftables table inet lmt_indi_PORT (needs root and nft; refused otherwise)  (up)
  --secure         DDS Security: every daemon with its identity from the keystore (up)
  --fleet-ephemeris  with --mounts: one process (lmt-run) holds every mount's ephemeris, instead
                   of one process per mount (up)
  --shm            deliver between the processes through iceoryx's shared memory: iox-roudi started
                   first (deploy/iceoryx/roudi_config.toml), stopped last; one per host (up)
  --keystore DIR   the keystore (default <run-dir>/keystore, made by deploy/pki.sh init if absent) (up)
  --rotate-mb N    lmt-telemetry starts the next file at N MiB (default $ROTATE_MB; 0: never)   (up)
  --keep-gib G     and keeps at most G GiB of rotated files, the oldest deleted (default $KEEP_GIB; 0: all) (up)
  --min-free-mb M  below M MiB free: Event disk_low, recorder DEGRADED (default $MIN_FREE_MB; 0: off) (up)
status exits 0: all run and record; 3: crashed; 4: stopped cleanly (down); 5: not recorded
executables: \$LMT_BIN (now: $bin)
EOF
}

usage_error() {
  echo "stack.sh: $*" >&2
  usage >&2
  exit 2
}

# ---- arguments ---------------------------------------------------------------------------------
action="${1:-}"
case "$action" in
  up | down | status) shift ;;
  -h | --help) usage; exit 0 ;;
  "") usage_error "no action given (up, down or status)" ;;
  *) usage_error "unknown action '$action' (up, down or status)" ;;
esac

domain=0
mode=realtime
scenario=""
duration=""
start=""
run_dir=""
without=()
colocate=""  # the default: co-located (lmt-drive); --separate for one process per daemon
mounts_arg=""
web_port=""
web_token_file=""
weather_source=""
indi_port=""
secure=0
shm=0
fleet_ephemeris=0
keystore=""
mount_configs=()
record_flags=0
while [ $# -gt 0 ]; do
  case "$1" in
    -h | --help) usage; exit 0 ;;
    --colocate | --separate)
      want=1
      [ "$1" = --separate ] && want=0
      [ -z "$colocate" ] || [ "$colocate" = "$want" ] || usage_error "--colocate and --separate: one or the other"
      colocate="$want"; shift; continue ;;
    --secure) secure=1; shift; continue ;;
    --shm) shm=1; shift; continue ;;
    --fleet-ephemeris) fleet_ephemeris=1; shift; continue ;;
    --keystore) [ $# -ge 2 ] || usage_error "$1: missing value"; keystore="$2"; shift 2; continue ;;
    --domain | --mode | --scenario | --duration | --start | --run-dir | --without | --mounts | --mount-config | --web | --web-token-file | --weather | --indi | --rotate-mb | --keep-gib | --min-free-mb)
      [ $# -ge 2 ] || usage_error "$1: missing value" ;;
    *) usage_error "unknown argument '$1'" ;;
  esac
  case "$1" in
    --domain) domain="$2" ;;
    --mode) mode="$2" ;;
    --scenario) scenario="$2" ;;
    --duration) duration="$2" ;;
    --start) start="$2" ;;
    --run-dir) run_dir="$2" ;;
    --without) without+=("$2") ;;
    --mounts) mounts_arg="$2" ;;
    --mount-config) mount_configs+=("$2") ;;
    --web) web_port="$2" ;;
    --web-token-file) web_token_file="$2" ;;
    --weather) weather_source="$2" ;;
    --indi) indi_port="$2" ;;
    --rotate-mb) ROTATE_MB="$2"; record_flags=1 ;;
    --keep-gib) KEEP_GIB="$2"; record_flags=1 ;;
    --min-free-mb) MIN_FREE_MB="$2"; record_flags=1 ;;
  esac
  shift 2
done

if ! [[ "$domain" =~ ^[0-9]{1,3}$ ]] || [ $((10#$domain)) -gt 230 ]; then
  usage_error "--domain: '$domain' is not an integer in [0, 230]"
fi
domain=$((10#$domain))
run_dir="${run_dir:-$repo/run/domain-$domain}"
# Co-located by default (issue 26: the deployment that meets the loop's targets). down and status
# without --colocate or --separate follow what the run directory ran.
if [ -z "$colocate" ]; then
  colocate=1
  if [ "$action" != up ] && ! compgen -G "$run_dir/pids/lmt-drive*.pid" >/dev/null &&
    compgen -G "$run_dir/pids/lmt-plant*.pid" >/dev/null; then
    colocate=0
  fi
fi
if [ ${#without[@]} -gt 0 ]; then
  [ "$action" = up ] || usage_error "--without: only with up"
  kept=()
  for name in "${DAEMONS[@]}"; do
    skip=0
    for w in "${without[@]}"; do [ "$w" = "$name" ] && skip=1; done
    [ "$skip" = 1 ] || kept+=("$name")
  done
  for w in "${without[@]}"; do
    case "$w" in
      lmt-telemetry | lmt-ephemeris | lmt-mirror-controller) ;;
      *) usage_error "--without: '$w' is not one of: lmt-telemetry, lmt-ephemeris, lmt-mirror-controller" ;;
    esac
  done
  DAEMONS=("${kept[@]}")
fi
# --colocate: lmt-drive runs the loop's daemons (those kept) in one process, started where the
# plant was.
DRIVE_PARTS=()
if [ "$colocate" = 1 ]; then
  kept=()
  for name in "${DAEMONS[@]}"; do
    case "$name" in
      lmt-plant) kept+=(lmt-drive); DRIVE_PARTS+=("$name") ;;
      lmt-axis-controller | lmt-mirror-controller) DRIVE_PARTS+=("$name") ;;
      *) kept+=("$name") ;;
    esac
  done
  DAEMONS=("${kept[@]}")
fi
if [ -n "$web_port" ]; then
  [ "$action" = up ] || usage_error "--web: only with up"
  if ! [[ "$web_port" =~ ^[0-9]{1,5}$ ]] || [ $((10#$web_port)) -lt 1 ] || [ $((10#$web_port)) -gt 65535 ]; then
    usage_error "--web: '$web_port' is not a port in [1, 65535]"
  fi
fi
if [ -n "$indi_port" ]; then
  [ "$action" = up ] || usage_error "--indi: only with up"
  if ! [[ "$indi_port" =~ ^[0-9]{1,5}$ ]] || [ $((10#$indi_port)) -lt 1 ] || [ $((10#$indi_port)) -gt 65535 ]; then
    usage_error "--indi: '$indi_port' is not a port in [1, 65535]"
  fi
  indi_port=$((10#$indi_port))
fi
if [ -n "$weather_source" ]; then
  [ "$action" = up ] || usage_error "--weather: only with up"
  [ "$mode" = realtime ] || usage_error "--weather: only with --mode realtime (a station's samples carry the wall clock's time)"
  if [ "$weather_source" != site ]; then
    [ -f "$weather_source" ] || [ -p "$weather_source" ] ||
      usage_error "--weather: '$weather_source' is neither 'site' nor a file or FIFO"
    weather_source="$(cd "$(dirname "$weather_source")" && pwd)/$(basename "$weather_source")"
  fi
fi
if [ -n "$web_token_file" ]; then
  [ -n "$web_port" ] || usage_error "--web-token-file: only with --web PORT"
  [ -f "$web_token_file" ] || usage_error "--web-token-file: '$web_token_file' is not a file"
  web_token_file="$(cd "$(dirname "$web_token_file")" && pwd)/$(basename "$web_token_file")"
fi
for f in rotate-mb:"$ROTATE_MB" keep-gib:"$KEEP_GIB" min-free-mb:"$MIN_FREE_MB"; do
  [[ "${f#*:}" =~ ^[0-9]+([.][0-9]*)?$ ]] || usage_error "--${f%%:*}: '${f#*:}' is not a non-negative number"
done
[ "$record_flags" = 0 ] || [ "$action" = up ] || usage_error "--rotate-mb, --keep-gib, --min-free-mb: only with up"
case "$mode" in
  realtime | lockstep) ;;
  *) usage_error "--mode: '$mode' is not one of: realtime, lockstep" ;;
esac
if [ -n "$duration" ] && ! [[ "$duration" =~ ^[0-9]+([.][0-9]*)?([eE][-+]?[0-9]+)?$ ]]; then
  usage_error "--duration: '$duration' is not a number of seconds"
fi
if [ -n "$scenario" ]; then
  [ -f "$scenario" ] || usage_error "--scenario: '$scenario' is not a file"
  scenario="$(cd "$(dirname "$scenario")" && pwd)/$(basename "$scenario")"  # daemons may not share our cwd
fi
if [ -n "$keystore" ] && [ "$secure" = 0 ]; then usage_error "--keystore: only with --secure"; fi
if [ "$secure" = 1 ]; then
  [ "$action" = up ] || usage_error "--secure: only with up"
  keystore="${keystore:-$run_dir/keystore}"
fi
# --shm: iox-roudi (iceoryx's RouDi, which owns the shared memory) first, stopped last; down and
# status include it when it was started.
if [ "$shm" = 1 ]; then
  [ "$action" = up ] || usage_error "--shm: only with up (down and status follow the run's pid files)"
fi
if [ "$shm" = 1 ] || { [ "$action" != up ] && [ -f "$run_dir/pids/iox-roudi.pid" ]; }; then
  DAEMONS=(iox-roudi "${DAEMONS[@]}")
fi
# lmt-web goes last (after the loop is up); down and status include it when it was started.
if [ -n "$weather_source" ] || { [ "$action" != up ] && [ -f "$run_dir/pids/lmt-weather.pid" ]; }; then
  DAEMONS+=(lmt-weather)  # shared: started after the recorder, before the mounts' daemons (INSTANCES)
fi
if [ -n "$web_port" ] || { [ "$action" != up ] && [ -f "$run_dir/pids/lmt-web.pid" ]; }; then DAEMONS+=(lmt-web); fi
# indiserver (--indi) after it: started once the loop is up, stopped first.
if [ -n "$indi_port" ] || { [ "$action" != up ] && [ -f "$run_dir/pids/indiserver.pid" ]; }; then DAEMONS+=(indiserver); fi
logs_dir="$run_dir/logs"
pids_dir="$run_dir/pids"
telemetry_dir="$run_dir/telemetry"
state_dir="$run_dir/state"
stats_dir="$run_dir/stats"

# ---- mounts ------------------------------------------------------------------------------------
mounts=(lmt1)
fleet=0
if [ -n "$mounts_arg" ]; then
  IFS=, read -r -a mounts <<<"$mounts_arg"
  fleet=1
  [ ${#mounts[@]} -gt 0 ] || usage_error "--mounts: no mount id given"
  seen=","
  for m in "${mounts[@]}"; do
    [[ "$m" =~ ^[A-Za-z0-9_.-]{1,64}$ ]] ||
      usage_error "--mounts: '$m' is not a mount id (1 to 64 of A-Z a-z 0-9 _ . -, comma-separated)"
    case "$seen" in *",$m,"*) usage_error "--mounts: '$m' is given twice" ;; esac
    seen="$seen$m,"
  done
fi
if [ "$fleet_ephemeris" = 1 ]; then
  [ "$action" = up ] || usage_error "--fleet-ephemeris: only with up (down and status follow the run's pid files)"
  [ "$fleet" = 1 ] || usage_error "--fleet-ephemeris: only with --mounts"
elif [ "$fleet" = 1 ] && [ "$action" != up ] && [ -f "$pids_dir/lmt-ephemeris@fleet.pid" ]; then
  fleet_ephemeris=1  # down / status of a run that had one
fi
declare -A mount_config=()
for mc in "${mount_configs[@]+"${mount_configs[@]}"}"; do
  [ "$action" = up ] || usage_error "--mount-config: only with up"
  id="${mc%%=*}"
  dir="${mc#*=}"
  [ "$id" != "$mc" ] && [ -n "$dir" ] || usage_error "--mount-config: '$mc' is not ID=DIR"
  case " ${mounts[*]} " in *" $id "*) ;; *) usage_error "--mount-config: '$id' is not one of the mounts (${mounts[*]})" ;; esac
  [ -d "$dir" ] || usage_error "--mount-config: '$dir' (mount $id) is not a directory"
  mount_config[$id]="$(cd "$dir" && pwd)"
done

# True when daemon $1 runs once for the whole domain (every mount).
is_shared() {
  local s
  for s in "${SHARED_DAEMONS[@]}"; do [ "$s" = "$1" ] && return 0; done
  return 1
}

# The instances to start, in start order: the shared daemons, then each mount's daemons
# (DAEMON@ID in a fleet, the plain daemon name for the single mount).
INSTANCES=()
for name in "${DAEMONS[@]}"; do is_shared "$name" && [ "$name" != lmt-web ] && [ "$name" != indiserver ] && INSTANCES+=("$name"); done
for m in "${mounts[@]}"; do
  for name in "${DAEMONS[@]}"; do
    is_shared "$name" && continue
    [ "$name" = lmt-ephemeris ] && [ "$fleet_ephemeris" = 1 ] && continue  # one for the fleet, below
    if [ "$fleet" = 1 ]; then INSTANCES+=("$name@$m"); else INSTANCES+=("$name"); fi
  done
done
# --fleet-ephemeris: every mount's ephemeris in one process, after the mounts' loops.
[ "$fleet_ephemeris" = 1 ] && [[ " ${DAEMONS[*]} " == *" lmt-ephemeris "* ]] && INSTANCES+=(lmt-ephemeris@fleet)
for name in "${DAEMONS[@]}"; do [ "$name" = lmt-web ] && INSTANCES+=("$name"); done
for name in "${DAEMONS[@]}"; do [ "$name" = indiserver ] && INSTANCES+=("$name"); done
# down and status without --mounts: the instances recorded in the run directory, in start order.
if [ "$fleet" = 0 ] && [ "$action" != up ] && [ -d "$pids_dir" ]; then
  recorded=()
  names=("${DAEMONS[@]}")
  [[ " ${names[*]} " == *" lmt-drive "* ]] || names+=(lmt-drive)
  for name in "${names[@]}"; do
    for f in "$pids_dir/$name.pid" "$pids_dir/$name@"*.pid; do
      [ -f "$f" ] && { f="${f##*/}"; recorded+=("${f%.pid}"); }
    done
  done
  [ ${#recorded[@]} -gt 0 ] && INSTANCES=("${recorded[@]}")
fi

# ---- processes ---------------------------------------------------------------------------------
# Milliseconds on the wall clock (for the timeouts; $SECONDS counts whole seconds only).
now_ms() {
  local t="${EPOCHREALTIME:-}"
  if [ -n "$t" ]; then
    t="${t//[.,]/}"
    echo $((10#$t / 1000))
  else
    echo $(($(date +%s%N) / 1000000))
  fi
}

# True when process $1 exists and is not a zombie.
alive() {
  local state
  state="$(sed -e 's/^.*) //' "/proc/$1/stat" 2>/dev/null | cut -d' ' -f1)" || return 1
  [ -n "$state" ] && [ "$state" != Z ]
}

# True when process $2 is alive and is daemon $1 (or its instance $1@ID): one word of its command
# line (argv[0], or the script an interpreter runs) is the daemon's path. A recycled pid is not
# taken for the daemon.
is_daemon() {
  local name="${1%%@*}" pid="$2" word
  [ "$1" = lmt-ephemeris@fleet ] && name=lmt-run  # --fleet-ephemeris: every mount's in one lmt-run
  alive "$pid" || return 1
  while IFS= read -r -d '' word; do
    [ "${word##*/}" = "$name" ] && return 0
  done 2>/dev/null <"/proc/$pid/cmdline"
  return 1
}

# The pid recorded for daemon $1, if any (prints nothing otherwise).
recorded_pid() {
  local f="$pids_dir/$1.pid" pid
  [ -f "$f" ] || return 0
  pid="$(head -n 1 "$f" 2>/dev/null || true)"
  [[ "$pid" =~ ^[0-9]+$ ]] && echo "$pid"
  return 0
}

# The pid of daemon $1 if its recorded process still runs (prints nothing otherwise).
running_pid() {
  local pid
  pid="$(recorded_pid "$1")"
  if [ -n "$pid" ] && is_daemon "$1" "$pid"; then echo "$pid"; fi
  return 0
}

# Stops the daemons named in the arguments (in reverse order), only the processes recorded in
# their pid files and still theirs: SIGTERM, up to STOP_TIMEOUT_S, then SIGKILL.
stop_daemons() {
  local names=("$@") name pid i
  local -a stopping=()
  for ((i = ${#names[@]} - 1; i >= 0; i--)); do
    name="${names[i]}"
    pid="$(recorded_pid "$name")"
    [ -n "$pid" ] || { rm -f "$pids_dir/$name.pid"; continue; }
    if is_daemon "$name" "$pid"; then
      echo "stack.sh: stopping $name (pid $pid)"
      # indiserver leads a process group of its own (setsid) with its driver in it: both go.
      [ "$name" = indiserver ] && kill -TERM -- "-$pid" 2>/dev/null
      kill -TERM "$pid" 2>/dev/null || true
      stopping+=("$name:$pid")
    else
      echo "stack.sh: $name (pid $pid) is not running; removing its pid file"
      rm -f "$pids_dir/$name.pid"
    fi
  done
  local deadline=$(($(now_ms) + STOP_TIMEOUT_S * 1000)) left entry
  while :; do
    left=0
    for entry in "${stopping[@]+"${stopping[@]}"}"; do
      is_daemon "${entry%%:*}" "${entry##*:}" && left=$((left + 1))
    done
    [ "$left" -eq 0 ] && break
    if [ "$(now_ms)" -ge "$deadline" ]; then
      for entry in "${stopping[@]}"; do
        if is_daemon "${entry%%:*}" "${entry##*:}"; then
          echo "stack.sh: ${entry%%:*} (pid ${entry##*:}) did not stop within ${STOP_TIMEOUT_S} s; SIGKILL" >&2
          [ "${entry%%:*}" = indiserver ] && kill -KILL -- "-${entry##*:}" 2>/dev/null
          kill -KILL "${entry##*:}" 2>/dev/null || true
        fi
      done
      for _ in $(seq 20); do  # up to 2 s for the kernel to take them down
        left=0
        for entry in "${stopping[@]}"; do is_daemon "${entry%%:*}" "${entry##*:}" && left=$((left + 1)); done
        [ "$left" -eq 0 ] && break
        sleep 0.1
      done
      break
    fi
    sleep 0.1
  done
  for entry in "${stopping[@]+"${stopping[@]}"}"; do rm -f "$pids_dir/${entry%%:*}.pid"; done
  for name in "${names[@]+"${names[@]}"}"; do [ "$name" = indiserver ] && indi_filter_off; done
  return 0
}

# ---- indiserver's port: loopback only (nftables) -----------------------------------------------
# indiserver 1.9.9 listens on every address (no bind option) and INDI has no login: the table
# inet lmt_indi_PORT drops every TCP packet to PORT that does not arrive on lo. The port is kept
# in pids/indiserver.port for down.
indi_table() { echo "lmt_indi_$1"; }

# Why the filter cannot be installed here (nothing when it can).
indi_filter_unavailable() {
  [ "$(id -u)" = 0 ] || { echo "it needs root (this runs as uid $(id -u))"; return; }
  command -v nft >/dev/null || { echo "nft (nftables) is not installed (deploy/setup.sh installs it)"; return; }
  nft list tables >/dev/null 2>&1 || echo "nft cannot list the rule set: $(nft list tables 2>&1 | head -n 1)"
}

# Installs the table for port $1, replacing any left by an earlier run (one transaction).
indi_filter_on() {
  local t
  t="$(indi_table "$1")"
  nft -f - <<EOF
table inet $t
delete table inet $t
table inet $t {
  chain input {
    type filter hook input priority -10; policy accept;
    iifname != "lo" tcp dport $1 counter drop comment "lmt: indiserver on loopback only (deploy/stack.sh)"
  }
}
EOF
}

# Deletes the table recorded in pids/indiserver.port (if any), then the record.
indi_filter_off() {
  local f="$pids_dir/indiserver.port" port
  [ -f "$f" ] || return 0
  port="$(head -n 1 "$f")"
  if [[ "$port" =~ ^[0-9]+$ ]] && nft list table inet "$(indi_table "$port")" >/dev/null 2>&1; then
    nft delete table inet "$(indi_table "$port")" && echo "stack.sh: nftables table inet $(indi_table "$port") deleted"
  fi
  rm -f "$f"
}

# ---- actions -----------------------------------------------------------------------------------
started=()

print_log_tails() {
  local name
  for name in "${started[@]+"${started[@]}"}"; do
    echo "---- $logs_dir/$name.log (last 20 lines)" >&2
    tail -n 20 "$logs_dir/$name.log" >&2 2>/dev/null || true
  done
}

# The exit status of our child $1 once it has exited.
exit_status() {
  local st=0
  wait "$1" 2>/dev/null || st=$?
  echo "$st"
}

up_failed() {
  trap - INT TERM
  echo "stack.sh: up failed on domain $domain: $*" >&2
  print_log_tails
  stop_daemons "${started[@]+"${started[@]}"}"
  exit 1
}

# The flags (extra) and the command prefix (prefix) that instance $2 of daemon $1, of mount $3,
# gets beside the common ones.
daemon_flags() {
  local name="$1" inst="$2" mount="$3"
  extra=()
  if ! is_shared "$name"; then
    extra+=(--mount-id "$mount")
    [ -n "${mount_config[$mount]:-}" ] && extra+=(--config-dir "${mount_config[$mount]}")
  fi
  [ "$name" = lmt-plant ] && [ -n "$start" ] && extra+=(--start "$start")
  [ "$name" = lmt-telemetry ] &&
    extra+=(--dir "$telemetry_dir" --rotate-mb "$ROTATE_MB" --keep-gib "$KEEP_GIB" --min-free-mb "$MIN_FREE_MB")
  [ "$name" = lmt-web ] && extra+=(--http "127.0.0.1:$web_port")
  [ "$name" = lmt-weather ] && [ "$weather_source" != site ] && extra+=(--source "$weather_source")
  [ "$name" = lmt-web ] && [ -n "$web_token_file" ] && extra+=(--token-file "$web_token_file")
  # The plant's loop counters and latency histograms, once a second (tests/bench/bench_loop).
  [ "$name" = lmt-plant ] && extra+=(--stats-file "$stats_dir/$inst.json")
  [ "$mode" = realtime ] && [ "$name" = lmt-plant ] && [ "$RT_PLANT" != 0 ] &&
    extra+=(--rt-priority "$PLANT_RT_PRIORITY" --mlock)
  # Realtime scheduling in realtime mode only: a lockstep loop never sleeps, and SCHED_FIFO
  # threads in it starve everything else on 2 cores (tests/bench/README.md).
  [ "$mode" = realtime ] && [ "$RT_RECV" != 0 ] && [ "$name" != lmt-web ] && extra+=(--rt-recv)
  # Outside a scenario, the plant keeps where the axes are and the ephemeris its track, for a
  # restart of either (state/).
  [ -z "$scenario" ] && [ "$name" = lmt-plant ] && extra+=(--state-file "$state_dir/$inst.json")
  [ -z "$scenario" ] && [ "$name" = lmt-ephemeris ] && extra+=(--state-file "$state_dir/$inst.json")
  [ -z "$scenario" ] && [ "$name" = lmt-mirror-controller ] &&
    extra+=(--state-file "$state_dir/$inst.json")
  prefix=()
  if [ "$name" = lmt-axis-controller ] || [ "$name" = lmt-mirror-controller ]; then
    realtime_controllers && prefix=(chrt -f "$CONTROLLER_RT_PRIORITY")
  fi
  [ "$name" = lmt-plant ] && [ -n "$PLANT_CPU" ] && prefix=(taskset -c "$PLANT_CPU")
  [ "$name" = lmt-telemetry ] && [ "$RECORDER_NICE" != 0 ] && prefix=(nice -n "$RECORDER_NICE")
  # lmt-drive's parts authenticate as its one identity, drive (deploy/pki.sh: exactly the union of
  # the plant's and the two controllers' topics).
  [ "$secure" = 1 ] && extra+=(--keystore "$keystore" --identity "${identity:-${name#lmt-}}")
  return 0
}

# True when the controllers get SCHED_FIFO (realtime mode, LMT_RT_CONTROLLERS, permitted).
realtime_controllers() {
  [ "$mode" = realtime ] && [ "$RT_CONTROLLERS" != 0 ] || return 1
  chrt -f 1 true 2>/dev/null && return 0
  echo "stack.sh: warning: SCHED_FIFO not permitted; the controllers run at normal scheduling" >&2
  return 1
}

do_up() {
  local name pid
  for name in "${INSTANCES[@]}"; do
    pid="$(running_pid "$name")"
    if [ -n "$pid" ]; then
      echo "stack.sh: a stack is already up in $run_dir ($name, pid $pid);" \
        "run 'deploy/stack.sh down --run-dir $run_dir' first" >&2
      exit 1
    fi
  done
  local -a needed=("${DAEMONS[@]}" lmtctl)
  [ "$fleet_ephemeris" = 1 ] && needed+=(lmt-run)
  for name in "${needed[@]}"; do
    [ "$name" = indiserver ] || [ "$name" = iox-roudi ] && continue
    if [ ! -x "$bin/$name" ]; then
      echo "stack.sh: $bin/$name is missing or not executable (build it, or point LMT_BIN at the executables)" >&2
      exit 1
    fi
  done
  if [ -n "$indi_port" ]; then
    local why
    why="$(indi_filter_unavailable)"
    if [ -n "$why" ]; then
      echo "stack.sh: --indi: refused: indiserver listens on every address (it has no bind option) and INDI" \
        "has no login, so its port $indi_port must be kept to loopback by an nftables rule, and $why." \
        "Run stack.sh as root, or run indiserver under systemd (deploy/systemd/lmt-indi.service:" \
        "IPAddressDeny=any, IPAddressAllow=localhost). Nothing was started." >&2
      exit 1
    fi
    command -v indiserver >/dev/null || { echo "stack.sh: --indi: indiserver is not installed (deploy/setup.sh)" >&2; exit 1; }
    [ -x "$bin/indi_lmt_telescope" ] ||
      { echo "stack.sh: --indi: $bin/indi_lmt_telescope is missing (build it)" >&2; exit 1; }
  fi
  mkdir -p "$logs_dir" "$pids_dir" "$telemetry_dir" "$state_dir" "$stats_dir"
  rm -f "$pids_dir"/*.pid "$run_dir/stopped-cleanly"  # stale: none of them runs; a new run

  local -a args=(--domain "$domain" --mode "$mode")
  local -a ctl_security=()
  if [ "$secure" = 1 ]; then
    if [ ! -f "$keystore/governance.p7s" ]; then
      echo "stack.sh: no keystore in $keystore; creating a development keystore there (deploy/pki.sh init)"
      "$repo/deploy/pki.sh" init "$keystore" >/dev/null || { echo "stack.sh: deploy/pki.sh init $keystore failed" >&2; exit 1; }
    fi
    keystore="$(cd "$keystore" && pwd)"
    if [ ${#DRIVE_PARTS[@]} -gt 0 ] && [ ! -f "$keystore/identities/drive/cert.pem" ]; then
      echo "stack.sh: the keystore $keystore has no identity 'drive' (lmt-drive's; a keystore made before it):" \
        "add it with 'deploy/pki.sh add-daemon $keystore drive', or run --separate. Nothing was started." >&2
      exit 1
    fi
    ctl_security=(--keystore "$keystore" --identity observer)
    echo "stack.sh: DDS Security on, keystore $keystore"
  fi
  [ -n "$scenario" ] && args+=(--scenario "$scenario")
  [ -n "$duration" ] && args+=(--duration "$duration")
  if [ "$shm" = 1 ]; then
    command -v iox-roudi >/dev/null || { echo "stack.sh: --shm: iox-roudi is not installed (deploy/setup.sh: package iceoryx)" >&2; exit 1; }
    local other
    other=""
    for p in $(pgrep -x iox-roudi || true); do  # a zombie (exited, not yet reaped) is gone
      [ "$(awk '{print $3}' "/proc/$p/stat" 2>/dev/null || echo gone)" = Z ] || other="$p"
    done
    if [ -n "$other" ]; then
      echo "stack.sh: --shm: an iox-roudi already runs on this host (pid $other). RouDi is host-wide (its sockets" \
        "in /tmp, its memory in /dev/shm): one shared-memory stack per host, or each in a mount namespace of its own" \
        "(tests/integration/shm_stack.sh). Nothing was started." >&2
      exit 1
    fi
    # Every process started from here on (the daemons, lmt-web, the checks' lmtctl) delivers
    # through RouDi's shared memory to the others on this host.
    export CYCLONEDDS_URI="${CYCLONEDDS_URI:-file://$repo/deploy/cyclonedds.xml},file://$repo/deploy/cyclonedds-shm.xml"
  fi

  trap 'up_failed "interrupted"' INT TERM
  local log inst mount part
  local -a cmd extra prefix
  for inst in "${INSTANCES[@]}"; do
    name="${inst%%@*}"
    mount="${inst#*@}"
    [ "$mount" = "$inst" ] && mount="${mounts[0]}"
    log="$logs_dir/$inst.log"
    [ -f "$log" ] && mv -f "$log" "$log.prev"
    cmd=()
    if [ "$name" = indiserver ]; then
      continue  # started after the loop is up (below)
    elif [ "$name" = iox-roudi ]; then
      # -l error: its warnings name every transient-local reader whose history request (the
      # recorder's 256) exceeds the writer's iceoryx history (kShmMaxHistory), once per match.
      cmd=(iox-roudi -c "$repo/deploy/iceoryx/roudi_config.toml" -l error)
      prefix=()
    elif [ "$inst" = lmt-ephemeris@fleet ]; then
      # lmt-run ephemeris EPHEMERIS_ARGS(mount 1) -- ephemeris EPHEMERIS_ARGS(mount 2) ...
      for m in "${mounts[@]}"; do
        daemon_flags lmt-ephemeris "lmt-ephemeris@$m" "$m"
        [ ${#cmd[@]} -gt 0 ] && cmd+=(--)
        cmd+=(ephemeris "${args[@]}" "${extra[@]}")
      done
      cmd=("$bin/lmt-run" "${cmd[@]}")
      prefix=()
    elif [ "$name" = lmt-drive ]; then
      # PLANT_ARGS -- AXIS_CONTROLLER_ARGS [-- MIRROR_CONTROLLER_ARGS], each as the daemon's own.
      for part in "${DRIVE_PARTS[@]}"; do
        identity=drive daemon_flags "$part" "${inst/lmt-drive/$part}" "$mount"
        [ ${#cmd[@]} -gt 0 ] && cmd+=(--)
        cmd+=("${args[@]}" "${extra[@]}")
      done
      cmd=("$bin/lmt-drive" "${cmd[@]}")
      prefix=()
      realtime_controllers && prefix=(chrt -f "$CONTROLLER_RT_PRIORITY")
    else
      daemon_flags "$name" "$inst" "$mount"
      cmd=("$bin/$name" "${args[@]}" "${extra[@]}")
    fi
    # setsid without -f execs in place (we are not a process group leader): $! is the daemon.
    setsid ${prefix[@]+"${prefix[@]}"} "${cmd[@]}" </dev/null >"$log" 2>&1 &
    pid=$!
    echo "$pid" >"$pids_dir/$inst.pid"
    started+=("$inst")
    echo "stack.sh: started $inst (pid $pid), log $log"
    if [ "$name" = iox-roudi ]; then  # the daemons register with it when they make their participants
      local roudi_deadline=$(($(now_ms) + 10000))
      until grep -q "RouDi is ready for clients" "$log" 2>/dev/null; do
        alive "$pid" || up_failed "iox-roudi (pid $pid) exited (status $(exit_status "$pid")) before it was ready"
        [ "$(now_ms)" -ge "$roudi_deadline" ] && up_failed "iox-roudi not ready within 10 s"
        sleep 0.1
      done
    fi
  done

  # Every daemon logs a line with the word "ready" when it is up.
  local deadline=$(($(now_ms) + READY_TIMEOUT_S * 1000)) pending
  while :; do
    pending=()
    for name in "${INSTANCES[@]}"; do
      [ "$name" = indiserver ] && continue
      pid="$(recorded_pid "$name")"
      if [ "$name" = lmt-ephemeris@fleet ]; then  # one "ready" per mount's part
        [ "$(grep -c 'lmt-ephemeris ready' "$logs_dir/$name.log" 2>/dev/null)" -ge ${#mounts[@]} ] && continue
      elif grep -qw ready "$logs_dir/$name.log" 2>/dev/null; then continue; fi
      alive "$pid" || up_failed "$name (pid $pid) exited (status $(exit_status "$pid")) before it was ready"
      pending+=("$name")
    done
    [ ${#pending[@]} -eq 0 ] && break
    [ "$(now_ms)" -ge "$deadline" ] && up_failed "not ready within ${READY_TIMEOUT_S} s: ${pending[*]}"
    sleep 0.2
  done
  echo "stack.sh: every daemon is ready; waiting for the controller's status"

  # For each mount: the controller publishes its status and the plant its state, and the
  # controller has answered the plant's states (controller_steps > 0): the two are matched and
  # the loop runs.
  local out err m
  out="$(mktemp)"
  err="$(mktemp)"
  for m in "${mounts[@]}"; do
    while :; do
      for name in "${INSTANCES[@]}"; do
        [ "$name" = indiserver ] && continue
        pid="$(recorded_pid "$name")"
        alive "$pid" || { rm -f "$out" "$err"; up_failed "$name (pid $pid) exited (status $(exit_status "$pid"))"; }
      done
      if "$bin/lmtctl" --domain "$domain" --mount-id "$m" ${ctl_security[@]+"${ctl_security[@]}"} status --json --timeout 2 >"$out" 2>"$err" && [ -s "$out" ] &&
        ! grep -q '"t_s":null' "$out" && grep -Eq '"controller_steps":[1-9]' "$out"; then
        break
      fi
      if [ "$(now_ms)" -ge "$deadline" ]; then
        echo "---- lmtctl status (mount $m):" >&2
        cat "$out" "$err" >&2
        rm -f "$out" "$err"
        up_failed "within ${READY_TIMEOUT_S} s, no controller status of mount $m showing the plant's state and the controller's steps"
      fi
      sleep 0.2
    done
  done
  rm -f "$out" "$err"
  [ -n "$indi_port" ] && start_indiserver
  trap - INT TERM
  echo "stack.sh: stack up on domain $domain (mode $mode, mounts ${mounts[*]}$([ "$secure" = 1 ] && echo ", secured")), run dir $run_dir"
  [ -n "$web_port" ] && echo "stack.sh: web console on http://127.0.0.1:$web_port/"
  [ -n "$indi_port" ] && echo "stack.sh: INDI on 127.0.0.1:$indi_port (device LMT; other addresses dropped by nftables table inet $(indi_table "$indi_port"))"
  return 0
}

# indiserver -p PORT with the driver, on the stack's domain and first mount, after its port's
# filter; waits until it accepts a connection on 127.0.0.1.
start_indiserver() {
  local log="$logs_dir/indiserver.log" pid fifo_dir="$run_dir/indi"
  echo "$indi_port" >"$pids_dir/indiserver.port"
  indi_filter_on "$indi_port" || up_failed "could not install the nftables table inet $(indi_table "$indi_port")"
  echo "stack.sh: nftables table inet $(indi_table "$indi_port"): TCP port $indi_port only from lo"
  [ -f "$log" ] && mv -f "$log" "$log.prev"
  mkdir -p "$fifo_dir"
  local -a env_cmd=(env "LMT_DOMAIN=$domain" "LMT_MOUNT_ID=${mounts[0]}" "LMT_CONFIG=${mount_config[${mounts[0]}]:-$repo/deploy/config}")
  # Secured: the driver authenticates as the keystore's `indi` (it writes OperatorCommand only).
  [ "$secure" = 1 ] && env_cmd+=("LMT_KEYSTORE=$keystore" "LMT_IDENTITY=indi")
  setsid "${env_cmd[@]}" indiserver -p "$indi_port" -u "$fifo_dir/indiserver.sock" "$bin/indi_lmt_telescope" </dev/null >"$log" 2>&1 &
  pid=$!
  echo "$pid" >"$pids_dir/indiserver.pid"
  started+=(indiserver)
  echo "stack.sh: started indiserver (pid $pid), log $log"
  local deadline=$(($(now_ms) + 10000))
  until (exec 3<>"/dev/tcp/127.0.0.1/$indi_port") 2>/dev/null; do
    alive "$pid" || up_failed "indiserver (pid $pid) exited (status $(exit_status "$pid"))"
    [ "$(now_ms)" -ge "$deadline" ] && up_failed "indiserver does not accept connections on 127.0.0.1:$indi_port within 10 s"
    sleep 0.1
  done
}

do_down() {
  if [ ! -d "$pids_dir" ]; then
    echo "stack.sh: nothing recorded in $run_dir; nothing to stop"
    return 0
  fi
  stop_daemons "${INSTANCES[@]}"
  date -u +%Y-%m-%dT%H:%M:%SZ >"$run_dir/stopped-cleanly"  # what status tells from a crash
  echo "stack.sh: down (domain $domain, run dir $run_dir)"
}

# The last error or critical line of daemon $1's log (nothing if none).
last_error() {
  grep -E ' (critical|error): ' "$logs_dir/$1.log" 2>/dev/null | tail -n 1 || true
}

do_status() {
  local name pid why running=0 crashed=0 unrecorded=0
  echo "stack on domain $domain, run dir $run_dir"
  for name in "${INSTANCES[@]}"; do
    pid="$(recorded_pid "$name")"
    if [ -n "$pid" ] && is_daemon "$name" "$pid"; then
      printf '  %-28s running  pid %s\n' "$name" "$pid"
      running=$((running + 1))
    fi
  done
  # Stopped by `down` (or never started here): nothing runs, and that is no crash.
  if [ "$running" -eq 0 ] && { [ -f "$run_dir/stopped-cleanly" ] || [ ! -d "$pids_dir" ]; }; then
    if [ -f "$run_dir/stopped-cleanly" ]; then
      echo "  stopped cleanly by 'deploy/stack.sh down' at $(cat "$run_dir/stopped-cleanly")"
    else
      echo "  no stack was started in this run directory"
    fi
    return 4
  fi
  for name in "${INSTANCES[@]}"; do
    pid="$(recorded_pid "$name")"
    [ -n "$pid" ] && is_daemon "$name" "$pid" && continue
    if [ -n "$pid" ]; then
      printf '  %-28s not running (stale pid file: %s)\n' "$name" "$pid"
    else
      printf '  %-28s not running\n' "$name"
    fi
    why="$(last_error "$name")"
    [ -n "$why" ] && printf '  %-28s   its last error: %s\n' "" "${why:0:400}"
    if [ "${name%%@*}" = lmt-telemetry ]; then
      unrecorded=1
      printf '  %-28s   THE RUN IS NOT BEING RECORDED (restart it: deploy/stack.sh down, then up)\n' ""
    else
      crashed=1
    fi
  done
  if [ "$crashed" = 1 ]; then
    echo "  CRASHED: a daemon of this stack stopped without 'deploy/stack.sh down'"
    return 3
  fi
  local recorder=0
  for name in "${INSTANCES[@]}"; do [ "${name%%@*}" = lmt-telemetry ] && recorder=1; done
  if [ "$recorder" = 0 ]; then
    echo "  THE RUN IS NOT BEING RECORDED (started without lmt-telemetry)"
    unrecorded=1
  fi
  [ "$unrecorded" = 1 ] && return 5
  return 0
}

case "$action" in
  up) do_up ;;
  down) do_down ;;
  status) do_status ;;
esac
