#!/usr/bin/env bash
# Runs the GPU-labelled tests on the GPU machine. The device machine has CUDA but not the Debian
# -dev packages, so the binaries are built here (portable x86-64, sm_90) and carried:
#   cmake -S . -B build-gpu -G Ninja -DPI2RH_NATIVE=OFF && cmake --build build-gpu --target gpu_parity_test
# then, on the device: bash tools/device_tests.sh
set -euo pipefail
cd "$(dirname "$0")/.."
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader || true
status=0
for t in build-gpu/tests/gpu/gpu_parity_test; do
  echo "== $t"
  "$t" --success=false || status=1
done
exit $status
