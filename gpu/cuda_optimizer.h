// PI^2-RH on a CUDA GPU: the same Optimizer (control/optimizer.h) and the same function as the CPU
// backend (control/sampling_optimizer.h: noise indices, held noise, noise-free rollout 0, clamping,
// control-cost term on the deviation from hover, NaN/inf costs weight 0, sub-rollouts, total or
// per-step weighting, the terminal cost-to-go, the stall exploration, warm start), compiled from
// the same models/ and control/ headers. Host-only header (no CUDA types), so apps and tests link
// it from plain C++.
//
// Per plan(): one upload of the parameter block (state, goal and its distance field, the stall
// exploration's noise std and terminal factor from the host-side ProgressWatch, noise streams,
// warm-started nominal: gpu/plan_inputs.h) and one download of (plan, statistics), both through
// pinned buffers on the optimizer's own stream; in between, every iteration runs on the device
// without a host synchronization: rollouts, weights and normalizer (one block; per-step
// weighting also a block per step over the K x T cost-to-go), weighted update in the CPU's
// summation order and nominal clamp. The whole sequence is captured once into a CUDA graph and
// replayed (one launch per plan()); every per-plan value is in the uploaded block, so no kernel
// parameter baked into the graph changes. The distance fields (terminal_weight > 0) are built and
// uploaded once, in the factory. Rollout kernels
// (OptimizerConfig::cuda_kernel): "fast", the factored kernel of gpu/cuda_fast_kernel.cuh
// (analytic and LWPR models without velocity inputs); "plain", one thread per rollout or
// sub-rollout (gpu/cuda_kernels.cuh; every model). Both give the CPU's costs bit for bit. No
// allocation in plan(); every buffer (and the LWPR flat export, uploaded once) is made in the
// factory. Every CUDA call is checked: a failure makes plan() return Status::kDeviceError and
// reset the warm start; the optimizer stays usable.
//
// Kernels are compiled without FMA contraction (--fmad=false) so the device rounds as the CPU
// build does (which contracts nothing under -std=c++20); the cost: a little speed (gpu/PERF.md).
#pragma once

#include <memory>
#include <string>

#include "control/optimizer.h"
#include "control/task.h"
#include "models/analytic_model.h"
#include "models/lwpr_model.h"

namespace pi2rh {

// The CUDA optimizer with introspection for tests and tools (these synchronize; not for the loop).
class CudaOptimizer : public Optimizer {
 public:
  // The rollout costs S_k of the last iteration (n <= rollouts). kDeviceError on a failed copy.
  [[nodiscard]] virtual Status download_costs(float* costs, int n) noexcept = 0;
  // Test hook: the next plan()'s first kernel launch is made with an invalid configuration, so
  // the launch fails as a real one would (cudaErrorInvalidConfiguration).
  virtual void fail_next_launch_for_test() noexcept = 0;
  // The rollout kernel in use ("fast" or "plain") and whether plan() replays a CUDA graph.
  virtual const char* kernel_name() const noexcept = 0;
  // The fast kernel's rollouts per block (OptimizerConfig::cuda_rollouts_per_block or the
  // automatic choice); 0 on the plain kernel.
  virtual int rollouts_per_block() const noexcept = 0;
  virtual bool uses_graph() const noexcept = 0;
};

// True when this build has the CUDA backend and a device can be used; else false with the reason.
bool cuda_backend_available(std::string* why);

// Factories, one per dynamics model, as make_cpu_optimizer (control/cpu_optimizer.h). Null with
// *error set on a bad config, when no device is usable, or when device set-up fails. An LWPR
// model's flat export is copied to the device here (host copy may go after).
std::unique_ptr<CudaOptimizer> make_cuda_optimizer(const OptimizerConfig& cfg,
                                                   const AnalyticModel& model, const Task& task,
                                                   std::string* error);
std::unique_ptr<CudaOptimizer> make_cuda_optimizer(const OptimizerConfig& cfg,
                                                   const LwprModel4& model, const Task& task,
                                                   std::string* error);
std::unique_ptr<CudaOptimizer> make_cuda_optimizer(const OptimizerConfig& cfg,
                                                   const LwprModel8& model, const Task& task,
                                                   std::string* error);

}  // namespace pi2rh
