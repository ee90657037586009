// `pi2rh bench pipeline`: the flight pipeline's own overhead, everything except plan(): the real
// pipeline (apps/pipeline.h) with the real optimizer, CRTP encoder and interim policy, fed by an
// in-process mocap stream and an instantly acknowledging link (apps/synthetic_parts.h), so no
// socket or other process is involved. Prints the latency table, deadlines and, per plan cycle,
// the overhead (Pipeline::overhead_ns) and its parts at p50 / p99 / p99.9 / max. A benchmark, not
// a test: it reports, never asserts a time. Set-up and reporting code.
#pragma once

#include <iosfwd>
#include <string>

namespace pi2rh {

struct PipelineBenchOptions {
  double seconds = 30.0;  // flying time measured
  double mocap_rate_hz = 100.0;
  int rollouts = 1000;
  std::string model = "analytic";
  std::string station_path = "configs/station/sim.yaml";
  std::string json_path = "runs/bench_pipeline.json";
  double target_us = 100.0;  // the p99 target for the overhead
};

// Returns an exit code (apps/cli.h); throws ConfigError for bad options.
int run_pipeline_bench(const PipelineBenchOptions& opt, std::ostream& out);

}  // namespace pi2rh
