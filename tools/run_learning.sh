#!/usr/bin/env bash
# The learned-dynamics pipeline of the paper, end to end in lockstep simulation:
#   1. fly 8 + 5 trials with the analytic model to collect logs,
#   2. train LWPR on them (the paper's inputs, and with velocities added), printing the learning
#      curve and Table 1 (analytic vs LWPR propagation error on held-out flights),
#   3. fly 5 trials with each learned model (mean prediction) and print Table 3.
# Every flight uses pi2rh's default controller (configs/controllers/default.yaml: the paper's
# settings would stall in front of the paper task's gates). Takes about 10 minutes on a 2-core
# machine. Outputs go to runs/learning/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build --target pi2rh -j"$(nproc)"
pi2rh=./build/apps/pi2rh
out=runs/learning
mkdir -p "$out"
ctl=(--controller configs/controllers/default.yaml)
$pi2rh experiment "${ctl[@]}" --trials 8 --seed 100 --out "$out/flights_a" --no-plots
$pi2rh experiment "${ctl[@]}" --trials 5 --seed 1 --out "$out/flights_b" --no-plots
$pi2rh train --logs "$out/flights_a" "$out/flights_b" --out "$out/lwpr_paper.model" --epochs 2
$pi2rh train --logs "$out/flights_a" "$out/flights_b" --out "$out/lwpr_vel.model" --epochs 2 \
  --inputs roll,pitch,yaw,thrust,vx,vy,vz
status=0
$pi2rh experiment "${ctl[@]}" --model "lwpr:$out/lwpr_paper.model" --trials 5 --out "$out/fly_lwpr_paper" || status=$?
$pi2rh experiment "${ctl[@]}" --model "lwpr:$out/lwpr_vel.model" --trials 5 --out "$out/fly_lwpr_vel" || status=$?
exit $status
