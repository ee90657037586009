#!/usr/bin/env bash
# README command 2: install what is missing, build, and run every test — in a release build and
# again under AddressSanitizer + UndefinedBehaviorSanitizer. GPU-labelled tests are skipped here
# (this machine has no GPU; tools/device_tests.sh runs them on the GPU machine).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/deps.sh
jobs="$(nproc)"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$jobs"
ctest --test-dir build --output-on-failure -LE gpu -j"$jobs"
cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPI2RH_SANITIZE=ON >/dev/null
cmake --build build-asan -j"$jobs"
ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-asan --output-on-failure -LE gpu -j"$jobs"
