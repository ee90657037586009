// `pi2rh experiment --layouts random:N`: flies one trial on each of N generated layouts
// (apps/layout_generator.h) and reports a row per layout and a summary. Set-up and reporting code
// (allocates, prints, throws).
#pragma once

#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "apps/experiment.h"
#include "apps/layout_generator.h"

namespace pi2rh {

struct LayoutRun {
  Layout layout;
  TrialResult result;
};

// Builds the optimizer factory for one layout's planning task (planning_task: the layout inside
// the geofence) on a backend: opt.optimizer.backend for the primary, kCpu for the fallback.
using LayoutFactory = std::function<OptimizerFactory(const Task&, Backend)>;

// Generates opt.layouts layouts from opt.lockstep.task (the base) and opt.layout_seed and flies
// one trial on each (trial i with seed trial_seed(opt.optimizer.seed, i)), with the safety
// commander and its CPU fallback as `pi2rh experiment` flies them. Writes into the run folder:
// layout_NN.json (the task, task_to_json's form), layout_NN.csv (the flight, run_trial's log) and
// layout_NN_events.csv (the commander's events), layouts.csv (one row per layout), layouts.json
// (rows and summary) and the plot sheet layouts.png (tools/plot_layouts.py). Prints the table and
// the summary to out.
std::vector<LayoutRun> run_layouts(const ExperimentOptions& opt, const LayoutFactory& factory,
                                   std::ostream& out, std::ostream& progress);

// The table and summary for the runs (printed to out); returns layouts.json's text.
std::string format_layout_results(const std::vector<LayoutRun>& runs, const std::string& label,
                                  std::ostream& out);

// "random:N" -> N in [1, 1000]; ConfigError otherwise.
int parse_layouts_flag(const std::string& value);

}  // namespace pi2rh
