// The CUDA backend of PI^2-RH (gpu/cuda_optimizer.h): the host side. Kernels: gpu/cuda_kernels.cuh
// (plain rollouts, weights, update) and gpu/cuda_fast_kernel.cuh (the factored rollout). Their CPU
// twins are control/sampling_optimizer.h and control/subrollout_tile.h; tests/gpu checks that the
// backends agree.
#include <cuda_runtime.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

#include "control/distance_field.h"
#include "control/noise.h"
#include "control/warm_start.h"
#include "gpu/cuda_fast_kernel.cuh"
#include "gpu/cuda_kernels.cuh"
#include "gpu/cuda_optimizer.h"
#include "gpu/plan_inputs.h"

namespace pi2rh {
namespace {

using cuda::DevBlock;

// Rollout blocks of the update above which its block partials run in a grid of their own.
constexpr int kFewUpdateBlocks = 8;
// Shared memory a block gets without opting in.
constexpr size_t kDefaultSmemBytes = 48 * 1024;

bool device_usable(std::string* why) {
  int n = 0;
  const cudaError_t e = cudaGetDeviceCount(&n);
  if (e != cudaSuccess) {
    if (why)
      *why =
          std::string("no usable CUDA device (cudaGetDeviceCount: ") + cudaGetErrorString(e) + ")";
    cudaGetLastError();
    return false;
  }
  if (n == 0) {
    if (why) *why = "no usable CUDA device (cudaGetDeviceCount found 0 devices)";
    return false;
  }
  return true;
}

int next_pow2(int m) {
  int p = 1;
  while (p < m) p *= 2;
  return p;
}

// Model is AnalyticModel or an LwprModelT whose flat pointer is a device pointer here.
template <class Model>
class CudaOptimizerT final : public CudaOptimizer {
  static constexpr bool kLearned = !std::is_same_v<Model, AnalyticModel>;

 public:
  ~CudaOptimizerT() override {
    if (stream_) cudaStreamSynchronize(stream_);
    if (exec_) cudaGraphExecDestroy(exec_);
    if (graph_) cudaGraphDestroy(graph_);
    cudaFree(d_blk_);
    cudaFree(d_eps_);
    cudaFree(d_cost_);
    cudaFree(d_w_);
    cudaFree(d_part_);
    cudaFree(d_step_cost_);
    cudaFree(d_step_w_);
    cudaFree(d_sub_step_);
    cudaFree(d_fields_);
    cudaFree(d_flat_);
    cudaFreeHost(h_up_);
    cudaFreeHost(h_down_);
    if (stream_) cudaStreamDestroy(stream_);
  }

  // flat/flat_bytes: the host LWPR export to upload (null for the analytic model). fields: the
  // task's distance fields (one per waypoint, attached to cost with host views) to upload once
  // here; cost's views are pointed at the device copies.
  std::string configure(const OptimizerConfig& cfg, const Model& model, const NavigationCost& cost,
                        const void* flat, size_t flat_bytes,
                        const std::vector<DistanceField>& fields) {
    if (std::string e = cfg.validate(model.params()); !e.empty()) return e;
    if constexpr (Model::kNoiseDim == 0) {
      if (cfg.subrollouts != 1 || cfg.samples_model())
        return "this dynamics model is deterministic (no predicted variance): subrollouts must be "
               "1 "
               "and variance auto or mean (got subrollouts " +
               std::to_string(cfg.subrollouts) + ", variance " + to_string(cfg.variance) + ")";
    }
    std::string why;
    if (!device_usable(&why)) return why;
    cfg_ = cfg;
    model_ = model;
    cost_ = cost;
    if constexpr (kLearned) {
      model_.variance = cfg.effective_variance() == SubrolloutVariance::kConfidence
                            ? LwprVariance::kConfidence
                            : LwprVariance::kMixture;
    }
    std::string err;
    const auto ok = [&err](cudaError_t e, const char* what) {
      if (e == cudaSuccess) return true;
      err = std::string("CUDA set-up failed at ") + what + ": " + cudaGetErrorString(e);
      cudaGetLastError();
      return false;
    };
    int device = 0, sms = 1, smem_optin = 0, smem_sm = 0;
    if (!ok(cudaGetDevice(&device), "cudaGetDevice") ||
        !ok(cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, device),
            "cudaDeviceGetAttribute(SMs)") ||
        !ok(cudaDeviceGetAttribute(&smem_optin, cudaDevAttrMaxSharedMemoryPerBlockOptin, device),
            "cudaDeviceGetAttribute(shared memory)") ||
        !ok(cudaDeviceGetAttribute(&smem_sm, cudaDevAttrMaxSharedMemoryPerMultiprocessor, device),
            "cudaDeviceGetAttribute(shared memory per SM)"))
      return err;
    if (std::string e =
            choose_kernel(sms, static_cast<size_t>(smem_optin), static_cast<size_t>(smem_sm));
        !e.empty())
      return e;
    const size_t k = static_cast<size_t>(cfg.rollouts), t = static_cast<size_t>(cfg.horizon);
    update_blocks_ = (cfg.rollouts + cuda::kUpdateBlock - 1) / cuda::kUpdateBlock;
    if (!ok(cudaStreamCreateWithFlags(&stream_, cudaStreamNonBlocking), "cudaStreamCreate") ||
        !ok(cudaMalloc(&d_blk_, sizeof(DevBlock)), "cudaMalloc(block)") ||
        !ok(cudaMalloc(&d_eps_, t * kControlDim * k * sizeof(float)), "cudaMalloc(eps)") ||
        !ok(cudaMalloc(&d_cost_, k * sizeof(float)), "cudaMalloc(costs)") ||
        !ok(cudaMalloc(&d_w_, k * sizeof(float)), "cudaMalloc(weights)") ||
        !ok(cudaMallocHost(&h_up_, sizeof(DevBlock)), "cudaMallocHost(up)") ||
        !ok(cudaMallocHost(&h_down_, sizeof(DevBlock)), "cudaMallocHost(down)"))
      return err;
    if (update_blocks_ > kFewUpdateBlocks &&
        !ok(cudaMalloc(&d_part_, t * static_cast<size_t>(update_blocks_) * cuda::kUpdateThreads *
                                     sizeof(float)),
            "cudaMalloc(update partials)"))
      return err;
    if (flat) {
      if (!ok(cudaMalloc(&d_flat_, flat_bytes), "cudaMalloc(LWPR flat)") ||
          !ok(cudaMemcpy(d_flat_, flat, flat_bytes, cudaMemcpyHostToDevice),
              "cudaMemcpy(LWPR flat)"))
        return err;
      if constexpr (kLearned) model_.flat = static_cast<decltype(model_.flat)>(d_flat_);
    }
    if (fast_ && fast_smem_ > kDefaultSmemBytes &&
        !ok(cudaFuncSetAttribute(cuda::fast_kernel<Model>,
                                 cudaFuncAttributeMaxDynamicSharedMemorySize,
                                 static_cast<int>(fast_smem_)),
            "cudaFuncSetAttribute(shared memory)"))
      return err;
    if (cfg.weighting == Weighting::kPerStep) {
      if (!ok(cudaMalloc(&d_step_cost_, t * k * sizeof(float)), "cudaMalloc(step costs)") ||
          !ok(cudaMalloc(&d_step_w_, t * k * sizeof(float)), "cudaMalloc(step weights)"))
        return err;
      // The plain sampled kernel's per-sub-rollout step costs (the fast one keeps them in shared
      // memory).
      if (cfg.samples_model() && !fast_ &&
          !ok(cudaMalloc(&d_sub_step_,
                         t * k * static_cast<size_t>(next_pow2(cfg.subrollouts)) * sizeof(float)),
              "cudaMalloc(sub-rollout step costs)"))
        return err;
    }
    if (!fields.empty()) {
      size_t nodes = 0;
      for (const DistanceField& f : fields)
        nodes += static_cast<size_t>(f.nx()) * static_cast<size_t>(f.ny());
      if (!ok(cudaMalloc(&d_fields_, nodes * sizeof(float)), "cudaMalloc(distance fields)"))
        return err;
      size_t off = 0;
      for (int i = 0; i < cost_.n_fields; ++i) {
        const DistanceFieldView hv = fields[static_cast<size_t>(i)].view();
        const size_t n = static_cast<size_t>(hv.nx) * static_cast<size_t>(hv.ny);
        if (!ok(cudaMemcpy(d_fields_ + off, hv.d, n * sizeof(float), cudaMemcpyHostToDevice),
                "cudaMemcpy(distance field)"))
          return err;
        cost_.fields[i] = hv;
        cost_.fields[i].d = d_fields_ + off;
        off += n;
      }
      cost_.set_goal(Goal{});
    }
    if (!ok(cudaMemset(d_cost_, 0, k * sizeof(float)), "cudaMemset(costs)")) return err;
    inputs_.configure(cfg_, model_.params(), cost_);
    configured_ = true;
    capture_graph();
    reset();
    return {};
  }

  void reset() noexcept override {
    warm_.reset(model_.params().hover_thrust_n());
    inputs_.reset();
  }

  Status plan(const Stamped<State>& state, const Goal& goal, Stamped<Plan>* out) noexcept override {
    if (!configured_) return Status::kNotConfigured;
    for (int i = 0; i < kStateDim; ++i) {
      if (!std::isfinite(state.value[i])) return Status::kNonFinite;
    }
    const TimeNs dt_ns = s_to_ns(cfg_.dt_s);
    shift_warm_start(state.measured_ns, dt_ns);
    inputs_.fill(state, goal, warm_, iteration_counter_, h_up_);
    bool launched;
    if (fail_next_launch_) {
      launched = enqueue(true);
      fail_next_launch_ = false;
    } else if (exec_) {
      launched = cudaGraphLaunch(exec_, stream_) == cudaSuccess;
    } else {
      launched = enqueue(false);
    }
    if (!launched || cudaStreamSynchronize(stream_) != cudaSuccess) return device_failure();
    // Every iteration that started counts, as on the CPU (which stops after a failed one).
    const int failed = h_down_->failed_iteration;
    iteration_counter_ += static_cast<std::uint32_t>(failed > 0 ? failed : cfg_.iterations);
    stats_.min_cost = h_down_->min_cost;
    stats_.mean_cost = h_down_->mean_cost;
    stats_.effective_samples = h_down_->effective_samples;
    for (int t = 0; t < cfg_.horizon; ++t) {
      for (int c = 0; c < kControlDim; ++c) warm_.nominal[t][c] = h_down_->nominal[t][c];
    }
    // Never hand out, nor warm-start from, a plan that is not finite.
    if (failed != 0 || !warm_.finite(cfg_.horizon)) {
      reset();
      ++stats_.failed_plans;
      return Status::kNonFinite;
    }
    warm_.emit(state.measured_ns, dt_ns, cfg_.horizon, out);
    ++stats_.plans;
    return Status::kOk;
  }

  const OptimizerStats& stats() const noexcept override { return stats_; }
  const char* backend_name() const noexcept override { return "cuda"; }
  const char* kernel_name() const noexcept override { return fast_ ? "fast" : "plain"; }
  int rollouts_per_block() const noexcept override { return fast_ ? rpb_ : 0; }
  bool uses_graph() const noexcept override { return exec_ != nullptr; }

  Status download_costs(float* costs, int n) noexcept override {
    if (!configured_ || n < 0 || n > cfg_.rollouts) return Status::kInvalidArgument;
    if (cudaMemcpyAsync(costs, d_cost_, static_cast<size_t>(n) * sizeof(float),
                        cudaMemcpyDeviceToHost, stream_) != cudaSuccess ||
        cudaStreamSynchronize(stream_) != cudaSuccess) {
      cudaGetLastError();
      return Status::kDeviceError;
    }
    return Status::kOk;
  }

  void fail_next_launch_for_test() noexcept override { fail_next_launch_ = true; }

 private:
  // Picks the rollout kernel and sizes the fast one's blocks; an error when the config asks for
  // the fast kernel where it does not apply.
  std::string choose_kernel(int sms, size_t smem_optin, size_t smem_sm) {
    bool fast_ok = true;
    std::string why_not;
    if constexpr (kLearned) {
      // Asked here, while model_.flat still points at host memory (it is the device copy after
      // set-up, which host code must never dereference).
      tile_ = model_.is_tile_capable();
      if (!tile_ || !model_.shared_prediction()) {
        fast_ok = false;
        why_not =
            "the fast CUDA kernel needs an LWPR model with a Gaussian kernel and no velocity "
            "inputs (its sub-rollouts share one prediction per step)";
      }
    }
    const int m = cfg_.subrollouts, k = cfg_.rollouts;
    const auto smem_of = [&](int rpb) {
      return cuda::fast_smem_floats(rpb, cfg_.horizon, m, next_pow2(m)) * sizeof(float);
    };
    // Blocks of rpb rollouts one multiprocessor holds: the launch bounds' 4, fewer where shared
    // memory runs out (1 KB a block is the runtime's; the static part is the task geometry).
    const auto resident = [&](int rpb) {
      const size_t per = smem_of(rpb) + sizeof(Arena) + sizeof(CostParams) + 1024;
      return std::min<size_t>(cuda::kFastBlocksPerSm, smem_sm / per);
    };
    const int most = std::max(1, 8 / m);  // 8 sub-rollouts per block up to M = 8, then one rollout
    if (cfg_.cuda_rollouts_per_block > 0) {
      rpb_ = std::min(cfg_.cuda_rollouts_per_block, k);
    } else {
      // A block's time is mostly its sequential phases (the attitude walk, the motion and cost
      // sums), so the kernel takes about one block's time per wave of resident blocks: the fewest
      // rollouts per block that put the whole grid in one wave; where none does, the most, capped
      // so that every multiprocessor still gets 4 blocks.
      rpb_ = 0;
      for (int r = 1; r <= most && rpb_ == 0; ++r)
        if (static_cast<size_t>((k + r - 1) / r) <= resident(r) * static_cast<size_t>(sms))
          rpb_ = r;
      if (rpb_ == 0) rpb_ = std::max(1, std::min(most, k / (4 * std::max(1, sms))));
    }
    fast_smem_ = smem_of(rpb_);
    if (fast_ok && fast_smem_ > smem_optin) {
      fast_ok = false;
      why_not = "the fast CUDA kernel needs " + std::to_string(fast_smem_) +
                " bytes of shared memory per block for this horizon and M, the device has " +
                std::to_string(smem_optin);
    }
    if (cfg_.cuda_kernel == CudaKernel::kFast && !fast_ok) return why_not;
    fast_ = cfg_.cuda_kernel != CudaKernel::kPlain && fast_ok;
    return {};
  }

  cuda::RolloutArgs rollout_args() const {
    cuda::RolloutArgs a{};
    a.k = cfg_.rollouts;
    a.t_n = cfg_.horizon;
    a.hold = cfg_.noise_hold_steps;
    a.m_n = cfg_.subrollouts;
    a.dt = cfg_.dt_s;
    for (int c = 0; c < kControlDim; ++c) a.hover[c] = 0.f;
    a.hover[kThrust] = model_.params().hover_thrust_n();
    a.lam_ctrl = cfg_.lambda * cost_.control_cost_scale();
    return a;
  }

  // One rollout launch of iteration it; block = 0 takes the kernel's own block size (the test
  // hook passes an invalid one).
  bool launch_rollouts(int it, unsigned block) noexcept {
    const cuda::RolloutArgs a = rollout_args();
    const bool sampled = cfg_.samples_model();
    if (fast_) {
      cuda::FastArgs f{};
      f.r = a;
      f.rpb = rpb_;
      f.p = next_pow2(cfg_.subrollouts);
      f.sampled = sampled ? 1 : 0;
      f.tile_order = kLearned && !sampled ? 1 : 0;
      f.per_step = d_step_cost_ ? 1 : 0;
      f.terminal_weight = cost_.terminal_weight;
      f.cost = cost_.params;
      f.arena = cost_.arena;
      const unsigned grid = static_cast<unsigned>((cfg_.rollouts + rpb_ - 1) / rpb_);
      cuda::fast_kernel<Model><<<grid, block ? block : cuda::kFastThreads, fast_smem_, stream_>>>(
          model_, f, it, d_blk_, d_eps_, d_cost_, d_step_cost_);
    } else if (sampled) {
      if constexpr (Model::kNoiseDim > 0) {
        const int p = next_pow2(cfg_.subrollouts);
        const long threads = static_cast<long>(cfg_.rollouts) * p;
        const unsigned grid =
            static_cast<unsigned>((threads + cuda::kRolloutBlock - 1) / cuda::kRolloutBlock);
        cuda::sampled_kernel<Model><<<grid, block ? block : cuda::kRolloutBlock, 0, stream_>>>(
            model_, cost_, a, p, it, d_blk_, d_eps_, d_cost_, d_sub_step_, d_step_cost_);
      }
    } else {
      const unsigned grid =
          static_cast<unsigned>((cfg_.rollouts + cuda::kRolloutBlock - 1) / cuda::kRolloutBlock);
      const unsigned b = block ? block : cuda::kRolloutBlock;
      if (tile_) {
        if constexpr (kLearned)
          cuda::rollout_kernel<Model, true><<<grid, b, 0, stream_>>>(model_, cost_, a, it, d_blk_,
                                                                     d_eps_, d_cost_, d_step_cost_);
      } else {
        cuda::rollout_kernel<Model, false>
            <<<grid, b, 0, stream_>>>(model_, cost_, a, it, d_blk_, d_eps_, d_cost_, d_step_cost_);
      }
    }
    return cudaGetLastError() == cudaSuccess;
  }

  // Upload, every iteration's kernels, download, on stream_ (captured into the graph, or run
  // directly). False on any CUDA error.
  bool enqueue(bool fail_first_launch) noexcept {
    if (cudaMemcpyAsync(d_blk_, h_up_, sizeof(DevBlock), cudaMemcpyHostToDevice, stream_) !=
        cudaSuccess)
      return false;
    const QuadParams params = model_.params();
    for (int it = 0; it < cfg_.iterations; ++it) {
      // The test hook: 2048 threads per block exceeds every device's limit.
      if (!launch_rollouts(it, it == 0 && fail_first_launch ? 2048U : 0U)) return false;
      cuda::weights_kernel<<<1, cuda::kWeightThreads, 0, stream_>>>(d_cost_, cfg_.rollouts,
                                                                    cfg_.lambda, it, d_blk_, d_w_);
      if (cudaGetLastError() != cudaSuccess) return false;
      const unsigned t_n = static_cast<unsigned>(cfg_.horizon);
      // Per-step weighting: a weight row per step, and step t's update takes row t.
      const float* w = d_w_;
      size_t w_stride = 0;
      if (d_step_cost_) {
        cuda::step_weights_kernel<<<t_n, cuda::kWeightThreads, 0, stream_>>>(
            d_step_cost_, cfg_.rollouts, cfg_.lambda, d_blk_, d_step_w_);
        if (cudaGetLastError() != cudaSuccess) return false;
        w = d_step_w_;
        w_stride = static_cast<size_t>(cfg_.rollouts);
      }
      if (update_blocks_ <= kFewUpdateBlocks) {
        cuda::update_kernel<<<t_n, cuda::kUpdateThreads, 0, stream_>>>(
            d_eps_, w, w_stride, cfg_.rollouts, params, d_blk_);
      } else {
        const dim3 grid(static_cast<unsigned>(update_blocks_), t_n);
        cuda::update_partials_kernel<<<grid, cuda::kUpdateThreads, 0, stream_>>>(
            d_eps_, w, w_stride, cfg_.rollouts, d_blk_, d_part_);
        if (cudaGetLastError() != cudaSuccess) return false;
        cuda::update_finish_kernel<<<t_n, cuda::kUpdateThreads, 0, stream_>>>(
            d_part_, update_blocks_, params, d_blk_);
      }
      if (cudaGetLastError() != cudaSuccess) return false;
    }
    return cudaMemcpyAsync(h_down_, d_blk_, sizeof(DevBlock), cudaMemcpyDeviceToHost, stream_) ==
           cudaSuccess;
  }

  // Captures enqueue() into a graph replayed by plan(); on any failure plan() enqueues directly.
  void capture_graph() noexcept {
    if (cudaStreamBeginCapture(stream_, cudaStreamCaptureModeThreadLocal) != cudaSuccess) {
      cudaGetLastError();
      return;
    }
    const bool enqueued = enqueue(false);
    cudaGraph_t g = nullptr;
    const cudaError_t end = cudaStreamEndCapture(stream_, &g);
    if (!enqueued || end != cudaSuccess || g == nullptr ||
        cudaGraphInstantiate(&exec_, g, 0) != cudaSuccess) {
      if (g) cudaGraphDestroy(g);
      exec_ = nullptr;
      cudaGetLastError();
      return;
    }
    graph_ = g;
  }

  Status device_failure() noexcept {
    cudaGetLastError();  // clear a non-sticky error so a later plan() can succeed
    cudaStreamSynchronize(stream_);
    cudaGetLastError();
    iteration_counter_ += static_cast<std::uint32_t>(cfg_.iterations);
    reset();
    ++stats_.device_errors;
    return Status::kDeviceError;
  }

  void shift_warm_start(TimeNs t0_ns, TimeNs dt_ns) noexcept {
    stats_.shift_steps = warm_.shift(t0_ns, dt_ns, cfg_.horizon, model_.params().hover_thrust_n());
  }

  OptimizerConfig cfg_;
  Model model_{};
  NavigationCost cost_{};
  bool configured_ = false;
  bool fail_next_launch_ = false;
  bool fast_ = false;
  int rpb_ = 1;            // rollouts per block of the fast kernel
  size_t fast_smem_ = 0;   // its dynamic shared memory per block
  int update_blocks_ = 1;  // rollout blocks of the update (kUpdateBlock rollouts each)
  std::uint32_t iteration_counter_ = 0;
  WarmStart warm_;
  cuda::PlanInputs inputs_;  // fills h_up_ per plan (the stall watch lives here, host-side)
  OptimizerStats stats_;
  cudaStream_t stream_ = nullptr;
  cudaGraph_t graph_ = nullptr;
  cudaGraphExec_t exec_ = nullptr;
  DevBlock* d_blk_ = nullptr;
  DevBlock* h_up_ = nullptr;      // pinned
  DevBlock* h_down_ = nullptr;    // pinned
  float* d_eps_ = nullptr;        // [horizon][kControlDim][rollouts]
  float* d_cost_ = nullptr;       // [rollouts]
  float* d_w_ = nullptr;          // [rollouts]
  float* d_part_ = nullptr;       // [horizon][update blocks][kControlDim][kLanes]
  float* d_step_cost_ = nullptr;  // per-step weighting: [horizon][rollouts] cost-to-go
  float* d_step_w_ = nullptr;     // per-step weighting: [horizon][rollouts] weights
  bool tile_ = false;  // LWPR with Gaussian kernels: the plain kernel's tile path (choose_kernel)
  float* d_sub_step_ = nullptr;  // per-step, plain sampled: [horizon][rollouts p] sub-rollouts'
  float* d_fields_ = nullptr;    // the task's distance fields, one after the other
  void* d_flat_ = nullptr;
};

template <class Model>
std::unique_ptr<CudaOptimizer> make(const OptimizerConfig& cfg, const Model& model,
                                    const Task& task, const void* flat, size_t flat_bytes,
                                    std::string* error) {
  auto opt = std::make_unique<CudaOptimizerT<Model>>();
  NavigationCost cost{task.cost, task.arena, Goal{}};
  // The terminal cost's fields, built on the host as the CPU backend builds them
  // (control/cpu_optimizer.cc), uploaded once by configure().
  std::vector<DistanceField> fields;
  if (cfg.terminal_weight > 0.f) {
    if (std::string e = cfg.validate(model.params()); !e.empty()) {
      if (error) *error = e;
      return nullptr;
    }
    if (std::string e =
            build_waypoint_fields(task, cfg.terminal_grid_m, cfg.terminal_clearance_m, &fields);
        !e.empty()) {
      if (error) *error = e;
      return nullptr;
    }
    attach_fields(task, fields, cfg.terminal_weight, &cost);
  }
  if (std::string e = opt->configure(cfg, model, cost, flat, flat_bytes, fields); !e.empty()) {
    if (error) *error = e;
    return nullptr;
  }
  return opt;
}

template <class Model>
std::unique_ptr<CudaOptimizer> make_learned(const OptimizerConfig& cfg, const Model& model,
                                            const Task& task, std::string* error) {
  if (!model.flat) {
    if (error) *error = "LWPR model has no flat export";
    return nullptr;
  }
  return make(cfg, model, task, model.flat, sizeof(*model.flat), error);
}

}  // namespace

bool cuda_backend_available(std::string* why) { return device_usable(why); }

std::unique_ptr<CudaOptimizer> make_cuda_optimizer(const OptimizerConfig& cfg,
                                                   const AnalyticModel& model, const Task& task,
                                                   std::string* error) {
  return make(cfg, model, task, nullptr, 0, error);
}

std::unique_ptr<CudaOptimizer> make_cuda_optimizer(const OptimizerConfig& cfg,
                                                   const LwprModel4& model, const Task& task,
                                                   std::string* error) {
  return make_learned(cfg, model, task, error);
}

std::unique_ptr<CudaOptimizer> make_cuda_optimizer(const OptimizerConfig& cfg,
                                                   const LwprModel8& model, const Task& task,
                                                   std::string* error) {
  return make_learned(cfg, model, task, error);
}

}  // namespace pi2rh
