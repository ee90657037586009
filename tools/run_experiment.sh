#!/usr/bin/env bash
# README command 1: install what is missing, build, and fly the paper's task in lockstep
# simulation (5 trials, analytic model, pi2rh's default controller: the paper's settings plus the
# terminal cost and stall escape of configs/controllers/default.yaml). Extra arguments go to
# `pi2rh experiment` (flags win over the controller file; --controller
# configs/controllers/paper_analytic.yaml flies the paper's settings alone).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build --target pi2rh -j"$(nproc)"
./build/apps/pi2rh experiment --task configs/tasks/paper.yaml --model analytic --trials 5 \
  --controller configs/controllers/default.yaml "$@"
