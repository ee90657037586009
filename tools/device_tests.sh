#!/usr/bin/env bash
# The GPU tests, the CUDA benchmark and the paper's Tables 3-4 on the device machine. The device
# machine has the CUDA runtime but not the Debian -dev packages (yaml-cpp), so everything is built
# here (portable x86-64, sm_90) and carried:
#
#   here:   bash tools/device_tests.sh stage DIR     # build, train the LWPR models, copy into DIR
#           (DIR must lie in the checkout the device tool sends and be git-ignored, e.g. .gpu;
#            then call the device tool with carry [DIR] and command `bash DIR/device_tests.sh run`)
#   device: bash DIR/device_tests.sh run [all|tests|bench|tables|tables2]   (default all)
#
# tests:  nvidia-smi, kernel resource usage, the GPU tests (equivalence with the CPU backend for
#         analytic, LWPR mean, M = 4 and M = 32 on both kernels; determinism; an injected CUDA
#         failure), compute-sanitizer memcheck on a subset.
# bench:  `pi2rh bench --backend cuda`, T = 50: analytic M = 1, and LWPR with the paper's sizes
#         (15/15/24 receptive fields) for K in {1000, 4000, 16000, 65536} x M in {1, 4, 8, 16, 32},
#         on the fast kernel; the plain kernel at K = 1000 and 16000 for comparison.
# tables: tools/run_paper_tables.sh --backend cuda on the model trained as tools/run_learning.sh
#         does (paper's inputs): Table 3 and Table 4 for Table 2's six settings and the LWPR mean.
# tables2 (not in all): the same rows with sigma^2 the confidence bound squared, and the model
#         with velocities added (mean, M = 1 and 4, on the plain kernel): which variance to make
#         the default, and whether sub-rollouts save the velocity-input model.
# Last printed: the tables (or the bench table). Logs and JSON go to $OUT (at most 8 files).
set -euo pipefail
mode=${1:-run}

if [[ $mode == stage ]]; then
  dest=$(realpath -m "${2:?stage needs a destination folder}")
  cd "$(dirname "$0")/.."
  cmake -S . -B build-gpu -G Ninja -DCMAKE_BUILD_TYPE=Release -DPI2RH_NATIVE=OFF >/dev/null
  cmake --build build-gpu --target pi2rh gpu_optimizer_test gpu_parity_test gpu_plain_sampled_test -j2
  mkdir -p "$dest/bin" "$dest/lib"
  cp build-gpu/apps/pi2rh build-gpu/tests/gpu/gpu_optimizer_test build-gpu/tests/gpu/gpu_parity_test \
    build-gpu/tests/gpu/gpu_plain_sampled_test \
    "$dest/bin/"
  # Shared libraries the device image may lack (yaml-cpp and the C++ runtime's newer parts).
  for lib in $(ldd build-gpu/apps/pi2rh | awk '/yaml-cpp/ {print $3}'); do cp -L "$lib" "$dest/lib/"; done
  rm -rf "$dest/configs" && cp -r configs "$dest/configs"
  cp tools/device_tests.sh tools/run_paper_tables.sh "$dest/"
  pi2rh=./build-gpu/apps/pi2rh
  # The learned models of the experiment, trained as tools/run_learning.sh does: 8 + 5 analytic
  # flights (CPU backend), LWPR on the paper's inputs and with velocities added.
  if [[ ! -s $dest/lwpr_paper.model || ! -s $dest/lwpr_vel.model ]]; then
    flights=build-gpu/stage_flights
    $pi2rh experiment --trials 8 --seed 100 --out $flights/a --no-plots >/dev/null || true
    $pi2rh experiment --trials 5 --seed 1 --out $flights/b --no-plots >/dev/null || true
    $pi2rh train --logs $flights/a $flights/b --out "$dest/lwpr_paper.model" --epochs 2 | tail -2
    $pi2rh train --logs $flights/a $flights/b --out "$dest/lwpr_vel.model" --epochs 2 \
      --inputs roll,pitch,yaw,thrust,vx,vy,vz | tail -2
  fi
  # The benchmark's model with the paper's sizes (pi2rh bench builds it where it is missing).
  if [[ ! -s $dest/bench_paper.model ]]; then
    $pi2rh bench --paper-model "$dest/bench_paper.model" --rollouts 32 --iterations 200 \
      --json "" | head -1
  fi
  du -sh "$dest"
  exit 0
fi

what=${2:-all}
here=$(cd "$(dirname "$0")" && pwd)
out=${OUT:-/tmp/pi2rh_device_out}
mkdir -p "$out"
export LD_LIBRARY_PATH="$here/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
cd "$here"
status=0
log="$out/device_tests.log"

run_tests() {
  nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm --format=csv,noheader || true
  ldd bin/pi2rh | grep -i "not found" && { echo "missing libraries"; exit 1; }
  if command -v cuobjdump >/dev/null; then  # registers, stack and spills per kernel
    cuobjdump -res-usage bin/gpu_optimizer_test 2>/dev/null |
      grep -A1 -E "Function .*(rollout|sampled|fast|weights|update[a-z_]*)_kernel" |
      sed -E 's/Function _Z[^ ]*(rollout|sampled|fast|weights|update[a-z_]*)_kernel(I[^:]*)?:/\1_kernel/' |
      grep -o "^[a-z_]*kernel\|REG:[0-9]*\|STACK:[0-9]*\|LOCAL:[0-9]*" | paste -sd' ' |
      sed 's/ \([a-z_]*kernel\)/\n\1/g' || true
  fi
  for t in gpu_parity_test gpu_plain_sampled_test gpu_optimizer_test; do
    echo "== $t"
    rc=0
    "bin/$t" --success=false >"$out/$t.tmp" 2>&1 || rc=$?
    cat "$out/$t.tmp" >>"$log"
    grep -E "worst|fields|test cases|assertions|ERROR|FAILED|mismatch|host .*device" "$out/$t.tmp" | head -90 || true
    rm -f "$out/$t.tmp"
    [[ $rc -eq 0 ]] || { echo "$t exited $rc"; status=1; }
  done
  if command -v compute-sanitizer >/dev/null; then
    echo "== compute-sanitizer memcheck (reproducibility and injected-failure cases)"
    # API errors are not reported: the injected-failure case makes one on purpose.
    timeout 150 compute-sanitizer --tool memcheck --report-api-errors no --error-exitcode 9 \
      bin/gpu_optimizer_test \
      -tc='*reproducible*,*injected*' >"$out/memcheck.log" 2>&1 && echo "memcheck: clean" ||
      { echo "memcheck: rc $?"; tail -20 "$out/memcheck.log"; status=1; }
  fi
}

run_bench() {
  echo "== bench (fast kernel; the plain kernel for comparison)"
  local b="bin/pi2rh bench --backend cuda --iterations 1000"
  {
    $b --model analytic --rollouts 1000 4000 16000 65536 --json "$out/bench_cuda_analytic.json"
    $b --paper-model bench_paper.model --rollouts 1000 4000 16000 65536 \
      --subrollouts 1 4 8 16 32 --json "$out/bench_cuda_lwpr.json"
    $b --paper-model bench_paper.model --rollouts 1000 16000 --subrollouts 1 32 \
      --cuda-kernel plain --json "$out/bench_cuda_plain_lwpr.json"
    $b --model analytic --rollouts 1000 16000 --cuda-kernel plain --json "" 
  } 2>&1 | tee "$out/bench.txt" || status=1
}

run_tables() {
  echo "== Tables 3 and 4 (tools/run_paper_tables.sh --backend cuda, model lwpr_paper.model)"
  local dir=/tmp/pi2rh_tables
  rm -rf "$dir"
  bash run_paper_tables.sh --backend cuda --model lwpr_paper.model --bin bin/pi2rh \
    --out "$dir" 2>&1 | tee "$out/tables.txt" || status=1
  cp "$dir/tables.json" "$out/" 2>/dev/null || true
}

run_tables2() {
  echo "== Tables 3 and 4 with the confidence bound, and the velocity-input model"
  local dir=/tmp/pi2rh_tables2
  rm -rf "$dir"
  {
    bash run_paper_tables.sh --backend cuda --model lwpr_paper.model --bin bin/pi2rh \
      --variance confidence --rows 1,4,8,16,32 --out "$dir/confidence"
    bash run_paper_tables.sh --backend cuda --model lwpr_vel.model --bin bin/pi2rh \
      --rows mean,1,4 --out "$dir/velocity"
  } 2>&1 | tee "$out/tables2.txt" || status=1
  cp "$dir/confidence/tables.json" "$out/tables2_confidence.json" 2>/dev/null || true
  cp "$dir/velocity/tables.json" "$out/tables2_velocity.json" 2>/dev/null || true
}

case $what in
  tests) run_tests ;;
  bench) run_bench ;;
  tables) run_tables ;;
  tables2) run_tables2 ;;
  all) run_tests; run_bench; run_tables ;;
  *) echo "device_tests.sh: run [all|tests|bench|tables|tables2]" >&2; exit 2 ;;
esac
exit $status
