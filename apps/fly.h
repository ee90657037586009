// `pi2rh fly`: one flight of a task through the real-time pipeline (apps/pipeline.h).
//
// With no hardware named it starts `pi2rh sim-vehicle` as a child process (its own process group,
// apps/spawn.h) and flies it over loopback sockets: the Vicon UDP stream in, CRTP rate setpoints
// out over the simulated link, the truth back on a telemetry port to score the flight.
// `--link udp://HOST:PORT` flies a vehicle that is already running there (another sim-vehicle,
// a CrazySim-style simulator) without starting one; `radio://` (a Crazyradio) is refused: this
// build has no Crazyradio driver.
//
// Same task, controller, model and optimizer flags and files as `pi2rh experiment`; the station
// file (configs/station/sim.yaml) gives the sockets, the real-time plan and the pipeline timing.
// Sequence: validate everything and open every socket (bad config, unknown object name, port in
// use, task outside the flight space: exit 2 before anything flies); start the vehicle; lock
// memory; pre-flight checks (the vehicle acknowledges, the object is in the mocap stream: exit 2 if
// not); start the threads (real-time set-up reported once; hardware would refuse without
// --allow-non-rt); wait for a valid estimate; arm (zero thrust); fly with progress on stderr until
// the task is done, the vehicle touches something, the task's time runs out or SIGINT; stop
// (zero thrust, notify-stop); print the Table 3 row, the latency table and deadline misses, ring
// overflows; write the session folder: config copies, trial_00.csv (the lockstep log format),
// the per-thread event CSVs, latency.json, summary.json, sim_vehicle.{log,json} and plots.
// Exit: 0 completed or stopped by SIGINT; 1 crashed, timed out or a runtime failure; 2 bad input.
#pragma once

#include <memory>

namespace CLI {
class App;
}

namespace pi2rh {

class FlyCommand {
 public:
  explicit FlyCommand(CLI::App& root);
  FlyCommand(const FlyCommand&) = delete;
  FlyCommand& operator=(const FlyCommand&) = delete;
  ~FlyCommand();
  bool parsed() const;
  int run() const;  // an exit code (apps/cli.h); throws ConfigError for bad input

 private:
  struct Flags;
  std::unique_ptr<Flags> f_;
};

}  // namespace pi2rh
