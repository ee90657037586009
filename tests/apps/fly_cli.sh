#!/usr/bin/env bash
# `pi2rh fly` end to end with the simulated vehicle (a child process, loopback sockets): bad
# configurations exit 2 with a message before anything flies (no commands were sent: the pipeline
# never started, so there is no commands.csv); a short task is flown to completion (exit 0, a
# complete session folder, zero ring overflows); SIGINT mid-flight stops cleanly (exit 0, summary
# and log written, the vehicle process exited and wrote its report). No timing is asserted.
# Usage: fly_cli.sh PI2RH TMPDIR
set -u
pi2rh=$1
tmp=$2
rm -rf "$tmp" && mkdir -p "$tmp"
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }

# Ports of this run's own, below the kernel's ephemeral range (a flight started by hand uses the
# defaults 51001-51003 and 19850).
base=$((20000 + ($$ % 500) * 20))
station="$tmp/station.yaml"
cat >"$station" <<EOF
mocap: {port: $base}
link: {vehicle_port: $((base + 1))}
telemetry_port: $((base + 2))
sim_vehicle: {mocap_source_port: $((base + 3)), idle_exit_s: 3}
preflight: {vehicle_timeout_s: 2, mocap_timeout_s: 2}
EOF
printf 'laps: 1\nmax_time_s: 30\narena: {x_m: [-2, 2], y_m: [-2, 2], z_max_m: 2.5}\nwaypoints_m: [[-0.8, 0, 1], [0.8, 0, 1]]\n' >"$tmp/short.yaml"
printf 'laps: 1\narena: {x_m: [-2, 2], y_m: [-2, 2]}\nwaypoints_m: [[-0.8, 0, 1], [3.5, 0, 1]]\n' >"$tmp/outside_arena.yaml"
sed "s/^mocap: .*/mocap: {port: $base}\nflight_space: {x_m: [-1, 1]}/" "$station" >"$tmp/small_room.yaml"

# expect CODE REGEX ARGS...: exit code exactly CODE, stderr matches REGEX, nothing flew (no
# command record: the pipeline never started). STATION overrides the station file.
expect() {
  local want=$1 pattern=$2
  shift 2
  local out="$tmp/case_$RANDOM"
  timeout 60 "$pi2rh" fly --no-plots --station "${STATION:-$station}" --out "$out" "$@" \
    >"$tmp/out" 2>"$tmp/err"
  local got=$?
  if [[ $got -ne $want ]]; then
    fail "pi2rh fly $* exited $got, expected $want"; sed 's/^/  stderr: /' "$tmp/err" | tail -3
  elif ! grep -Eq "$pattern" "$tmp/err"; then
    fail "pi2rh fly $* did not say /$pattern/"; sed 's/^/  stderr: /' "$tmp/err" | tail -3
  elif [[ -e $out/commands.csv && $(wc -l <"$out/commands.csv") -gt 1 ]]; then
    fail "pi2rh fly $*: commands were sent before the error"
  else
    echo "ok ($got): pi2rh fly $*"
  fi
}

expect 2 "object 'cf9' not in the stream; seen: cf1, wand" --object cf9
expect 2 "no vehicle answering on udp://127.0.0.1:$((base + 9))" --link "udp://127.0.0.1:$((base + 9))"
STATION="$tmp/small_room.yaml" expect 2 "outside the flight space"
expect 2 "waypoint 1" --task "$tmp/outside_arena.yaml"
expect 2 "expected START:DURATION" --mocap-dropout 5
# --allow-non-rt: where the build cannot be real-time (sanitizers skip mlockall) the refusal below
# would come first; this case checks the missing driver.
expect 2 "Crazyradio" --link radio://0/80/2M --allow-non-rt
expect 2 "rollouts" --rollouts -5
expect 2 "must be in \[0, 1" --link-loss 1.5
# Port in use: hold the mocap port while fly starts.
python3 -c "
import socket, subprocess, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
try:
    s.bind(('127.0.0.1', $base))
except OSError as e:
    sys.exit(f'holder: cannot bind $base: {e}: ' + subprocess.run(['ss', '-uapn'], capture_output=True, text=True).stdout)
open('$tmp/holder.ready', 'w').close()
time.sleep(30)" &
holder=$!
for _ in $(seq 1 200); do [[ -e $tmp/holder.ready ]] && break; sleep 0.05; done
expect 2 "in use" --task "$tmp/short.yaml"
kill "$holder" 2>/dev/null
wait "$holder" 2>/dev/null

# A short task flown to completion.
out="$tmp/short_flight"
timeout 120 "$pi2rh" fly --no-plots --station "$station" --task "$tmp/short.yaml" --out "$out" \
  >"$tmp/short.out" 2>"$tmp/short.err"
rc=$?
if [[ $rc -ne 0 ]]; then
  fail "short flight exited $rc"; tail -5 "$tmp/short.err"
else
  rows=$(($(wc -l <"$out/trial_00.csv") - 1))
  grep -q '"completed": 1' "$out/summary.json" || fail "short flight: summary.json does not say completed 1"
  grep -q '"overflows": {"total": 0' "$out/latency.json" || fail "short flight: ring overflows"
  [[ $rows -gt 20 ]] || fail "short flight: only $rows rows in trial_00.csv"
  grep -q '"final_mode": "landed"' "$out/flight.json" || fail "short flight: did not land at the end"
  for f in mocap.csv estimates.csv plans.csv commands.csv radio.csv sim_vehicle.json flight.json config/short.yaml; do
    [[ -s $out/$f ]] || fail "short flight: $f missing or empty"
  done
  grep -q "Table 3" "$tmp/short.out" || fail "short flight: no Table 3 row printed"
  grep -q "pipeline overhead" "$tmp/short.out" || fail "short flight: no latency table printed"
  echo "ok: short flight completed ($rows rows)"
fi

# Periodic optimizer stalls (100 ms every second; the station's plan deadline lapses a plan 50 ms
# after its frame): the supervisor hovers through each and hands back; the task completes. Every
# stall engages hover (a loaded machine may add engagements of its own, so at least as many).
out="$tmp/stalls"
timeout 120 "$pi2rh" fly --no-plots --station "$station" --task "$tmp/short.yaml" --out "$out" \
  --stall 1,100,1 >"$tmp/stalls.out" 2>"$tmp/stalls.err"
rc=$?
stalls=$(grep -o '"stalls_injected": [0-9]*' "$out/flight.json" 2>/dev/null | grep -o '[0-9]*$')
hovers=$(grep -o '"hover_engagements": [0-9]*' "$out/flight.json" 2>/dev/null | grep -o '[0-9]*$')
dev=$(grep -o '"max_hold_deviation_m": [-0-9.e]*' "$out/flight.json" 2>/dev/null | grep -o '[-0-9.e]*$')
if [[ $rc -ne 0 ]]; then
  fail "stalls: exited $rc"; tail -3 "$tmp/stalls.err"
elif [[ -z $stalls || $stalls -lt 1 || $hovers -lt $stalls ]]; then
  fail "stalls: $stalls stalls injected, $hovers hover engagements"
elif ! grep -q "hover_hold,deadline" "$out/events.csv"; then
  fail "stalls: no deadline -> hover-hold transition in events.csv"
elif ! awk -v d="$dev" 'BEGIN {exit !(d != "" && d >= 0 && d < 0.1)}'; then
  # Issue 9's bound: the true position within 0.1 m of the hold reference throughout each hold.
  fail "stalls: the vehicle strayed $dev m from the hold reference (bound 0.1 m)"
else
  echo "ok: $stalls optimizer stalls, $hovers hover engagements (worst $dev m from the hold reference), task completed and landed"
fi

# The fence (arena 2.5 m, fence 0.5 m inside it): a gust towards the +y fence (0.25 N for 0.3 s,
# 2.6 m/s of push) is caught by hover-hold, which recovers, and the task completes (the push reached
# y = 2.02-2.14 m, outside the fence, in three runs here; real-time runs differ, so the test asks
# for y > 1.8 (the path is at 1.5: only the push gets there), a geofence hold whenever it got out,
# and less than the 0.3 m "far outside" that would land it; runs beside another test here stayed
# at 1.90-1.91 m, the optimizer alone catching it); a waypoint beyond the fence is never reached
# (the flight times out, exit 1) and the vehicle stays inside the fence (to within 5 cm, below).
printf 'laps: 2\nmax_time_s: 20\narena: {x_m: [-2.5, 2.5], y_m: [-2.5, 2.5], z_max_m: 2.5}\nwaypoints_m: [[-1.0, 1.5, 1], [1.0, 1.5, 1]]\n' >"$tmp/along_fence.yaml"
printf 'faults:\n  gust: {start_s: 1.0, duration_s: 0.3, force_n: [0.0, 0.25, 0.0]}\n' >"$tmp/gust.yaml"
out="$tmp/gust"
timeout 90 "$pi2rh" fly --no-plots --station "$station" --task "$tmp/along_fence.yaml" \
  --controller configs/controllers/default.yaml --sim "$tmp/gust.yaml" --out "$out" \
  >"$tmp/gust.out" 2>"$tmp/gust.err"
rc=$?
max_y=$(awk -F, 'NR > 1 && $3 > m {m = $3} END {print m + 0}' "$out/trial_00.csv" 2>/dev/null)
if [[ $rc -ne 0 ]]; then
  fail "gust: exited $rc"; tail -3 "$tmp/gust.err"
elif ! awk -v y="$max_y" 'BEGIN {exit !(y > 1.8 && y < 2.3)}'; then
  fail "gust: the vehicle's largest y was $max_y (expected pushed past 1.8 towards the fence at 2.0, short of 2.3)"
elif awk -v y="$max_y" 'BEGIN {exit !(y > 2.0)}' &&
  ! grep -q "flying,hover_hold,geofence" "$out/events.csv"; then
  fail "gust: out of the fence (y = $max_y) without a geofence hover-hold in events.csv"
else
  echo "ok: gust pushed the vehicle to y = $max_y (fence 2.0), task completed"
fi
sed 's/^max_time_s: .*/max_time_s: 6/' configs/tasks/outside_fence.yaml >"$tmp/outside_fence.yaml"
out="$tmp/outside_fence"
timeout 90 "$pi2rh" fly --no-plots --station "$station" --task "$tmp/outside_fence.yaml" \
  --controller configs/controllers/default.yaml --out "$out" >"$tmp/of.out" 2>"$tmp/of.err"
rc=$?
max_x=$(awk -F, 'NR > 1 && $2 > m {m = $2} END {print m + 0}' "$out/trial_00.csv" 2>/dev/null)
if [[ $rc -ne 1 ]]; then
  fail "waypoint outside the fence: exited $rc, expected 1 (timed out)"; tail -3 "$tmp/of.err"
elif ! awk -v x="$max_x" 'BEGIN {exit !(x > 1.5 && x <= 2.0)}'; then
  # The issue's must-show: never past the fence. Without fence.plan_margin_m a hold engaged at
  # 0.2-0.4 m/s a few cm short of the fence overshot it by up to 1.7 cm in 1 of 10 real-time
  # flights here (it acts behind the mocap and pipeline latency); with the 5 cm margin 10 of 10
  # stayed 4.3 cm or more inside.
  fail "waypoint outside the fence: the vehicle's largest x was $max_x (fence at 2.0)"
elif ! grep -q '"final_mode": "landed"' "$out/flight.json"; then
  fail "waypoint outside the fence: did not land after the time-out"
else
  echo "ok: waypoint outside the fence: largest x $max_x inside the fence, timed out, landed"
fi

# A 3 s mocap dropout 1 s into the optimizer's flight (after fly's 0.5 s start hold): the
# supervisor holds on dead reckoning, then lands blind, and the flight ends on that (exit 1,
# "mocap_lost"); events.csv has the sequence. Whether the blind landing touches down softly is
# not asserted (it drifts with the vehicle's unseen disturbances; this VM: 4 of 5 such flights
# landed, lockstep 8 of 8).
out="$tmp/dropout"
timeout 90 "$pi2rh" fly --no-plots --station "$station" --task "$tmp/short.yaml" --out "$out" \
  --mocap-dropout 1.5:3 >"$tmp/drop.out" 2>"$tmp/drop.err"
rc=$?
if [[ $rc -ne 1 ]]; then
  fail "mocap dropout: exited $rc, expected 1 (the supervisor ended the flight)"; tail -3 "$tmp/drop.err"
elif ! grep -q "flying,hover_hold,\(deadline\|mocap_stale\)" "$out/events.csv" ||
  ! grep -q "hover_hold,landing,mocap_lost" "$out/events.csv"; then
  fail "mocap dropout: events.csv lacks flying -> hover_hold -> landing (mocap_lost)"
  sed 's/^/  /' "$out/events.csv"
elif ! grep -q "mocap_lost" "$out/summary.json"; then
  fail "mocap dropout: the summary does not name mocap_lost"
else
  echo "ok: mocap dropout: hold, then blind landing ($(grep -o '"outcome": "[^"]*"' "$out/summary.json" | head -1))"
fi

# Link down for 2.5 s from 0.3 s, in the start hold: the station reports the loss; the vehicle's
# firmware levels out 500 ms after its last setpoint and locks at 2 s (crazyflie-protocol.md §5.5;
# the supervisor ticks at 25 Hz, hence the windows of a tick or two). From the hover the vehicle is
# still up at the lock. (From 1 s, in fast flight, the held rate setpoint crashed it at ~1.5 s and
# the station's crash stop could end the vehicle process before 3.0 s: 1 run in 6 saw no lock.)
# The station ends the flight when no ack has come for 2 s, so the exit code is not asserted.
out="$tmp/link_down"
timeout 90 "$pi2rh" fly --no-plots --station "$station" --task "$tmp/short.yaml" --out "$out" \
  --link-down 0.3:2.5 >"$tmp/ld.out" 2>"$tmp/ld.err"
lvl=$(grep -o '"first_level_out_s": [-0-9.e]*' "$out/sim_vehicle.json" 2>/dev/null | grep -o '[-0-9.e]*$')
lck=$(grep -o '"locked_s": [-0-9.e]*' "$out/sim_vehicle.json" 2>/dev/null | grep -o '[-0-9.e]*$')
if ! grep -q "link_lost" "$out/events.csv" 2>/dev/null || ! grep -q "link_lost" "$tmp/ld.err"; then
  fail "link down: the station did not report the link loss (events.csv and stderr)"
elif ! awk -v t="$lvl" 'BEGIN {exit !(t >= 0.78 && t <= 0.9)}'; then
  fail "link down: the firmware levelled out at $lvl s (expected 0.8 s + a tick or two)"
elif ! awk -v t="$lck" 'BEGIN {exit !(t >= 2.28 && t <= 2.4)}'; then
  fail "link down: the firmware locked at $lck s (expected 2.3 s + a tick or two)"
else
  echo "ok: link down: reported; the vehicle levelled out at $lvl s and locked at $lck s"
fi

# SIGINT mid-flight: the vehicle lands, exit 0, summary and complete log. The short task (no
# obstacles): on the paper task a SIGINT 1 s in can land the vehicle into an obstacle in its
# braking path (2 CI runs in ~8: "crashed: obstacle"), which is a crash (exit 1), not this case.
out="$tmp/interrupted"
"$pi2rh" fly --no-plots --station "$station" --task "$tmp/short.yaml" --out "$out" \
  >"$tmp/int.out" 2>"$tmp/int.err" &
pid=$!
for _ in $(seq 1 300); do
  grep -q " lap " "$tmp/int.err" 2>/dev/null && break
  sleep 0.1
done
sleep 1
kill -INT "$pid"
wait "$pid"
rc=$?
if [[ $rc -ne 0 ]]; then
  fail "SIGINT: exited $rc, expected 0"; tail -3 "$tmp/int.err"
  # Enough to tell which ending it was: the flight line, the events, the vehicle's last words.
  grep -a "flight:" "$tmp/int.out"
  sed 's/^/  events: /' "$out/events.csv" 2>/dev/null | tail -6
  tail -3 "$out"/sim_vehicle*.log 2>/dev/null
else
  grep -q '"outcome": "stopped"' "$out/flight.json" || fail "SIGINT: flight.json does not say stopped"
  grep -q '"final_mode": "landed"' "$out/flight.json" || fail "SIGINT: the vehicle did not land"
  grep -q "landing,land_request" "$out/events.csv" || fail "SIGINT: no land request in events.csv"
  grep -q "landed,touchdown" "$out/events.csv" || fail "SIGINT: no touchdown in events.csv"
  [[ $(wc -l <"$out/trial_00.csv") -gt 10 ]] || fail "SIGINT: trial_00.csv too short"
  [[ -s $out/sim_vehicle.json ]] || fail "SIGINT: the vehicle did not exit cleanly (no report)"
  grep -q "Table 3" "$tmp/int.out" || fail "SIGINT: no summary printed"
  echo "ok: SIGINT mid-flight"
fi

# Without privileges (root here: drop to uid nobody with setpriv; RLIMIT_RTPRIO stays 0): hardware
# flight is refused without --allow-non-rt; a simulated flight says so once and flies.
# (Skipped where uid nobody cannot read the checkout or the build, e.g. a clone in a mode-0700
# mktemp folder: the flight would fail on file permissions, not on real-time ones.)
unreadable() {
  ! setpriv --reuid=65534 --regid=65534 --clear-groups test -r "$1" 2>/dev/null
}
if [[ $(id -u) -eq 0 ]] && command -v setpriv >/dev/null &&
  { unreadable configs/tasks/paper.yaml || unreadable "$tmp/short.yaml" || unreadable "$pi2rh"; }; then
  echo "skip: uid nobody cannot read the checkout or the build folder here"
elif [[ $(id -u) -eq 0 ]] && command -v setpriv >/dev/null; then
  drop=(setpriv --reuid=65534 --regid=65534 --clear-groups)
  "${drop[@]}" "$pi2rh" fly --link radio://0/80/2M >/dev/null 2>"$tmp/hw.err"
  rc=$?
  if [[ $rc -eq 1 ]] && grep -q "refusing to fly hardware" "$tmp/hw.err"; then
    echo "ok (1): unprivileged hardware flight refused"
  elif [[ $rc -eq 2 ]] && grep -q "flying hardware anyway\|Crazyradio" "$tmp/hw.err" &&
    ! grep -q "not real-time" "$tmp/hw.err"; then
    echo "skip: setpriv kept real-time permissions here"
  else
    fail "unprivileged hardware flight: exit $rc"; tail -2 "$tmp/hw.err"
  fi
  "${drop[@]}" "$pi2rh" fly --link radio://0/80/2M --allow-non-rt >/dev/null 2>"$tmp/hw2.err"
  rc=$?
  [[ $rc -eq 2 ]] && grep -q "Crazyradio" "$tmp/hw2.err" || fail "--allow-non-rt: exit $rc, expected 2 (no driver)"
  mkdir -p "$tmp/nobody" && chmod 777 "$tmp/nobody"
  "${drop[@]}" "$pi2rh" fly --no-plots --station "$station" --task "$tmp/short.yaml" \
    --rollouts 256 --out "$tmp/nobody/flight" >/dev/null 2>"$tmp/nobody.err"
  rc=$?
  n=$(grep -c "simulated flight carries on" "$tmp/nobody.err")
  if [[ $rc -eq 0 && $n -eq 1 ]]; then
    echo "ok: unprivileged simulated flight said 'not real-time' once and completed"
  elif [[ $rc -eq 1 && $n -eq 1 && -s $tmp/nobody/flight/summary.json ]] &&
    grep -q '"completed": 0' "$tmp/nobody/flight/summary.json"; then
    # Without SCHED_FIFO, in a sanitizer build on a loaded machine, plans can come too late to
    # finish the task: the flight still carried on and was scored (exit 1: task not completed).
    echo "ok: unprivileged simulated flight said 'not real-time' once and flew (task not completed)"
  elif [[ $rc -eq 0 && $n -eq 0 ]] && ! grep -q "not real-time" "$tmp/nobody.err"; then
    echo "skip: setpriv kept real-time permissions here"
  else
    fail "unprivileged simulated flight: exit $rc, $n 'carries on' messages"; tail -3 "$tmp/nobody.err"
  fi
fi

if [[ $fails -gt 0 ]]; then
  echo "$fails failure(s)"
  exit 1
fi
echo "all fly cases passed"
