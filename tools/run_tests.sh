#!/usr/bin/env bash
# README command 2: install what is missing, build, and run every test — in a release build and
# again under AddressSanitizer + UndefinedBehaviorSanitizer — then the rt/ concurrency tests under
# ThreadSanitizer. GPU-labelled tests are skipped here (this machine has no GPU;
# tools/device_tests.sh runs them on the GPU machine).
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
# ThreadSanitizer (issue 6): only rt_test (channels, histogram, timer and thread set-up under
# producer/consumer stress), built by clang-16 in its own build dir. CUDA is left out there
# (an empty CMAKE_CUDA_COMPILER skips check_language). A TSan report fails the run.
cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++-16 \
  -DCMAKE_CUDA_COMPILER= -DPI2RH_TSAN=ON >/dev/null
cmake --build build-tsan --target rt_test -j"$jobs"
TSAN_OPTIONS=halt_on_error=1:external_symbolizer_path=/usr/bin/addr2line \
  ctest --test-dir build-tsan --output-on-failure -R '^rt_test$'
