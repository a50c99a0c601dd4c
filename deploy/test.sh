#!/usr/bin/env bash
# Runs every test: installs what is missing, builds the Release tree (build/release), an
# AddressSanitizer + UndefinedBehaviorSanitizer tree of the unit tests (build/asan) and the
# libFuzzer target (build/fuzz, clang), runs ctest in all three (the fuzzer for 60 s). The exit
# status is the tests' verdict.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/setup.sh

jobs=$(nproc)
# Ninja (deploy/setup.sh) keeps both cores compiling where make waits for a target's libraries;
# a tree configured before with another generator keeps it.
generator() { [ -f "$1/CMakeCache.txt" ] || echo "-GNinja"; }
cmake -S . -B build/release $(generator build/release) -DCMAKE_BUILD_TYPE=Release
cmake --build build/release -j "$jobs"

# libFuzzer over every parser of outside input (tests/fuzz/README.md): clang, a tree of its own.
cmake -S . -B build/fuzz $(generator build/fuzz) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DLMT_FUZZ=ON -DLMT_BUILD_BENCH=OFF
cmake --build build/fuzz -j "$jobs" --target fuzz_inputs

# The fuzzer's fixed 60 s run on one core while the sanitizer tree builds, niced, on what is left
# (the fuzzer keeps its core: its budget is time, not executions); its output after the build.
fuzz_log=build/fuzz/ctest-fuzz.log
setsid ctest --test-dir build/fuzz -L fuzz --output-on-failure >"$fuzz_log" 2>&1 &
fuzz_pid=$!  # its own process group: ctest and the fuzzer, stopped together if the build fails
trap 'kill -- -"$fuzz_pid" 2>/dev/null || true' EXIT
# -g1: the line tables a sanitizer's stack trace needs, without the full debug information, which
# costs this tree a fifth of its compile time (gcc 12: test_control.cpp 73 s with -g, 61 s with -g1).
cmake -S . -B build/asan $(generator build/asan) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DLMT_SANITIZE=ON -DLMT_BUILD_BENCH=OFF \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1"
nice -n 10 cmake --build build/asan -j "$jobs" --target unit_tests
status=0
wait "$fuzz_pid" || status=1
trap - EXIT
cat "$fuzz_log"

ctest --test-dir build/release --output-on-failure -j "$jobs" || status=1
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build/asan -L unit --output-on-failure -j "$jobs" || status=1
exit "$status"
