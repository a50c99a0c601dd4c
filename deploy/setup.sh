#!/usr/bin/env bash
# Installs, with apt-get, the Debian packages the project builds and runs with, if any is missing.
set -euo pipefail

packages=(
  build-essential cmake pkg-config ninja-build
  libeigen3-dev libspdlog-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  liberfa-dev
  cyclonedds-dev cyclonedds-tools
  libsqlite3-dev
  gnuplot-nox
  clang libclang-rt-14-dev
  rt-tests stress-ng python3 time
  nftables iproute2
  libcpp-httplib-dev libssl-dev zlib1g-dev libbrotli-dev nodejs
  chromium chromium-driver python3-selenium
  libindi-dev indi-bin libnova-dev
  openssl libddsc0debian  # DDS Security: pki.sh, the keystore checks, the plugins
  python3-astropy  # tests only: an independent pipeline for the Moon and the planets (tests/unit/test_bodies.cpp)
  libsystemd-dev systemd  # sd_notify (common/service/notify.cpp); systemd-analyze (deploy/systemd/verify.sh)
  iceoryx util-linux  # iox-roudi for stack.sh --shm (Cyclone's shared memory); unshare for its test
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# lmt-web's uPlot comes through npm (services/web/package-lock.json): NodeSource's nodejs carries
# npm, Debian's does not.
command -v npm >/dev/null || missing+=(npm)
[ ${#missing[@]} -eq 0 ] && exit 0

echo "setup: installing ${missing[*]}" >&2
sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "setup: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  sudo_cmd=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
