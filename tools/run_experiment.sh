#!/usr/bin/env bash
# README command 1: install what is missing, build, and fly the paper's task in lockstep
# simulation (5 trials, analytic model). Extra arguments go to `pi2rh experiment`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build --target pi2rh -j"$(nproc)"
./build/apps/pi2rh experiment --task configs/tasks/paper.yaml --model analytic --trials 5 "$@"
