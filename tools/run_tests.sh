#!/usr/bin/env bash
# README command 2: install what is missing, build, and run every test — in a release build and
# again under AddressSanitizer + UndefinedBehaviorSanitizer — then the rt/ concurrency tests under
# ThreadSanitizer, then a 45 s libFuzzer run of the Vicon parser. GPU-labelled tests are skipped
# here (this machine has no GPU; tools/device_tests.sh runs them on the GPU machine).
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
# libFuzzer (realtime.md §7: fuzz the mocap parser in CI, briefly): the Vicon datagram parser and
# frame sequencer under ASan + UBSan with their invariants (tests/fuzz/vicon_fuzz.cc), built by
# clang-16 in its own build dir, 45 s from a generated seed corpus. A crash, a sanitizer report or
# a broken invariant fails the run; the log's tail and the crashing input are kept in build-fuzz/.
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++-16 \
  -DCMAKE_CUDA_COMPILER= -DPI2RH_FUZZ=ON >/dev/null
cmake --build build-fuzz --target vicon_fuzz -j"$jobs"
rm -rf build-fuzz/vicon_corpus
python3 tests/fuzz/vicon_seeds.py build-fuzz/vicon_corpus
if ! build-fuzz/tests/fuzz/vicon_fuzz -max_total_time=45 -max_len=4096 -timeout=10 \
    -print_final_stats=1 -artifact_prefix=build-fuzz/ build-fuzz/vicon_corpus \
    2>build-fuzz/vicon_fuzz.log; then
  tail -n 60 build-fuzz/vicon_fuzz.log
  echo "vicon_fuzz failed (log: build-fuzz/vicon_fuzz.log)" >&2
  exit 1
fi
grep -E '^(Done|stat::)' build-fuzz/vicon_fuzz.log
