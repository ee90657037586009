// `pi2rh sim-vehicle`: the simulated vehicle of a simulated flight, a separate process that the
// station sees only through sockets, as it would see a real Crazyflie and a real Vicon system:
//   - the truth simulator (sim/truth_sim.h) stepped in real time at its step on CLOCK_MONOTONIC;
//   - the Vicon Tracker UDP object stream (drivers/vicon_sender.h) of what sim/mocap_sim.h samples
//     of the truth (rate, noise, latency, jitter, drops from the --sim file), the tracked object
//     and a static second one in every datagram;
//   - CRTP in over the simulated link's vehicle endpoint (drivers/sim_link.h SimVehicleLink, acks
//     emulated), decoded and executed as the firmware does (sim/crazyflie_firmware.h: thrust lock,
//     rate mode, the 500 ms level-out and 2 s lock-out watchdogs);
//   - one truth telemetry datagram per step to the station (apps/sim_telemetry.h), for scoring.
// The vehicle is held still at the task's first waypoint (hovering, as the lockstep shell starts)
// until the firmware first outputs thrust ("launch"): the mocap stream runs from the start so the
// station's estimator converges before the flight.
//
// Fault injection (PX4's taxonomy, realtime.md §7), windows in seconds after launch:
//   --mocap-dropout S:D     no datagrams for D s from S
//   --mocap-freeze S:D      datagrams keep coming, the pose frozen at its value at S
//   --mocap-delay S:D:MS    frames captured in the window arrive MS ms later (order kept)
//   --garbage-hz HZ         malformed datagrams (random, truncated, oversized, non-finite) at HZ
//   --link-loss P, --ack-loss P   uplink datagram / ack loss probability, for the whole flight
//   --link-down S:D         the link delivers and acks nothing for D s from S
// Threads: a link thread (receive + ack, into a ring) and the simulation thread, both with the
// station config's sim_vehicle priority and CPUs. SIGTERM or SIGINT: stop, write --report, exit 0.
#pragma once

#include <memory>
#include <string>

namespace CLI {
class App;
}

namespace pi2rh {

// S:D or S:D:V; start < 0 means "never".
struct FaultWindow {
  double start_s = -1.0;
  double duration_s = 0.0;
  double value = 0.0;
  bool active(double t_s) const {
    return start_s >= 0.0 && t_s >= start_s && t_s < start_s + duration_s;
  }
};

// Parses "S:D" (want_value false) or "S:D:V"; throws ConfigError naming the flag.
FaultWindow parse_fault_window(const std::string& flag, const std::string& text, bool want_value);

class SimVehicleCommand {
 public:
  explicit SimVehicleCommand(CLI::App& root);
  SimVehicleCommand(const SimVehicleCommand&) = delete;
  SimVehicleCommand& operator=(const SimVehicleCommand&) = delete;
  ~SimVehicleCommand();
  bool parsed() const;
  int run() const;  // an exit code (apps/cli.h); throws ConfigError for bad input

 private:
  struct Flags;
  std::unique_ptr<Flags> f_;
};

}  // namespace pi2rh
