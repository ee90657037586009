#!/usr/bin/env bash
# Runs the pi2rh binary on good and bad command lines and checks each exit code exactly:
# 0 ok, 1 runtime failure, 2 bad input or config (apps/cli.h). Usage: cli_exit_codes.sh PI2RH TMPDIR
set -u
pi2rh=$1
tmp=$2
rm -rf "$tmp" && mkdir -p "$tmp"
fails=0
expect() {
  local want=$1
  shift
  "$pi2rh" "$@" >"$tmp/out" 2>"$tmp/err"
  local got=$?
  if [[ $got -ne $want ]]; then
    echo "FAIL: pi2rh $* exited $got, expected $want"; sed 's/^/  stderr: /' "$tmp/err" | head -3
    fails=$((fails + 1))
  elif [[ $want -ne 0 && ! -s $tmp/err ]]; then
    echo "FAIL: pi2rh $* exited $got without a message on stderr"; fails=$((fails + 1))
  else
    echo "ok ($got): pi2rh $*"
  fi
}
# As expect, and stderr must match the extended regular expression $2.
expect_msg() {
  local want=$1 pattern=$2
  shift 2
  expect "$want" "$@"
  if ! grep -Eq "$pattern" "$tmp/err"; then
    echo "FAIL: pi2rh $* did not say /$pattern/ on stderr"; sed 's/^/  stderr: /' "$tmp/err" | head -3
    fails=$((fails + 1))
  fi
}
printf 'laps: 1\nmax_time_s: 0.4\narena: {x_m: [-3, 3], y_m: [-3, 3]}\nwaypoints_m: [[0, 0, 1], [2, 0, 1]]\n' >"$tmp/short.yaml"
printf 'rollouts: 1000\nseed: 3\n' >"$tmp/controller.yaml"
printf 'rollouts: [1, 2]\n' >"$tmp/nonscalar.yaml"
printf 'not a model\n' >"$tmp/bad.model"

expect 0 --help
expect 0 experiment --help
expect 2
expect 2 fly-to-the-moon
expect 2 experiment --bogus
expect 2 experiment --rollouts -5
expect 2 experiment --rollouts many
expect 2 experiment --trials 0
expect 2 experiment --noise-std 1 2
expect 2 experiment --task "$tmp/missing.yaml"
expect 2 experiment --model quantum
expect 2 experiment --model "lwpr:$tmp/bad.model"
expect 2 experiment --model "lwpr:$tmp/missing.model"
expect 2 experiment --controller "$tmp/nonscalar.yaml"
expect 2 experiment --controller "$tmp/controller.yaml" --lambda 0
expect 2 train --out "$tmp/m.model"
expect 2 train --logs "$tmp/no_such_run" --out "$tmp/m.model"
expect 2 bench --iterations 5
expect 2 bench --model "lwpr:$tmp/bad.model"
expect 2 experiment --backend quantum
expect 2 bench --backend quantum
# --backend cuda without a GPU (or in a build without CUDA) is a start-up config error that names
# the reason; on a machine with a GPU it would run, so it is only expected where nvidia-smi is absent.
if ! command -v nvidia-smi >/dev/null 2>&1; then
  expect_msg 2 'backend cuda: (no usable CUDA device|this build has no CUDA)' experiment --backend cuda \
    --trials 1 --no-plots --out "$tmp/cuda_run"
  expect_msg 2 'backend cuda: (no usable CUDA device|this build has no CUDA)' bench --backend cuda
  printf 'backend: cuda\n' >"$tmp/cuda.yaml"
  expect_msg 2 'backend cuda: (no usable CUDA device|this build has no CUDA)' experiment \
    --controller "$tmp/cuda.yaml" --trials 1 --no-plots --out "$tmp/cuda_run"
  # The default controller (per_step, terminal cost, stall escape) runs on cuda too: only the
  # missing device stops it.
  expect_msg 2 'backend cuda: (no usable CUDA device|this build has no CUDA)' experiment \
    --controller configs/controllers/default.yaml --backend cuda --trials 1 --no-plots \
    --out "$tmp/cuda_run"
fi
# Fault flags and the safety file: a wrong count or an out-of-range value is bad input.
expect 2 experiment --stall 1
expect 2 experiment --stall 1,-100
expect_msg 2 "faults.dropout" experiment --mocap-dropout 1,500
expect_msg 2 "gust.force_n" experiment --gust 1,0.3,0,3,0
expect 2 experiment --fallback gpu
expect 2 experiment --safety "$tmp/missing.yaml"
printf 'handback_plans: 0\n' >"$tmp/badsafety.yaml"
expect_msg 2 "handback_plans" experiment --safety "$tmp/badsafety.yaml"
# The trapped timer: one setting, from --trap-time or the safety file's trap_time_s.
expect_msg 2 "trap_time_s" experiment --trap-time -1
printf 'trap_time_s: -1\n' >"$tmp/badtrap.yaml"
expect_msg 2 "trap_time_s" experiment --safety "$tmp/badtrap.yaml"
expect_msg 2 "unknown --weighting" experiment --weighting mppi
expect_msg 2 "layouts must be random:N" experiment --layouts grid:3
expect_msg 2 "terminal_weight" experiment --terminal-weight -1
expect_msg 2 "unknown --weighting" bench --weighting mppi
# A layout run whose layouts do not all complete (0.4 s each) is a runtime failure.
expect 1 experiment --task "$tmp/short.yaml" --layouts random:1 --rollouts 64 --no-plots --out "$tmp/lay"
# Sub-rollouts: the analytic model is deterministic; bad values are config errors before any flight.
expect_msg 2 'analytic model is deterministic: --subrollouts must be 1' experiment --subrollouts 4 \
  --trials 1 --no-plots --out "$tmp/m4"
expect_msg 2 'analytic model is deterministic' experiment --variance mixture --trials 1 --no-plots \
  --out "$tmp/m1"
expect_msg 2 'subrollouts must be in \[1, 32\]' experiment --subrollouts 40 --trials 1 --no-plots
expect_msg 2 "unknown --variance 'eq1'" experiment --variance eq1
expect_msg 2 "unknown --cuda-kernel 'fastest'" bench --cuda-kernel fastest
expect_msg 2 'analytic model is deterministic' bench --subrollouts 1 4
# Sampled sub-rollouts take per_step, the terminal cost and the stall escape; with the analytic
# model such a controller is refused for the model alone (deterministic), before any flight.
printf 'subrollouts: 4\nweighting: per_step\nterminal_weight: 30\nstall_time_s: 2\n' >"$tmp/sampled.yaml"
expect_msg 2 "analytic model is deterministic" experiment --controller "$tmp/sampled.yaml" \
  --trials 1 --no-plots --out "$tmp/sampled_run"
expect_msg 2 "analytic model is deterministic" fly --controller "$tmp/sampled.yaml" --out "$tmp/sampled_fly"
# fly's fault and safety flags: refused before anything starts.
expect 2 fly --stall 1 --out "$tmp/fly_bad"
expect_msg 2 "stall.duration_ms" fly --stall 1,-100 --out "$tmp/fly_bad"
expect 2 fly --optimizer-error 1 --out "$tmp/fly_bad"
expect 2 fly --fallback bogus --out "$tmp/fly_bad"
expect_msg 2 "file not found" fly --safety "$tmp/missing.yaml" --out "$tmp/fly_bad"
printf 'backend: gpu\n' >"$tmp/badbackend.yaml"
expect_msg 2 "key 'backend' must be cpu or cuda" experiment --controller "$tmp/badbackend.yaml"
# A trial that does not complete (0.4 s is too short for the leg) is a runtime failure.
expect 1 experiment --task "$tmp/short.yaml" --trials 1 --rollouts 64 --no-plots --out "$tmp/run"
# An output folder that cannot be created is a runtime failure.
expect 1 experiment --task "$tmp/short.yaml" --trials 1 --rollouts 64 --no-plots --out /proc/pi2rh/run
exit $((fails > 0))
