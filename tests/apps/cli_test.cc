// The command line's one layering rule (explicit flag > config file > default) for every option a
// file can also set, and the controller file's seed reaching the trials.
#include "apps/cli.h"

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <doctest/doctest.h>

#include "apps/experiment.h"
#include "tests/apps/temp_file.h"

namespace pi2rh {
namespace {

std::string write_tmp(const std::string& name, const std::string& text) {
  return test::write_temp_file("pi2rh_cli_", name, text);
}

ExperimentOptions resolve(std::vector<std::string> args) {
  CLI::App app;
  const ExperimentCommand cmd(app);
  args.insert(args.begin(), {"pi2rh", "experiment"});
  std::vector<const char*> argv;
  for (const auto& a : args) argv.push_back(a.c_str());
  app.parse(static_cast<int>(argv.size()), argv.data());
  REQUIRE(cmd.parsed());
  return cmd.resolve();
}

// A controller file that sets every key to a value unlike the defaults.
const char* kController = R"(
rollouts: 640
horizon: 40
dt_s: 0.02
iterations: 3
lambda: 2.5
noise_std: [0.9, 0.8, 0.4, 0.04]
noise_hold_steps: 4
threads: 1
seed: 42
weighting: per_step
terminal_weight: 5
terminal_grid_m: 0.1
terminal_clearance_m: 0.02
stall_time_s: 3
stall_progress_m: 0.3
stall_noise_scale: 4
stall_terminal_scale: 8
)";

TEST_CASE("without a file or flags the options are the defaults") {
  const ExperimentOptions ex = resolve({});
  const OptimizerConfig d;
  CHECK(ex.optimizer.rollouts == d.rollouts);
  CHECK(ex.optimizer.seed == d.seed);
  CHECK(ex.lockstep.compute_latency_ms == LockstepConfig{}.compute_latency_ms);
  CHECK(ex.trials == 5);
}

TEST_CASE("a controller file sets every key it names when no flag is given") {
  const ExperimentOptions ex = resolve({"--controller", write_tmp("c.yaml", kController)});
  CHECK(ex.optimizer.rollouts == 640);
  CHECK(ex.optimizer.horizon == 40);
  CHECK(ex.optimizer.iterations == 3);
  CHECK(ex.optimizer.lambda == 2.5f);
  CHECK(ex.optimizer.noise_hold_steps == 4);
  CHECK(ex.optimizer.threads == 1);
  CHECK(ex.optimizer.seed == 42u);
  CHECK(ex.optimizer.noise_std[0] == 0.9f);
  CHECK(ex.optimizer.noise_std[3] == 0.04f);
  CHECK(ex.optimizer.weighting == Weighting::kPerStep);
  CHECK(ex.optimizer.terminal_weight == 5.f);
  CHECK(ex.optimizer.terminal_grid_m == 0.1f);
  CHECK(ex.optimizer.terminal_clearance_m == 0.02f);
  CHECK(ex.optimizer.stall_time_s == 3.f);
  CHECK(ex.optimizer.stall_progress_m == 0.3f);
  CHECK(ex.optimizer.stall_noise_scale == 4.f);
  CHECK(ex.optimizer.stall_terminal_scale == 8.f);
}

TEST_CASE("an explicit flag wins over the controller file, for every flag the file can set") {
  const ExperimentOptions ex = resolve({"--controller", write_tmp("c2.yaml", kController),
                                        "--rollouts",   "256",
                                        "--horizon",    "45",
                                        "--iterations", "1",
                                        "--lambda",     "0.5",
                                        "--noise-hold", "2",
                                        "--threads",    "2",
                                        "--seed",       "9",
                                        "--noise-std",  "0.1",
                                        "0.2",          "0.3",
                                        "0.01",         "--weighting",
                                        "total",        "--terminal-weight",
                                        "6",            "--terminal-grid",
                                        "0.2",          "--terminal-clearance",
                                        "0.03",         "--stall-time",
                                        "4",            "--stall-progress",
                                        "0.4",          "--stall-noise-scale",
                                        "5",            "--stall-terminal-scale",
                                        "9"});
  CHECK(ex.optimizer.rollouts == 256);
  CHECK(ex.optimizer.horizon == 45);
  CHECK(ex.optimizer.iterations == 1);
  CHECK(ex.optimizer.lambda == 0.5f);
  CHECK(ex.optimizer.noise_hold_steps == 2);
  CHECK(ex.optimizer.threads == 2);
  CHECK(ex.optimizer.seed == 9u);
  CHECK(ex.optimizer.noise_std[0] == 0.1f);
  CHECK(ex.optimizer.noise_std[2] == 0.3f);
  CHECK(ex.optimizer.noise_std[3] == 0.01f);
  CHECK(ex.optimizer.weighting == Weighting::kTotal);
  CHECK(ex.optimizer.terminal_weight == 6.f);
  CHECK(ex.optimizer.terminal_grid_m == 0.2f);
  CHECK(ex.optimizer.terminal_clearance_m == 0.03f);
  CHECK(ex.optimizer.stall_time_s == 4.f);
  CHECK(ex.optimizer.stall_progress_m == 0.4f);
  CHECK(ex.optimizer.stall_noise_scale == 5.f);
  CHECK(ex.optimizer.stall_terminal_scale == 9.f);
  // Keys the flags did not name keep the file's value.
  CHECK(ex.optimizer.dt_s == 0.02f);
}

TEST_CASE("the order of --controller and the flags on the line does not matter") {
  const ExperimentOptions a =
      resolve({"--rollouts", "256", "--controller", write_tmp("c3.yaml", kController)});
  CHECK(a.optimizer.rollouts == 256);
  CHECK(a.optimizer.iterations == 3);
}

TEST_CASE("--latency-ms wins over the default; a sim file does not reset it") {
  const ExperimentOptions ex =
      resolve({"--latency-ms", "9", "--sim", write_tmp("s.yaml", "mocap: {latency_ms: 12}\n")});
  CHECK(ex.lockstep.compute_latency_ms == 9.0);
  CHECK(ex.lockstep.mocap.latency_ms == 12.0);
}

TEST_CASE("--trap-time defaults to 15 s in experiments; --layouts takes random:N") {
  const ExperimentOptions d = resolve({});
  CHECK(d.lockstep.safety.trap_time_s == 15.0);
  CHECK(d.lockstep.safety.trap_progress_m == 0.1);
  CHECK(d.layouts == 0);
  const ExperimentOptions ex = resolve({"--trap-time", "0", "--trap-progress", "0.2", "--layouts",
                                        "random:7", "--layout-seed", "9"});
  CHECK(ex.lockstep.safety.trap_time_s == 0.0);
  CHECK(ex.lockstep.safety.trap_progress_m == 0.2);
  // The safety file's trap_time_s / trap_progress_m are the same setting; a flag wins over them.
  const std::string safety = write_tmp("trap.yaml", "trap_time_s: 7\ntrap_progress_m: 0.3\n");
  const ExperimentOptions file = resolve({"--safety", safety});
  CHECK(file.lockstep.safety.trap_time_s == 7.0);
  CHECK(file.lockstep.safety.trap_progress_m == 0.3);
  const ExperimentOptions both = resolve({"--safety", safety, "--trap-time", "4"});
  CHECK(both.lockstep.safety.trap_time_s == 4.0);
  CHECK(both.lockstep.safety.trap_progress_m == 0.3);
  CHECK(ex.layouts == 7);
  CHECK(ex.layout_seed == 9u);
  for (const char* bad : {"7", "random:", "random:0", "random:1001", "random:3x", "grid:4"}) {
    CAPTURE(bad);
    CHECK_THROWS_WITH_AS(resolve({"--layouts", bad}), doctest::Contains("--layouts"), ConfigError);
  }
  CHECK_THROWS_WITH_AS(resolve({"--weighting", "mppi"}), doctest::Contains("--weighting"),
                       ConfigError);
  CHECK_THROWS_WITH_AS(resolve({"--trap-time", "-1"}), doctest::Contains("trap_time_s"),
                       ConfigError);
}

TEST_CASE("flag values are validated after layering, with the key named") {
  CHECK_THROWS_WITH_AS(resolve({"--rollouts", "0"}), doctest::Contains("rollouts"), ConfigError);
  CHECK_THROWS_WITH_AS(resolve({"--trials", "0"}), doctest::Contains("trials"), ConfigError);
  // A file value out of range is reported against the file even if a flag would override it.
  CHECK_THROWS_WITH_AS(
      resolve({"--controller", write_tmp("c4.yaml", "rollouts: 0\n"), "--rollouts", "100"}),
      doctest::Contains("c4.yaml"), ConfigError);
}

TEST_CASE("the rollout step must divide the control period and the horizon outlast a cycle") {
  CHECK_THROWS_WITH_AS(resolve({"--controller", write_tmp("c5.yaml", "dt_s: 0.015\n")}),
                       doctest::Contains("divide the control period"), ConfigError);
  CHECK_NOTHROW(resolve({"--controller", write_tmp("c6.yaml", "dt_s: 0.01\nhorizon: 100\n")}));
  // 2 steps of 20 ms = 40 ms do not outlast 20 ms + 25 ms of latency.
  CHECK_THROWS_WITH_AS(resolve({"--horizon", "2", "--noise-hold", "1", "--latency-ms", "25"}),
                       doctest::Contains("outlast"), ConfigError);
}

TEST_CASE("the controller file's seed is the base of every trial's seed") {
  ExperimentOptions ex = resolve({"--controller", write_tmp("c7.yaml", "seed: 42\n")});
  ex.trials = 2;
  ex.plots = false;
  ex.out_dir = (std::filesystem::temp_directory_path() / "pi2rh_cli_seed_run").string();
  std::vector<std::uint64_t> seeds;
  // The factory records the seed it is asked for and refuses to build, ending the run early.
  const OptimizerFactory recorder = [&](const OptimizerConfig& c, std::string* err) {
    seeds.push_back(c.seed);
    *err = "recorded";
    return std::unique_ptr<Optimizer>();
  };
  std::ostringstream out, progress;
  CHECK_THROWS(run_experiment(ex, recorder, out, progress));
  REQUIRE(seeds.size() == 1);
  CHECK(seeds[0] == 42u * 1000003u);  // trial_seed(42, 0), written out by hand
  CHECK(trial_seed(42, 1) == 42u * 1000003u + 1u);
}

}  // namespace
}  // namespace pi2rh
