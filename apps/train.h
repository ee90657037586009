// `pi2rh train`: learn the quadrotor's accelerations with LWPR from the flight logs of lockstep
// experiments, report the learning curve and the paper's Table 1 (analytic vs LWPR propagation
// error on held-out flights), and write the model file. Set-up/tool code: allocates, throws.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "learning/lwpr.h"
#include "models/lwpr_dynamics_file.h"
#include "sim/propagation_error.h"

namespace CLI {
class App;
}

namespace pi2rh {

struct TrainOptions {
  std::vector<std::string> log_dirs;             // run folders holding trial_NN.csv
  std::string out_path;                          // model file to write
  std::string inputs = "roll,pitch,yaw,thrust";  // the paper's input set
  int epochs = 5;
  double holdout_fraction = 0.2;  // share of flights (at least one) kept for evaluation
  std::uint64_t seed = 1;
  // LWPR settings (learning/lwpr.h); inputs are normalized by their range in the training data.
  // Wide RFs and a slow metric: on the paper task ~30-60 RFs per output (the paper: 15-24).
  double init_d = 2.0;
  double init_alpha = 10.0;
  double w_gen = 0.2;
  double penalty = 1e-6;
  double w_prune = 1.0;  // prune when the second-highest activation exceeds this; >= 1 never prunes
  LwprPruneRule prune_rule = LwprConfig{}.prune_rule;  // which of two overlapping RFs goes
  bool diag_only = true;
  bool plots = true;
};

// A flight log as read back from trial_NN.csv: estimated state (what the station saw), true state,
// and the command in effect, per 20 ms control step.
struct LoggedFlight {
  std::string name;
  std::vector<double> t_s;
  std::vector<State> est;
  std::vector<State> truth;
  std::vector<Control> cmd;
  FlightLog as_truth_log() const;
};

// Reads every trial_*.csv below the given folders; throws std::runtime_error with the file and
// line on a malformed log.
std::vector<LoggedFlight> read_flight_logs(const std::vector<std::string>& dirs);

struct TrainReport {
  int train_flights = 0, holdout_flights = 0;
  long train_samples = 0, holdout_samples = 0;
  int rfs[3] = {};
  std::uint64_t pruned[3] = {};
  double holdout_nmse[3] = {};
  PropagationErrorTable table1;  // analytic and LWPR on the held-out flights
};

// Throws ConfigError for bad input (missing or malformed logs, bad options), std::runtime_error
// when writing the outputs fails.
TrainReport train_lwpr_dynamics(const TrainOptions& opt, std::ostream& out, std::ostream& progress);

// "narrower" | "wider" <-> LwprPruneRule (the --prune-rule names); parse throws
// std::invalid_argument on another name.
LwprPruneRule parse_prune_rule(const std::string& name);
const char* prune_rule_name(LwprPruneRule r);

// The `train` subcommand.
class TrainCommand {
 public:
  explicit TrainCommand(CLI::App& root);
  TrainCommand(const TrainCommand&) = delete;
  TrainCommand& operator=(const TrainCommand&) = delete;
  ~TrainCommand();
  bool parsed() const;
  int run() const;  // an exit code (apps/cli.h)

 private:
  struct Flags;
  std::unique_ptr<Flags> f_;
};

}  // namespace pi2rh
