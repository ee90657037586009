// Sub-rollouts on the CUDA backend against the CPU backend (itself checked against a double
// re-derivation of the sub-rollout contract in tests/control/subrollout_test.cc): for M = 4 and
// M = 32 (and the paper's sampled M = 1), both sigma^2 choices and both kernels, the same seed
// gives the same rollout costs (1e-4 relative) and plans (1e-4 absolute) over several plan()
// calls; an LWPR model with velocity inputs runs on the plain kernel and is refused by the fast
// one; sampled plans are reproducible for a seed; plan() allocates nothing; per-step weighting,
// the terminal cost and the stall exploration on M = 4 (and M = 5) agree too. Runs on the GPU
// machine only (label "gpu").
#include <cmath>
#include <cstring>
#include <memory>
#include <string>

#include <doctest/doctest.h>

#include "gpu/cuda_optimizer.h"
#include "tests/common/alloc_counter.h"
#include "tests/gpu/gpu_test_util.h"

namespace pi2rh {
namespace {

using gpu_test::compare_backends;
using gpu_test::goal_of;
using gpu_test::gpu_present;
using gpu_test::guided;
using gpu_test::state_at;
using gpu_test::test_config;
using gpu_test::test_task;
using gpu_test::Worst;

struct PaperModel {
  std::unique_ptr<LwprFlatQuad4> flat;
  LwprModel4 model;
};

PaperModel paper_inputs_model() {
  PaperModel m;
  m.flat = gpu_test::train_flat<LwprFlatQuad4>("roll,pitch,yaw,thrust", &m.model.inputs);
  m.model.flat = m.flat.get();
  REQUIRE(m.model.shared_prediction());
  MESSAGE("LWPR receptive fields: " << m.flat->n_rf[0] << ", " << m.flat->n_rf[1] << ", "
                                    << m.flat->n_rf[2]);
  return m;
}

OptimizerConfig sub_config(int m, SubrolloutVariance v, CudaKernel kernel, std::uint64_t seed) {
  OptimizerConfig c = test_config(seed, kernel);
  c.subrollouts = m;
  c.variance = v;
  return c;
}

// Tolerances of the issue (1e-4 relative on costs, 1e-4 absolute on the plan); both backends run
// the same float operations in the same order (control/subrollout.h), so the costs are expected
// to be bit-identical (the mismatch count is printed; see tests/gpu/cuda_optimizer_test.cc for
// the one source of rare last-ulp differences, the normalizer's double sum).
void check_sub_agree(const LwprModel4& model, int m, SubrolloutVariance v, CudaKernel kernel,
                     int calls) {
  CAPTURE(m);
  CAPTURE(to_string(v));
  CAPTURE(to_string(kernel));
  std::string ran;
  const Worst w = compare_backends(model, sub_config(m, v, kernel, 21), calls, &ran);
  MESSAGE("M = " << m << ", " << to_string(v) << ", " << ran
                 << " kernel: worst cost relative difference " << w.cost_rel
                 << ", worst plan difference " << w.plan_abs << ", costs not bit-identical "
                 << w.cost_mismatches << " of " << 1000 * calls);
  CHECK(ran == std::string(to_string(kernel)));
  CHECK(w.cost_rel < 1e-4);
  CHECK(w.plan_abs < 1e-4);
}

TEST_CASE("CUDA and CPU sub-rollouts agree: M = 4") {
  REQUIRE(gpu_present());
  const PaperModel p = paper_inputs_model();
  for (CudaKernel kernel : {CudaKernel::kFast, CudaKernel::kPlain}) {
    check_sub_agree(p.model, 4, SubrolloutVariance::kMixture, kernel, 4);
    check_sub_agree(p.model, 4, SubrolloutVariance::kConfidence, kernel, 4);
  }
}

TEST_CASE("CUDA and CPU sub-rollouts agree: M = 32") {
  REQUIRE(gpu_present());
  const PaperModel p = paper_inputs_model();
  for (CudaKernel kernel : {CudaKernel::kFast, CudaKernel::kPlain})
    check_sub_agree(p.model, 32, SubrolloutVariance::kMixture, kernel, 3);
}

TEST_CASE("CUDA and CPU sub-rollouts agree: the sampled M = 1 and a non-power-of-two M = 5") {
  REQUIRE(gpu_present());
  const PaperModel p = paper_inputs_model();
  check_sub_agree(p.model, 1, SubrolloutVariance::kMixture, CudaKernel::kFast, 3);
  check_sub_agree(p.model, 5, SubrolloutVariance::kConfidence, CudaKernel::kFast, 3);
  check_sub_agree(p.model, 5, SubrolloutVariance::kConfidence, CudaKernel::kPlain, 3);
}

// As check_sub_agree, with per_step (the rollouts' cost-to-go the mean of their sub-rollouts'),
// the terminal cost of each sub-rollout's last state and the stall exploration (on for some of
// the calls; see tests/gpu/cuda_optimizer_test.cc check_guided_agree for the tolerances).
void check_guided_sub_agree(const LwprModel4& model, int m, SubrolloutVariance v, Weighting wt,
                            CudaKernel kernel) {
  CAPTURE(m);
  CAPTURE(to_string(v));
  CAPTURE(to_string(wt));
  CAPTURE(to_string(kernel));
  const int calls = 6;
  std::string ran;
  const Worst w = compare_backends(model, guided(sub_config(m, v, kernel, 21), wt), calls, &ran);
  MESSAGE("M = " << m << ", " << to_string(v) << ", " << to_string(wt) << ", terminal, stall, "
                 << ran << " kernel: worst cost relative difference " << w.cost_rel
                 << ", worst plan difference " << w.plan_abs << ", costs not bit-identical "
                 << w.cost_mismatches << " of " << 1000 * calls << ", stalled plans "
                 << w.stalled_plans);
  CHECK(ran == std::string(to_string(kernel)));
  CHECK(w.stalled_plans > 0);
  CHECK(w.stalled_plans < calls);
  CHECK(w.cost_rel < 1e-4);
  CHECK(w.plan_abs < 1e-4);
}

TEST_CASE("CUDA and CPU sub-rollouts agree with per_step, terminal cost and stall: M = 4, 5") {
  REQUIRE(gpu_present());
  const PaperModel p = paper_inputs_model();
  for (CudaKernel kernel : {CudaKernel::kFast, CudaKernel::kPlain}) {
    check_guided_sub_agree(p.model, 4, SubrolloutVariance::kMixture, Weighting::kPerStep, kernel);
    check_guided_sub_agree(p.model, 4, SubrolloutVariance::kConfidence, Weighting::kTotal, kernel);
    check_guided_sub_agree(p.model, 5, SubrolloutVariance::kConfidence, Weighting::kPerStep,
                           kernel);
  }
}

TEST_CASE("an LWPR model with velocity inputs: the plain kernel agrees, the fast one is refused") {
  REQUIRE(gpu_present());
  LwprModel8 model;
  const auto flat =
      gpu_test::train_flat<LwprFlatQuad8>("roll,pitch,yaw,thrust,vx,vy,vz", &model.inputs);
  model.flat = flat.get();
  REQUIRE_FALSE(model.shared_prediction());
  std::string err;
  CHECK(make_cuda_optimizer(sub_config(4, SubrolloutVariance::kMixture, CudaKernel::kFast, 1),
                            model, test_task(), &err) == nullptr);
  CHECK(err.find("no velocity inputs") != std::string::npos);
  std::string ran;
  const Worst w = compare_backends(
      model, sub_config(4, SubrolloutVariance::kMixture, CudaKernel::kAuto, 21), 3, &ran);
  MESSAGE("velocity inputs, M = 4, " << ran << " kernel: worst cost relative difference "
                                     << w.cost_rel << ", worst plan difference " << w.plan_abs
                                     << ", costs not bit-identical " << w.cost_mismatches);
  CHECK(ran == "plain");
  CHECK(w.cost_rel < 1e-4);
  CHECK(w.plan_abs < 1e-4);
  // And with per_step, the terminal cost and the stall exploration (the generic path's).
  const Worst g = compare_backends(
      model, guided(sub_config(4, SubrolloutVariance::kMixture, CudaKernel::kAuto, 21)), 6, &ran);
  MESSAGE("velocity inputs, M = 4, per_step, terminal, stall: worst cost relative difference "
          << g.cost_rel << ", worst plan difference " << g.plan_abs << ", stalled plans "
          << g.stalled_plans);
  CHECK(g.stalled_plans > 0);
  CHECK(g.cost_rel < 1e-4);
  CHECK(g.plan_abs < 1e-4);
}

TEST_CASE("CUDA sub-rollouts are reproducible for a seed and depend on it") {
  REQUIRE(gpu_present());
  const PaperModel p = paper_inputs_model();
  const Task task = test_task();
  std::string err;
  auto a = make_cuda_optimizer(sub_config(8, SubrolloutVariance::kMixture, CudaKernel::kAuto, 3),
                               p.model, task, &err);
  auto b = make_cuda_optimizer(sub_config(8, SubrolloutVariance::kMixture, CudaKernel::kAuto, 3),
                               p.model, task, &err);
  auto c = make_cuda_optimizer(sub_config(8, SubrolloutVariance::kMixture, CudaKernel::kAuto, 4),
                               p.model, task, &err);
  REQUIRE(a);
  REQUIRE(b);
  REQUIRE(c);
  CHECK(std::string(a->kernel_name()) == "fast");
  int same_ab = 0, same_ac = 0, n = 0;
  for (int i = 0; i < 3; ++i) {
    Stamped<Plan> pa, pb, pc;
    REQUIRE(a->plan(state_at(i), goal_of(task), &pa) == Status::kOk);
    REQUIRE(b->plan(state_at(i), goal_of(task), &pb) == Status::kOk);
    REQUIRE(c->plan(state_at(i), goal_of(task), &pc) == Status::kOk);
    for (int t = 0; t < 50; ++t) {
      for (int ch = 0; ch < kControlDim; ++ch) {
        same_ab += pa.value.u[t][ch] == pb.value.u[t][ch];
        same_ac += pa.value.u[t][ch] == pc.value.u[t][ch];
        ++n;
      }
    }
  }
  CHECK(same_ab == n);      // bit-identical: fixed orders
  CHECK(same_ac < n / 10);  // another seed: nearly every entry moves
}

TEST_CASE("CUDA plan() with sub-rollouts allocates nothing after the first call") {
  REQUIRE(gpu_present());
  const PaperModel p = paper_inputs_model();
  const Task task = test_task();
  std::string err;
  auto o = make_cuda_optimizer(
      sub_config(16, SubrolloutVariance::kConfidence, CudaKernel::kAuto, 8), p.model, task, &err);
  REQUIRE(o);
  Stamped<Plan> plan;
  REQUIRE(o->plan(state_at(0), goal_of(task), &plan) == Status::kOk);
  Status st[5];
  const long before = test::allocations();
  for (int i = 0; i < 5; ++i) st[i] = o->plan(state_at(1 + i), goal_of(task), &plan);
  const long allocated = test::allocations() - before;
  for (Status s : st) CHECK(s == Status::kOk);
  CHECK(allocated == 0);
}

}  // namespace
}  // namespace pi2rh
