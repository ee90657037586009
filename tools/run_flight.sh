#!/usr/bin/env bash
# README command 1: install what is missing, build, and fly the paper's task once in real time
# through the flight pipeline against the simulated vehicle (`pi2rh sim-vehicle`, started by
# `pi2rh fly` as a child process; Vicon UDP, CRTP and truth telemetry over loopback). Extra
# arguments go to `pi2rh fly`. SCHED_FIFO and mlockall need root or CAP_SYS_NICE + CAP_IPC_LOCK;
# without them the flight runs anyway and says so once.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build --target pi2rh -j"$(nproc)"
./build/apps/pi2rh fly --task configs/tasks/paper.yaml --controller configs/controllers/default.yaml \
  --model analytic "$@"
