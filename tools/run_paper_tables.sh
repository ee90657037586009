#!/usr/bin/env bash
# The paper's Tables 3 and 4 (Williams, Rombokas & Daniel 2014) from its Table 2 settings, flown in
# lockstep simulation with `pi2rh experiment`:
#   analytic   K = 1000, 2 iterations per step
#   LWPR M = 1 (one sampled sub-rollout, as the paper's row) and M = 4: K = 1000, 2 iterations
#   LWPR M = 8: 1000, 1;  M = 16: 970, 1;  M = 32: 950, 1
# and, beside them, the LWPR mean model (M = 1, no sampling). 5 trials each. Prints Table 3 (time,
# total cost, cost per s, mean of the 8 closest passes, over completed trials; completed/crashed
# counts) and Table 4 (mean predicted variance of x'', y'', z'' along the flown trajectories), and
# writes both as JSON.
#
#   tools/run_paper_tables.sh --model FILE [--backend cpu|cuda] [--trials N] [--variance V]
#       [--rows analytic,mean,1,4,8,16,32] [--rollouts K] [--bin PATH] [--out DIR] [--seed S]
#       [--controller FILE] [--task FILE]
#
# --controller: the controller file the rows start from (default configs/controllers/default.yaml:
#   the paper's settings with per-step weighting plus the default's terminal cost and stall
#   escape; the paper's settings alone, configs/controllers/paper_analytic.yaml, are trapped in
#   front of the re-laid task's first gate). Each row's K, iterations, M and variance are flags,
#   which win over the file. --task: the task flown (default configs/tasks/paper.yaml).
#
# --model: a learned dynamics file (pi2rh train; tools/run_learning.sh makes lwpr_paper.model).
# --rollouts: use K rollouts for every LWPR row instead of Table 2's (a CPU without the GPU's speed).
# --bin: the pi2rh binary (default build/apps/pi2rh); run from the folder holding configs/.
set -euo pipefail
bin=build/apps/pi2rh
backend=cpu
trials=5
variance=mixture
rows=analytic,mean,1,4,8,16,32
rollouts=
model=
out=runs/paper_tables
seed=1
controller=configs/controllers/default.yaml
task=configs/tasks/paper.yaml
while [[ $# -gt 0 ]]; do
  case $1 in
    --model) model=$2; shift 2 ;;
    --backend) backend=$2; shift 2 ;;
    --trials) trials=$2; shift 2 ;;
    --variance) variance=$2; shift 2 ;;
    --rows) rows=$2; shift 2 ;;
    --rollouts) rollouts=$2; shift 2 ;;
    --bin) bin=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --controller) controller=$2; shift 2 ;;
    --task) task=$2; shift 2 ;;
    *) echo "run_paper_tables.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
[[ -x $bin ]] || { echo "run_paper_tables.sh: no pi2rh binary at $bin" >&2; exit 2; }
if [[ $rows != analytic && -z $model ]]; then
  echo "run_paper_tables.sh: --model FILE is needed for the LWPR rows" >&2
  exit 2
fi
mkdir -p "$out"
# name  model  rollouts  iterations  subrollouts  variance
settings() {
  echo "analytic analytic 1000 2 1 auto"
  echo "mean lwpr 1000 2 1 mean"
  echo "1 lwpr 1000 2 1 $variance"
  echo "4 lwpr 1000 2 4 $variance"
  echo "8 lwpr 1000 1 8 $variance"
  echo "16 lwpr 970 1 16 $variance"
  echo "32 lwpr 950 1 32 $variance"
}
ran=()
while read -r name kind k iters m var; do
  [[ ",$rows," == *",$name,"* ]] || continue
  spec=analytic
  if [[ $kind == lwpr ]]; then
    spec="lwpr:$model"
    [[ -n $rollouts ]] && k=$rollouts
  fi
  dir="$out/$name"
  echo "== $name: model $spec, K = $k, $iters iterations, M = $m, variance $var, backend $backend," \
    "controller $controller, task $task"
  # A trial that crashes makes the command exit 1; the table counts it.
  "$bin" experiment --controller "$controller" --task "$task" --model "$spec" \
    --trials "$trials" --rollouts "$k" --iterations "$iters" \
    --subrollouts "$m" --variance "$var" --backend "$backend" --seed "$seed" --no-plots \
    --out "$dir" >"$dir.log" 2>&1 || true
  if [[ ! -s $dir/summary.json ]]; then
    echo "   no summary (see $dir.log):"
    tail -3 "$dir.log"
    exit 1
  fi
  grep -E "^Table 3|over completed|Eq. 1|bound" "$dir.log" | sed 's/^/   /'
  ran+=("$name")
done < <(settings)

python3 - "$out" "${ran[@]}" <<'EOF'
import json, sys
out, names = sys.argv[1], sys.argv[2:]
paper3 = {"analytic": (37.05, 6943, 186.9, .23), "1": (35.39, 5734, 162.0, .19),
          "4": (34.91, 5869, 168.2, .30), "8": (47.14, 7274, 154.3, .29),
          "16": (49.40, 7492, 152.0, .32), "32": (52.13, 8523, 163.0, .33)}
paper4 = {"1": (.27, .39, 1.39), "32": (.20, .32, 1.14)}
label = {"analytic": "analytic", "mean": "LWPR mean (M=1, no sampling)"}
rows = []
for n in names:
    s = json.load(open(f"{out}/{n}/summary.json"))
    rows.append((n, s))
print("\nTable 3 (over completed trials; the paper's value in brackets)")
print(f"{'setting':<30}{'K':>5}{'it':>3}{'done':>6}{'obst':>5}{'floor':>6}{'left':>5}"
      f"{'time s':>16}{'total cost':>16}{'cost/s':>15}{'8 closest m':>15}")
table = {"table3": [], "table4": []}
for n, s in rows:
    st, sm = s["settings"], s["summary"]
    p = paper3.get(n)
    f = lambda v, q, fmt: (fmt % v) + (f" [{fmt % q}]" if p else "")
    name = label.get(n, f"LWPR M={n} ({st['variance']})")
    print(f"{name:<30}{st['rollouts']:>5}{st['iterations']:>3}"
          f"{str(sm['completed']) + '/' + str(sm['trials']):>6}{sm['crashed_obstacle']:>5}"
          f"{sm['crashed_floor']:>6}{sm['left_arena']:>5}"
          f"{f(sm['time_s'], p[0] if p else 0, '%.2f'):>16}"
          f"{f(sm['total_cost'], p[1] if p else 0, '%.0f'):>16}"
          f"{f(sm['cost_per_s'], p[2] if p else 0, '%.1f'):>15}"
          f"{f(sm['closest_passes_mean_m'], p[3] if p else 0, '%.2f'):>15}")
    table["table3"].append({"setting": n, "settings": st, "summary": sm,
                            "paper": dict(zip(["time_s", "total_cost", "cost_per_s",
                                               "closest_passes_mean_m"], p)) if p else None})
print("\nTable 4: mean predicted variance of x'', y'', z'' along the flown trajectories, (m/s^2)^2")
print(f"{'setting':<30}{'Eq. 1 mixture':>24}{'confidence bound^2':>26}{'paper':>20}")
for n, s in rows:
    t4 = s.get("table4")
    if not t4:
        continue
    mix, conf = t4["mixture"], t4["confidence"]
    p = paper4.get(n)
    name = label.get(n, f"LWPR M={n} ({s['settings']['variance']})")
    print(f"{name:<30}{'/'.join('%.3f' % v for v in mix):>24}{'/'.join('%.3f' % v for v in conf):>26}"
          f"{'/'.join('%.2f' % v for v in p) if p else '':>20}")
    table["table4"].append({"setting": n, "mixture": mix, "confidence": conf, "paper": p})
with open(f"{out}/tables.json", "w") as fh:
    json.dump(table, fh, indent=1)
print(f"\nwrote {out}/tables.json")
EOF
