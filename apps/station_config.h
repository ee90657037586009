// The ground station's configuration for `pi2rh fly` and `pi2rh sim-vehicle`: where the mocap
// stream and the vehicle are (addresses, ports, the tracked object's name), the real-time plan
// (each thread's priority, CPUs and stack; memory lock), the pipeline's timing and stage budgets,
// the interim command policy, the pre-flight timeouts, the flight space a task must fit in, and
// the simulated vehicle's own settings. configs/station/sim.yaml is the simulated-flight default.
// Set-up code: allocates and throws ConfigError.
#pragma once

#include <cstdint>
#include <string>

#include "apps/command_policy.h"
#include "apps/pipeline.h"
#include "control/task.h"
#include "rt/thread_setup.h"

namespace pi2rh {

// The volume the vehicle may use (the room, the net): every part of a task's arena and every
// waypoint must lie inside it.
struct FlightSpace {
  float x_m[2] = {-3.0f, 3.0f};
  float y_m[2] = {-3.0f, 3.0f};
  float z_m[2] = {0.0f, 3.0f};
};

struct SimVehicleSettings {
  double step_ms = 2.0;                     // truth simulator step in real time
  int fifo_priority = 60;                   // its simulation thread (0: SCHED_OTHER)
  std::vector<int> cpus;                    // empty: not pinned
  std::uint16_t mocap_source_port = 51002;  // the stream's source port (the station checks it)
  std::string extra_object = "wand";        // a second, static object in every datagram ("" none)
  double idle_exit_s = 5.0;  // exit after this long without a CRTP packet (once one came)
};

struct StationConfig {
  // Mocap stream (drivers/vicon_receiver.h).
  std::string mocap_bind_address = "127.0.0.1";
  std::uint16_t mocap_port = 51001;
  std::string mocap_source_address = "127.0.0.1";
  std::string object = "cf1";
  // Capture -> arrival latency of an undelayed frame. The simulated vehicle's mocap model says 6 ms
  // and sends at the first simulation step after that, which is that step (6 ms is on its 2 ms
  // grid) unless the vehicle process runs late; the frame clock removes the lateness.
  double mocap_latency_ms = 6.0;
  // The stream's frame rate (Tracker's requested frame rate): frame numbers give the capture
  // instants free of arrival jitter (drivers/frame_clock.h). 0: stamp frames at arrival. A
  // simulated flight takes the simulated vehicle's rate (the --sim file's mocap.rate_hz).
  double mocap_rate_hz = 100.0;
  // Radio link (drivers/sim_link.h for udp://).
  std::string vehicle_host = "127.0.0.1";
  std::uint16_t vehicle_port = 19850;
  double ack_timeout_ms = 10.0;
  int max_retries = 3;
  std::string setpoint_format = "manual";  // manual (type 11) | rpyt (legacy)
  double max_thrust_per_motor_n = 0.12;
  // Truth telemetry from the simulated vehicle (simulated flight only).
  std::uint16_t telemetry_port = 51003;
  FlightSpace flight_space;
  // Pre-flight.
  double vehicle_timeout_s = 5.0;    // the vehicle must acknowledge a packet within this
  double mocap_timeout_s = 3.0;      // the tracked object must appear in the stream within this
  double estimator_timeout_s = 2.0;  // the estimate must become valid within this
  double arming_s = 0.5;             // zero-thrust setpoints before the flight starts
  double stop_s = 0.3;               // kStopping before the threads stop
  // The optimizer's grid is phase-locked to the mocap stream at start: ticks fall this long after
  // a frame's arrival, so the newest frame is fresh at every tick (< 0: whatever phase start()
  // picks). Needs the mocap period to divide the control period (100 Hz and 50 Hz do).
  double tick_after_frame_ms = 1.0;
  // Memory (rt/thread_setup.h process items).
  bool lock_memory = true;
  std::size_t prefault_heap_bytes = 64u << 20;
  // Threads, timing and budgets (the task, model and estimator parts are filled in by fly).
  flight::PipelineConfig pipeline;
  flight::InterimPolicyConfig policy;
  SimVehicleSettings sim;

  std::string validate() const;  // empty when valid
  rt::RtConfig process_rt() const;
};

// Only the keys given change *cfg; unknown keys are errors.
void load_station_config(const std::string& path, StationConfig* cfg);

// Empty when the task's arena and waypoints lie inside the flight space, else what sticks out.
std::string check_task_in_flight_space(const Task& task, const FlightSpace& space);

}  // namespace pi2rh
