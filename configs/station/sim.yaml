# The ground station for a simulated flight (`pi2rh fly` with no hardware named): mocap stream,
# vehicle link and truth telemetry on loopback, the real-time plan of realtime.md §8 (priorities
# below 90, the command path above the estimator, the optimizer low), and the pipeline's timing.
# Every key is optional; a missing one keeps the default in apps/station_config.h.
mocap:
  bind_address: 127.0.0.1
  port: 51001                 # Vicon's default (mocap-udp.md §1.1)
  source_address: 127.0.0.1   # datagrams from elsewhere are counted and dropped
  object: cf1                 # the Tracker object name to fly
  latency_ms: 6               # capture -> arrival of an undelayed frame: the sim's 6 ms
  rate_hz: 100                # frame numbers -> capture instants (drivers/frame_clock.h); 0: arrival
link:
  vehicle_host: 127.0.0.1
  vehicle_port: 19850         # CrazySim / cflib udp:// convention (crazyflie-protocol.md §12.1)
  ack_timeout_ms: 10
  max_retries: 3
  setpoint_format: manual     # generic setpoint type 11; rpyt for firmware before 2025.09
telemetry_port: 51003         # truth from the simulated vehicle (scores the flight)
flight_space:                 # the room: a task must fit inside
  x_m: [-3, 3]
  y_m: [-3, 3]
  z_m: [0, 3]
preflight:
  vehicle_timeout_s: 5
  mocap_timeout_s: 3
  estimator_timeout_s: 2
  arming_s: 0.5               # zero-thrust setpoints before the first plan command
  stop_s: 0.3
policy:
  hold_ms: 100                # the interim policy (tests): hold the last command this long
  stop_after_ms: 100          # landed: zero thrust this long, then notify-setpoint-stop
timing:
  commander_period_ms: 10     # 100 Hz setpoints (divides the 20 ms control period)
  expected_compute_ms: 5      # the plan's first command takes effect at tick + 5 ms + link latency
  link_latency_ms: 2
  receive_timeout_ms: 50
  # The supervisor's deadline (safety/commander.h): a plan not on time by these is replaced by the
  # hover controller in that same command cycle. A plan is published ~8 ms (mocap latency + the
  # tick 1 ms after its frame) plus plan() after its frame was captured, and the next one 20 ms
  # later: a plan in use is normally at most ~35 ms old, so one missed period lapses it.
  plan_compute_budget_ms: 30  # frame captured -> plan published
  plan_max_age_ms: 50         # frame captured -> now, for the plan in use
  tick_after_frame_ms: 1      # optimizer ticks 1 ms after a mocap frame arrives (< 0: any phase)
budgets:
  rx_ms: 1
  estimator_ms: 2
  commander_ms: 2
  radio_ms: 5
memory:
  lock: true
  prefault_heap_mib: 64
# SCHED_FIFO priority (0: normal), CPUs (empty: not pinned). On this 2-CPU machine the command
# path (mocap, estimator, commander, radio) and the simulated vehicle share CPU 1, so every
# hand-off between them is a context switch on one CPU rather than a cross-CPU wake-up (measured
# here, a VM: p50 60 -> 30 us per hand-off, pipeline overhead p99 2 ms -> 0.15 ms); the optimizer
# plans on CPU 0 and its one worker takes CPU 1 at the lowest priority.
threads:
  radio:     {priority: 80, cpus: [1], stack_kib: 1024, prefault_stack_kib: 256}
  commander: {priority: 75, cpus: [1], stack_kib: 1024, prefault_stack_kib: 256}
  mocap:     {priority: 70, cpus: [1], stack_kib: 1024, prefault_stack_kib: 256}
  estimator: {priority: 65, cpus: [1], stack_kib: 1024, prefault_stack_kib: 256}
  optimizer: {priority: 20, cpus: [0], stack_kib: 1024, prefault_stack_kib: 256}
  workers:   {priority: 20, cpus: [1], stack_kib: 1024, prefault_stack_kib: 256}
sim_vehicle:
  step_ms: 2
  priority: 60
  cpus: [1]                   # beside the command path (see threads)
  mocap_source_port: 51002
  extra_object: wand          # a second, static object in every datagram
  idle_exit_s: 5
