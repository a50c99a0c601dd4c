#!/usr/bin/env bash
# Checks the systemd units of this folder with `systemd-analyze verify`, rates each service with
# `systemd-analyze security --offline=true` (at most 2.5, issue 26; the figures it prints are the
# ones in README.md) and checks deploy/sysusers.d/lmt.conf with systemd-sysusers (run by ctest).
#
# The units start /usr/local/bin/<daemon>, which an un-installed build does not have, and verify
# rejects an ExecStart that is not executable. So the units are copied to a temporary directory
# with ExecStart pointing at the built executables: $LMT_BIN/<daemon> (default
# <repo>/build/release/bin). With LMT_BIN set, a missing executable is an error; without it, a
# missing one is replaced by `true` (the unit's syntax is still checked) and said so.
# Without systemd-analyze on the machine: a note, exit 0.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
units=(lmt.target lmt-separate.target lmt-telemetry.service lmt-weather.service lmt-plant.service lmt-ephemeris.service lmt-axis-controller.service
  lmt-mirror-controller.service lmt-drive.service lmt-indi.service lmt-web.service lmt-eop-refresh.service
  lmt-eop-refresh.timer lmt-roudi.service)
# The daemons that take the shared-memory drop-in (shm.conf) with lmt-roudi.service.
shm_units=(lmt-telemetry.service lmt-weather.service lmt-plant.service lmt-ephemeris.service lmt-axis-controller.service
  lmt-mirror-controller.service)
max_exposure=2.5

if ! command -v systemd-analyze >/dev/null 2>&1; then
  echo "verify.sh: systemd-analyze not found; the units were not checked"
  exit 0
fi

bin="${LMT_BIN:-$repo/build/release/bin}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

for unit in "${units[@]}"; do
  [ -f "$here/$unit" ] || { echo "verify.sh: $here/$unit is missing" >&2; exit 1; }
  cp "$here/$unit" "$tmp/$unit"
  case "$unit" in
    *.service) ;;
    *) continue ;;
  esac
  name="${unit%.service}"
  if [ "$unit" = lmt-indi.service ]; then
    # indiserver is Debian's (/usr/bin); the driver is an argument, which verify does not check.
    if [ ! -x /usr/bin/indiserver ]; then
      echo "verify.sh: /usr/bin/indiserver not installed; checking $unit with $(type -P true) as its ExecStart"
      sed -i -e "s#^ExecStart=/usr/bin/indiserver#ExecStart=$(type -P true)#" "$tmp/$unit"
    fi
    continue
  fi
  if [ "$unit" = lmt-roudi.service ]; then
    # iox-roudi is Debian's (package iceoryx, /usr/bin).
    if [ ! -x /usr/bin/iox-roudi ]; then
      echo "verify.sh: /usr/bin/iox-roudi not installed; checking $unit with $(type -P true) as its ExecStart"
      sed -i -e "s#^ExecStart=/usr/bin/iox-roudi#ExecStart=$(type -P true)#" "$tmp/$unit"
    fi
    continue
  fi
  if [ "$unit" = lmt-eop-refresh.service ]; then
    # curl and mv are the system's (curl may not be installed: then `true`); the check runs lmt-sim.
    if [ ! -x /usr/bin/curl ]; then
      echo "verify.sh: /usr/bin/curl not installed; checking $unit with $(type -P true) in its place"
      sed -i -e "s#^ExecStart=/usr/bin/curl #ExecStart=$(type -P true) #" "$tmp/$unit"
    fi
    name=lmt-sim
  fi
  exe="$bin/$name"
  if [ ! -x "$exe" ]; then
    if [ -n "${LMT_BIN:-}" ]; then
      echo "verify.sh: $exe is missing or not executable (LMT_BIN=$LMT_BIN)" >&2
      exit 1
    fi
    exe="$(type -P true)"
    echo "verify.sh: $bin/$name not built; checking $unit with $exe as its ExecStart"
  fi
  sed -i -e "s#^ExecStart=/usr/local/bin/$name\\( .*\\)\\?\$#ExecStart=$exe\\1#" "$tmp/$unit"
  if ! grep -q "^ExecStart=$exe\\( .*\\)\\?\$" "$tmp/$unit"; then
    echo "verify.sh: $unit: expected 'ExecStart=/usr/local/bin/$name ...'" >&2
    exit 1
  fi
done

# The realtime settings the loop needs (issue 11): every service may raise its DDS receive
# thread (LimitRTPRIO, --rt-recv); the plant (alone or in lmt-drive) its step thread and its locked memory.
for unit in "${units[@]}"; do
  case "$unit" in lmt-indi.service | lmt-web.service | lmt-eop-refresh.service | lmt-roudi.service | *.target | *.timer) continue ;; esac
  for want in '^LimitRTPRIO=[0-9]' '^CPUSchedulingPolicy=' '^ExecStart=.* --rt-recv'; do
    grep -q -- "$want" "$here/$unit" || { echo "verify.sh: $unit: no line matching '$want'" >&2; exit 1; }
  done
done
for unit in lmt-plant.service lmt-drive.service; do
  for want in '^LimitMEMLOCK=infinity' '^ExecStart=.* --rt-priority [1-9][0-9]* --mlock'; do
    grep -q -- "$want" "$here/$unit" || { echo "verify.sh: $unit: no line matching '$want'" >&2; exit 1; }
  done
done

# indiserver listens on every address (1.9.9 has no bind option): the unit talks to localhost only.
for want in '^IPAddressDeny=any$' '^IPAddressAllow=localhost$' '^ExecStart=/usr/bin/indiserver .*/usr/local/bin/indi_lmt_telescope$'; do
  grep -q -- "$want" "$here/lmt-indi.service" || { echo "verify.sh: lmt-indi.service: no line matching '$want'" >&2; exit 1; }
done

# Hardening (issue 26): every service as the lmt user, with the settings below; the daemons that
# feed systemd's watchdog (common/service/notify.hpp) as Type=notify with WatchdogSec; lmt-web
# (its loop does not feed one yet) Type=notify without.
hardening=('^User=lmt$' '^Group=lmt$' '^UMask=0077$' '^NoNewPrivileges=yes$' '^CapabilityBoundingSet=$'
  '^ProtectSystem=strict$' '^ProtectHome=yes$' '^PrivateTmp=yes$' '^PrivateDevices=yes$'
  '^ProtectKernelTunables=yes$' '^ProtectKernelModules=yes$' '^ProtectKernelLogs=yes$'
  '^ProtectControlGroups=yes$' '^ProtectClock=yes$' '^ProtectHostname=yes$' '^RestrictNamespaces=yes$'
  '^LockPersonality=yes$' '^RestrictSUIDSGID=yes$' '^MemoryDenyWriteExecute=yes$'
  '^RestrictAddressFamilies=AF_INET\( AF_INET6\)\? AF_UNIX AF_NETLINK$' '^SystemCallFilter=@system-service$'
  '^SystemCallArchitectures=native$')
for unit in "${units[@]}"; do
  case "$unit" in *.service) ;; *) continue ;; esac
  for want in "${hardening[@]}"; do
    # iox-roudi's unix sockets are in /tmp, and it speaks to no network (AF_UNIX alone).
    [ "$unit" = lmt-roudi.service ] && case "$want" in '^PrivateTmp=yes$' | '^RestrictAddressFamilies='*) continue ;; esac
    grep -q -- "$want" "$here/$unit" || { echo "verify.sh: $unit: no line matching '$want'" >&2; exit 1; }
  done
  case "$unit" in
    lmt-eop-refresh.service) wants=('^Type=oneshot$') ;;
    lmt-roudi.service) wants=('^Type=exec$' '^PrivateTmp=no$' '^RemoveIPC=no$' '^RestrictAddressFamilies=AF_UNIX$' '^ExecStart=/usr/bin/iox-roudi -c /etc/lmt/iceoryx/roudi_config.toml ') ;;
    lmt-indi.service) wants=('^Type=notify$' '^NotifyAccess=all$' '^WatchdogSec=[1-9]') ;;  # the driver, indiserver's child
    *) wants=('^Type=notify$' '^NotifyAccess=main$' '^WatchdogSec=[1-9]') ;;
  esac
  for want in "${wants[@]}"; do
    grep -q -- "$want" "$here/$unit" || { echo "verify.sh: $unit: no line matching '$want'" >&2; exit 1; }
  done
done
for unit in lmt-web.service; do
  for want in '^IPAddressDeny=any$' '^IPAddressAllow=localhost$' '^ExecStart=.* --http 127\.0\.0\.1:'; do
    grep -q -- "$want" "$here/$unit" || { echo "verify.sh: $unit: no line matching '$want'" >&2; exit 1; }
  done
done

# The lmt user the units run as: deploy/sysusers.d/lmt.conf, applied to an empty root.
sysusers="$repo/deploy/sysusers.d/lmt.conf"
if command -v systemd-sysusers >/dev/null 2>&1; then
  mkdir -p "$tmp/root/etc"
  systemd-sysusers --root="$tmp/root" "$sysusers" >"$tmp/sysusers.out" 2>&1 ||
    { cat "$tmp/sysusers.out" >&2; echo "verify.sh: systemd-sysusers $sysusers failed" >&2; exit 1; }
  grep -q '^lmt:x:[0-9]*:[0-9]*:[^:]*:/var/lib/lmt:/usr/sbin/nologin$' "$tmp/root/etc/passwd" ||
    { echo "verify.sh: $sysusers: no system user lmt (home /var/lib/lmt, no login) in the result" >&2; exit 1; }
  grep -q '^lmt:x:[0-9]*:' "$tmp/root/etc/group" || { echo "verify.sh: $sysusers: no group lmt" >&2; exit 1; }
else
  echo "verify.sh: systemd-sysusers not found; $sysusers was not checked"
fi

# Exposure: systemd-analyze security's overall rating of each service, at most $max_exposure.
for unit in "${units[@]}"; do
  case "$unit" in *.service) ;; *) continue ;; esac
  out="$tmp/security-$unit.out"
  systemd-analyze security --offline=true --no-pager "$tmp/$unit" >"$out" 2>&1 || true
  score="$(sed -n -e "s/^.*Overall exposure level for $unit: \([0-9][0-9.]*\) .*\$/\1/p" "$out")"
  if [ -z "$score" ]; then
    sed -e "s|$tmp/||g" "$out" >&2
    echo "verify.sh: $unit: no exposure level from systemd-analyze security" >&2
    exit 1
  fi
  if awk -v s="$score" -v m="$max_exposure" 'BEGIN { exit !(s > m) }'; then
    grep -E '✗' "$out" >&2 || true
    echo "verify.sh: $unit: exposure $score, above $max_exposure" >&2
    exit 1
  fi
  printf 'verify.sh: exposure %-30s %s\n' "$unit" "$score"
done

# The shared-memory drop-in: what it must say, and each daemon with it merged still rated.
shm="$here/shm.conf"
for want in '^Requires=lmt-roudi.service$' '^After=lmt-roudi.service$' '^PrivateTmp=no$' '^RemoveIPC=no$' \
  '^Environment=CYCLONEDDS_URI=file:///etc/lmt/cyclonedds.xml,file:///etc/lmt/cyclonedds-shm.xml$'; do
  grep -q -- "$want" "$shm" || { echo "verify.sh: shm.conf: no line matching '$want'" >&2; exit 1; }
done
for unit in "${shm_units[@]}"; do
  mkdir -p "$tmp/shm"
  cat "$tmp/$unit" "$shm" >"$tmp/shm/$unit"  # later assignments win, as a drop-in's do
  out="$tmp/security-shm-$unit.out"
  systemd-analyze security --offline=true --no-pager "$tmp/shm/$unit" >"$out" 2>&1 || true
  score="$(sed -n -e "s/^.*Overall exposure level for $unit: \([0-9][0-9.]*\) .*\$/\1/p" "$out")"
  [ -n "$score" ] || { sed -e "s|$tmp/||g" "$out" >&2; echo "verify.sh: $unit with shm.conf: no exposure level" >&2; exit 1; }
  if awk -v s="$score" -v m="$max_exposure" 'BEGIN { exit !(s > m) }'; then
    echo "verify.sh: $unit with shm.conf: exposure $score, above $max_exposure" >&2
    exit 1
  fi
  printf 'verify.sh: exposure %-30s %s (with shm.conf)\n' "$unit" "$score"
done

# verify exits non-zero on errors; warnings (printed) are failures too, so that they get fixed.
out="$tmp/verify.out"
status=0
(cd "$tmp" && systemd-analyze verify "${units[@]/#/$tmp/}") >"$out" 2>&1 || status=$?
if [ -s "$out" ]; then
  sed -e "s|$tmp/||g" "$out"
  [ "$status" -ne 0 ] || status=1
fi
if [ "$status" -ne 0 ]; then
  echo "verify.sh: systemd-analyze verify failed (status $status)" >&2
  exit "$status"
fi
echo "verify.sh: ${units[*]}: ok"
