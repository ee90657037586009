#!/usr/bin/env bash
# The GPU tests and the CUDA benchmark on the device machine, in one call. The device machine has
# the CUDA runtime but not the Debian -dev packages (yaml-cpp), so everything is built here
# (portable x86-64, sm_90) and carried:
#
#   here:   bash tools/device_tests.sh stage DIR     # build, train a small LWPR model, copy into DIR
#           (DIR must lie in the checkout the device tool sends and be git-ignored, e.g. .gpu;
#            then call the device tool with carry [DIR] and command `bash DIR/device_tests.sh run`)
#   device: bash DIR/device_tests.sh run             # nvidia-smi, GPU tests, bench tables
#
# What `run` prints last is the benchmark table; full logs and JSON go to $OUT when it is set.
set -euo pipefail
mode=${1:-run}

if [[ $mode == stage ]]; then
  dest=$(realpath -m "${2:?stage needs a destination folder}")
  cd "$(dirname "$0")/.."
  cmake -S . -B build-gpu -G Ninja -DCMAKE_BUILD_TYPE=Release -DPI2RH_NATIVE=OFF >/dev/null
  cmake --build build-gpu --target pi2rh gpu_optimizer_test gpu_parity_test -j2
  mkdir -p "$dest/bin" "$dest/lib"
  cp build-gpu/apps/pi2rh build-gpu/tests/gpu/gpu_optimizer_test build-gpu/tests/gpu/gpu_parity_test \
    "$dest/bin/"
  # Shared libraries the device image may lack (yaml-cpp and the C++ runtime's newer parts).
  for lib in $(ldd build-gpu/apps/pi2rh | awk '/yaml-cpp/ {print $3}'); do cp -L "$lib" "$dest/lib/"; done
  rm -rf "$dest/configs" && cp -r configs "$dest/configs"
  # A learned model for the LWPR rows: one analytic flight, trained like tools/run_learning.sh.
  if [[ ! -s $dest/lwpr_paper.model ]]; then
    ./build-gpu/apps/pi2rh experiment --trials 3 --rollouts 256 --seed 100 --no-plots \
      --out build-gpu/stage_flight >/dev/null
    ./build-gpu/apps/pi2rh train --logs build-gpu/stage_flight --out "$dest/lwpr_paper.model" \
      --epochs 2 | tail -3
  fi
  cp tools/device_tests.sh "$dest/device_tests.sh"
  du -sh "$dest"
  exit 0
fi

here=$(cd "$(dirname "$0")" && pwd)
out=${OUT:-/tmp/pi2rh_device_out}
mkdir -p "$out"
export LD_LIBRARY_PATH="$here/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
cd "$here"
nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm --format=csv,noheader || true
ldd bin/pi2rh | grep -i "not found" && { echo "missing libraries"; exit 1; }
status=0
if command -v cuobjdump >/dev/null; then  # registers, stack and spills per kernel
  cuobjdump -res-usage bin/gpu_optimizer_test 2>/dev/null | grep -A1 -E "Function .*(rollout|weights|update)_kernel" |
    sed -E 's/Function _Z[^ ]*(rollout|weights|update)_kernel[^:]*/\1_kernel/' | grep -o "^[a-z_]*kernel\|REG:[0-9]*\|STACK:[0-9]*\|LOCAL:[0-9]*" | paste -sd' ' || true
fi
for t in gpu_parity_test gpu_optimizer_test; do
  echo "== $t"
  rc=0
  "bin/$t" --success=false >"$out/$t.log" 2>&1 || rc=$?
  grep -E "worst|fields|test cases|assertions|ERROR|FAILED|mismatch" "$out/$t.log" | head -40 || true
  [[ $rc -eq 0 ]] || { echo "$t exited $rc"; status=1; }
done
if command -v compute-sanitizer >/dev/null; then
  echo "== compute-sanitizer memcheck (reproducibility and injected-failure cases)"
  # API errors are not reported: the injected-failure case makes one on purpose.
  timeout 240 compute-sanitizer --tool memcheck --report-api-errors no --error-exitcode 9 \
    bin/gpu_optimizer_test \
    -tc='*reproducible*,*injected*' >"$out/memcheck.log" 2>&1 && echo "memcheck: clean" ||
    { echo "memcheck: rc $?"; tail -20 "$out/memcheck.log"; status=1; }
fi
echo "== bench"
for model in analytic lwpr:lwpr_paper.model; do
  name=${model%%:*}
  bin/pi2rh bench --backend cuda --model "$model" --rollouts 1000 4000 16000 65536 \
    --iterations 1000 --json "$out/bench_cuda_$name.json" 2>&1 | tee "$out/bench_cuda_$name.txt"
done
exit $status
