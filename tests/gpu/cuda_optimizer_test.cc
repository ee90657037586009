// The CUDA backend against its CPU twin (control/sampling_optimizer.h, itself checked against a
// double-precision reference in tests/control): the same seed gives the same rollout costs and the
// same plans, for the analytic model and an LWPR mean model, on the fast and the plain kernel,
// over several plan() calls with a warm start; reproducible for a seed; an injected CUDA failure
// becomes Status::kDeviceError and a later plan works; no allocation in plan(). The same with
// per-step weighting, the terminal cost and the stall exploration (which changes the noise std and
// the terminal factor between replays of the plan's CUDA graph). Sub-rollouts:
// tests/gpu/cuda_subrollout_test.cc. Runs on the GPU machine only (label "gpu").
#include "gpu/cuda_optimizer.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "control/sampling_optimizer.h"
#include "tests/common/alloc_counter.h"
#include "tests/gpu/gpu_test_util.h"

namespace pi2rh {
namespace {

using gpu_test::compare_backends;
using gpu_test::CpuSide;
using gpu_test::goal_of;
using gpu_test::gpu_present;
using gpu_test::guided;
using gpu_test::state_at;
using gpu_test::test_config;
using gpu_test::test_task;
using gpu_test::Worst;

std::unique_ptr<LwprFlatQuad4> train_flat() {
  LwprInputSet s;
  return gpu_test::train_flat<LwprFlatQuad4>("roll,pitch,yaw,thrust", &s);
}

// The first iteration of the first plan() starts both backends from the same hover nominal, and
// every rollout rounds the same operations in the same order on both sides (shared headers, no
// FMA contraction on the device): its costs must be bit-identical. Later iterations differ only
// through the update's and the normalizer's summation order (a few float ulps of the plan).
template <class Model>
int first_iteration_mismatches(const Model& model, CudaKernel kernel, bool with_guidance = false) {
  const Task task = test_task();
  OptimizerConfig cfg = test_config(13, kernel);
  if (with_guidance) cfg = guided(cfg);
  cfg.iterations = 1;
  const CpuSide side(task, cfg);
  SamplingOptimizer<Model, NavigationCost> cpu;
  REQUIRE(cpu.configure(cfg, model, side.cost).empty());
  std::string err;
  auto gpu = make_cuda_optimizer(cfg, model, task, &err);
  REQUIRE_MESSAGE(gpu != nullptr, err);
  Stamped<Plan> pc, pg;
  REQUIRE(cpu.plan(state_at(0), goal_of(task), &pc) == Status::kOk);
  REQUIRE(gpu->plan(state_at(0), goal_of(task), &pg) == Status::kOk);
  std::vector<float> gc(static_cast<size_t>(cfg.rollouts));
  REQUIRE(gpu->download_costs(gc.data(), cfg.rollouts) == Status::kOk);
  int mismatches = 0;
  for (int k = 0; k < cfg.rollouts; ++k) mismatches += cpu.costs()[k] != gc[static_cast<size_t>(k)];
  return mismatches;
}

TEST_CASE("first-iteration rollout costs are bit-identical on both backends, both kernels") {
  REQUIRE(gpu_present());
  const auto flat = train_flat();
  LwprModel4 model;
  model.flat = flat.get();
  for (CudaKernel kernel : {CudaKernel::kFast, CudaKernel::kPlain}) {
    CAPTURE(to_string(kernel));
    CHECK(first_iteration_mismatches(AnalyticModel{}, kernel) == 0);
    CHECK(first_iteration_mismatches(model, kernel) == 0);
    // per_step, the terminal cost and the stall settings: the costs (terminal cost included) too.
    CHECK(first_iteration_mismatches(AnalyticModel{}, kernel, true) == 0);
    CHECK(first_iteration_mismatches(model, kernel, true) == 0);
  }
}

// Tolerances of the issue (1e-4 relative on costs, 1e-4 absolute on the plan). Both kernels run the
// CPU's float operations in the CPU's order (shared headers, no FMA contraction on the device, the
// update summed in the CPU's lane order), so what remains is the normalizer's double sum (a tree on
// the device, serial on the host), which rounds to the same float but for a ~1e-4 chance per
// iteration: the costs are expected to be bit-identical, and the counts of mismatches are printed.
template <class Model>
void check_agree(const Model& model, const char* name) {
  for (CudaKernel kernel : {CudaKernel::kFast, CudaKernel::kPlain}) {
    std::string ran;
    const Worst w = compare_backends(model, test_config(11, kernel), 4, &ran);
    MESSAGE(name << ", " << ran << " kernel: worst cost relative difference " << w.cost_rel
                 << ", worst plan difference " << w.plan_abs << ", costs not bit-identical "
                 << w.cost_mismatches << " of 4000");
    CHECK(ran == std::string(to_string(kernel)));
    CHECK(w.cost_rel < 1e-4);
    CHECK(w.plan_abs < 1e-4);
  }
}

TEST_CASE("CUDA and CPU backends agree: analytic model") {
  REQUIRE(gpu_present());
  check_agree(AnalyticModel{}, "analytic");
}

TEST_CASE("CUDA and CPU backends agree: LWPR mean model (tile path)") {
  REQUIRE(gpu_present());
  const auto flat = train_flat();
  LwprModel4 model;
  model.flat = flat.get();
  REQUIRE(model.is_tile_capable());
  MESSAGE("LWPR receptive fields: " << flat->n_rf[0] << ", " << flat->n_rf[1] << ", "
                                    << flat->n_rf[2]);
  check_agree(model, "LWPR mean");
}

// per_step (per-step weights on the device: the row minima and normalizers are reductions whose
// double sums run in another order than the CPU's, so a weight may differ in its last ulp), the
// terminal cost from the distance fields uploaded at construction, and the stall exploration,
// whose noise std and terminal factor reach the device through the plan's parameter block: once
// it switches on (and off again), a graph replaying stale scalars would plan apart from the CPU.
template <class Model>
void check_guided_agree(const Model& model, const char* name) {
  const int calls = 6;
  for (Weighting wt : {Weighting::kPerStep, Weighting::kTotal}) {
    for (CudaKernel kernel : {CudaKernel::kFast, CudaKernel::kPlain}) {
      CAPTURE(to_string(wt));
      CAPTURE(to_string(kernel));
      std::string ran;
      const Worst w = compare_backends(model, guided(test_config(11, kernel), wt), calls, &ran);
      MESSAGE(name << ", " << to_string(wt) << ", terminal, stall, " << ran
                   << " kernel: worst cost relative difference " << w.cost_rel
                   << ", worst plan difference " << w.plan_abs << ", costs not bit-identical "
                   << w.cost_mismatches << " of " << 1000 * calls << ", stalled plans "
                   << w.stalled_plans);
      CHECK(ran == std::string(to_string(kernel)));
      CHECK(w.stalled_plans > 0);
      CHECK(w.stalled_plans < calls);
      CHECK(w.cost_rel < 1e-4);
      CHECK(w.plan_abs < 1e-4);
    }
  }
}

TEST_CASE("CUDA and CPU backends agree with per_step, terminal cost and stall: analytic model") {
  REQUIRE(gpu_present());
  check_guided_agree(AnalyticModel{}, "analytic");
}

TEST_CASE("CUDA and CPU backends agree with per_step, terminal cost and stall: LWPR mean model") {
  REQUIRE(gpu_present());
  const auto flat = train_flat();
  LwprModel4 model;
  model.flat = flat.get();
  check_guided_agree(model, "LWPR mean");
}

TEST_CASE("CUDA backend is reproducible for a seed and depends on it") {
  REQUIRE(gpu_present());
  const Task task = test_task();
  for (CudaKernel kernel : {CudaKernel::kFast, CudaKernel::kPlain}) {
    CAPTURE(to_string(kernel));
    std::string err;
    auto a = make_cuda_optimizer(test_config(3, kernel), AnalyticModel{}, task, &err);
    auto b = make_cuda_optimizer(test_config(3, kernel), AnalyticModel{}, task, &err);
    auto c = make_cuda_optimizer(test_config(4, kernel), AnalyticModel{}, task, &err);
    REQUIRE(a);
    REQUIRE(b);
    REQUIRE(c);
    CHECK(a->uses_graph());
    bool same_ab = true, same_ac = true;
    for (int i = 0; i < 3; ++i) {
      Stamped<Plan> pa, pb, pc;
      REQUIRE(a->plan(state_at(i), goal_of(task), &pa) == Status::kOk);
      REQUIRE(b->plan(state_at(i), goal_of(task), &pb) == Status::kOk);
      REQUIRE(c->plan(state_at(i), goal_of(task), &pc) == Status::kOk);
      for (int t = 0; t < 50; ++t) {
        for (int ch = 0; ch < kControlDim; ++ch) {
          same_ab &= pa.value.u[t][ch] == pb.value.u[t][ch];  // bit-identical: fixed orders
          same_ac &= pa.value.u[t][ch] == pc.value.u[t][ch];
        }
      }
    }
    CHECK(same_ab);
    CHECK_FALSE(same_ac);
  }
}

TEST_CASE("an injected CUDA launch failure is kDeviceError and the next plan works") {
  REQUIRE(gpu_present());
  const Task task = test_task();
  for (CudaKernel kernel : {CudaKernel::kFast, CudaKernel::kPlain}) {
    CAPTURE(to_string(kernel));
    std::string err;
    auto o = make_cuda_optimizer(test_config(5, kernel), AnalyticModel{}, task, &err);
    REQUIRE(o);
    Stamped<Plan> p;
    REQUIRE(o->plan(state_at(0), goal_of(task), &p) == Status::kOk);
    Stamped<Plan> untouched;
    untouched.value.steps = -7;  // a sentinel plan() must not overwrite on failure
    o->fail_next_launch_for_test();
    CHECK(o->plan(state_at(1), goal_of(task), &untouched) == Status::kDeviceError);
    CHECK(untouched.value.steps == -7);
    CHECK(o->stats().device_errors == 1);
    CHECK(o->stats().plans == 1);
    Stamped<Plan> after;
    REQUIRE(o->plan(state_at(2), goal_of(task), &after) == Status::kOk);
    CHECK(after.value.steps == 50);
    bool finite = true;
    for (int t = 0; t < 50; ++t)
      for (int c = 0; c < kControlDim; ++c) finite &= std::isfinite(after.value.u[t][c]);
    CHECK(finite);
    // The failure reset the warm start: the next plan started from hover, so no shift was applied.
    CHECK(o->stats().shift_steps == 0);
    CHECK(o->stats().plans == 2);
  }
}

TEST_CASE("CUDA plan() reports a non-finite state and a bad lambda like the CPU backend") {
  REQUIRE(gpu_present());
  const Task task = test_task();
  std::string err;
  OptimizerConfig cfg = test_config(6);
  cfg.iterations = 3;
  auto o = make_cuda_optimizer(cfg, AnalyticModel{}, task, &err);
  REQUIRE(o);
  Stamped<State> s = state_at(0);
  s.value[kPz] = NAN;
  Stamped<Plan> p;
  CHECK(o->plan(s, goal_of(task), &p) == Status::kNonFinite);
  // Every rollout cost NaN (a NaN goal): no usable weights, kNonFinite, and the optimizer recovers.
  Goal bad = goal_of(task);
  bad.position_m[0] = NAN;
  CHECK(o->plan(state_at(0), bad, &p) == Status::kNonFinite);
  CHECK(o->stats().failed_plans == 1);
  CHECK(o->plan(state_at(1), goal_of(task), &p) == Status::kOk);
}

TEST_CASE("CUDA plan() allocates nothing after the first call") {
  REQUIRE(gpu_present());
  const Task task = test_task();
  for (bool with_guidance : {false, true}) {  // per_step, terminal cost, stall exploration
    CAPTURE(with_guidance);
    std::string err;
    const OptimizerConfig cfg = with_guidance ? guided(test_config(8)) : test_config(8);
    auto o = make_cuda_optimizer(cfg, AnalyticModel{}, task, &err);
    REQUIRE_MESSAGE(o, err);
    Stamped<Plan> p;
    // The first call loads the kernels (CUDA's lazy module loading may allocate): not counted.
    REQUIRE(o->plan(state_at(0), goal_of(task), &p) == Status::kOk);
    Status st[5];
    const long before = test::allocations();
    for (int i = 0; i < 5; ++i) st[i] = o->plan(state_at(1 + i), goal_of(task), &p);
    const long allocated = test::allocations() - before;
    for (Status s : st) CHECK(s == Status::kOk);
    CHECK(allocated == 0);
  }
}

}  // namespace
}  // namespace pi2rh
