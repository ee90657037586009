// The CUDA backend of PI^2-RH (gpu/cuda_optimizer.h). The CPU twin of every kernel is
// control/sampling_optimizer.h; tests/gpu/cuda_optimizer_test.cc checks that they agree.
#include <cuda_runtime.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

#include "control/noise.h"
#include "control/rollout_sample.h"
#include "control/warm_start.h"
#include "gpu/cuda_optimizer.h"

namespace pi2rh {
namespace {

constexpr int kRolloutBlock = 128;  // threads per block of the rollout kernel
constexpr int kWeightThreads = 1024;
constexpr int kUpdateThreads = 256;

// The device-side state of one plan(): uploaded whole (x0, failure flag cleared, nominal) and
// downloaded whole (nominal, statistics, failure flag). ~2 KB each way.
struct DevBlock {
  float x0[kStateDim];
  int failed_iteration;  // 0: none; i + 1: iteration i had no usable weights (later ones skip)
  float min_cost, mean_cost, effective_samples;
  float nominal[kMaxHorizon][kControlDim];
};
static_assert(std::is_trivially_copyable_v<DevBlock>);

// Per-iteration constants of the rollout kernel, passed by value.
struct RolloutArgs {
  int k, t_n, hold;
  float dt;
  std::uint32_t stream;
  float sd[kControlDim], inv_var[kControlDim], hover[kControlDim];
  float lam_ctrl;
  int iteration;  // index within this plan()
};

// One thread per rollout; mirrors SamplingOptimizer::rollouts() for one lane (the tile path when
// kTile, else the step() path), so the arithmetic per rollout is the CPU's.
template <class Model, class Cost, bool kTile>
__global__ void rollout_kernel(Model model, Cost cost, RolloutArgs a, DevBlock* blk, float* eps,
                               float* cost_out) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= a.k || blk->failed_iteration != 0) return;
  float x[kStateDim];
  PI2RH_UNROLL
  for (int i = 0; i < kStateDim; ++i) x[i] = blk->x0[i];
  float cst = 0.f;
  int cr = 0;
  const size_t kk = static_cast<size_t>(a.k);
  for (int t = 0; t < a.t_n; ++t) {
    float nom[kControlDim], gain[kControlDim];
    PI2RH_UNROLL
    for (int c = 0; c < kControlDim; ++c) {
      nom[c] = blk->nominal[t][c];
      gain[c] = (nom[c] - a.hover[c]) * a.inv_var[c];
    }
    const size_t row = static_cast<size_t>(t) * kControlDim * kk + static_cast<size_t>(k);
    float* const e[kControlDim] = {&eps[row], &eps[row + kk], &eps[row + 2 * kk],
                                   &eps[row + 3 * kk]};
    float u[kControlDim];
    if constexpr (kTile) {
      cst += a.lam_ctrl * sample_control(a.stream, k, t, a.t_n, a.hold, nom, a.sd, gain,
                                         model.params(), e, 0, u);
      float xt[kStateDim][1], ut[kControlDim][1];
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) xt[i][0] = x[i];
      PI2RH_UNROLL
      for (int c = 0; c < kControlDim; ++c) ut[c][0] = u[c];
      model.template step_tile<1>(xt, ut, a.dt);
      PI2RH_UNROLL
      for (int i = 0; i < kStateDim; ++i) x[i] = xt[i][0];
      cst += cost.running(x, u, &cr);
    } else {
      const float ctrl =
          sample_control(a.stream, k, t, a.t_n, a.hold, nom, a.sd, gain, model.params(), e, 0, u);
      model.step(x, u, a.dt, nullptr);
      const float q = cost.running(x, u, &cr);
      cst += q + a.lam_ctrl * ctrl;
    }
  }
  cost_out[k] = cst;
}

// One block: S_min over the finite costs, w_k = exp(-(S_k - S_min)/lambda) normalized (sums in
// double), the statistics; as compute_weights (control/optimizer.cc). No usable weights: the
// iteration is marked failed and every later kernel of the plan() skips.
__global__ void weights_kernel(const float* costs, int n, float lambda, int iteration,
                               DevBlock* blk, float* w) {
  __shared__ float s_min[kWeightThreads];
  __shared__ double s_sum[kWeightThreads];
  __shared__ int s_cnt[kWeightThreads];
  if (blk->failed_iteration != 0) return;
  const int tid = threadIdx.x;
  float m = INFINITY;
  double fs = 0.0;
  int cnt = 0;
  for (int k = tid; k < n; k += kWeightThreads) {
    const float c = costs[k];
    if (isfinite(c)) {
      m = c < m ? c : m;
      fs += c;
      ++cnt;
    }
  }
  s_min[tid] = m;
  s_sum[tid] = fs;
  s_cnt[tid] = cnt;
  __syncthreads();
  for (int h = kWeightThreads / 2; h > 0; h /= 2) {
    if (tid < h) {
      s_min[tid] = fminf(s_min[tid], s_min[tid + h]);
      s_sum[tid] += s_sum[tid + h];
      s_cnt[tid] += s_cnt[tid + h];
    }
    __syncthreads();
  }
  const float smin = s_min[0];
  const double finite_sum = s_sum[0];
  const int finite = s_cnt[0];
  __syncthreads();
  const float inv_lambda = 1.0f / lambda;
  const bool usable = isfinite(smin) && lambda > 0.f && isfinite(inv_lambda);
  if (!usable) {
    for (int k = tid; k < n; k += kWeightThreads) w[k] = 0.f;
    if (tid == 0) {
      blk->min_cost = smin;
      blk->mean_cost = finite > 0 ? static_cast<float>(finite_sum / finite) : NAN;
      blk->effective_samples = 0.f;
      blk->failed_iteration = iteration + 1;
    }
    return;
  }
  double sum = 0.0;
  for (int k = tid; k < n; k += kWeightThreads) {
    const float c = costs[k];
    const float wk = isfinite(c) ? fast_exp(-(c - smin) * inv_lambda) : 0.f;
    w[k] = wk;
    sum += wk;
  }
  s_sum[tid] = sum;
  __syncthreads();
  for (int h = kWeightThreads / 2; h > 0; h /= 2) {
    if (tid < h) s_sum[tid] += s_sum[tid + h];
    __syncthreads();
  }
  const float inv_sum = static_cast<float>(1.0 / s_sum[0]);  // >= 1: the best rollout has w = 1
  __syncthreads();
  double sq = 0.0;
  for (int k = tid; k < n; k += kWeightThreads) {
    const float wk = w[k] * inv_sum;
    w[k] = wk;
    sq += static_cast<double>(wk) * wk;
  }
  s_sum[tid] = sq;
  __syncthreads();
  for (int h = kWeightThreads / 2; h > 0; h /= 2) {
    if (tid < h) s_sum[tid] += s_sum[tid + h];
    __syncthreads();
  }
  if (tid == 0) {
    blk->min_cost = smin;
    blk->mean_cost = static_cast<float>(finite_sum / finite);
    blk->effective_samples = static_cast<float>(1.0 / s_sum[0]);
  }
}

// One block per step t: u_t,c += sum_k w_k eps_t,k,c for the four channels, then clamp.
__global__ void update_kernel(const float* eps, const float* w, int n, QuadParams params,
                              DevBlock* blk) {
  __shared__ float s[kControlDim][kUpdateThreads];
  if (blk->failed_iteration != 0) return;
  const int t = blockIdx.x, tid = threadIdx.x;
  const size_t nn = static_cast<size_t>(n);
  const float* row = eps + static_cast<size_t>(t) * kControlDim * nn;
  float acc[kControlDim] = {0.f, 0.f, 0.f, 0.f};
  for (int k = tid; k < n; k += kUpdateThreads) {
    const float wk = w[k];
    PI2RH_UNROLL
    for (int c = 0; c < kControlDim; ++c) acc[c] += wk * row[c * nn + static_cast<size_t>(k)];
  }
  PI2RH_UNROLL
  for (int c = 0; c < kControlDim; ++c) s[c][tid] = acc[c];
  __syncthreads();
  for (int h = kUpdateThreads / 2; h > 0; h /= 2) {
    if (tid < h) {
      PI2RH_UNROLL
      for (int c = 0; c < kControlDim; ++c) s[c][tid] += s[c][tid + h];
    }
    __syncthreads();
  }
  if (tid == 0) {
    float u[kControlDim];
    PI2RH_UNROLL
    for (int c = 0; c < kControlDim; ++c) u[c] = blk->nominal[t][c] + s[c][0];
    clamp_control(params, u);
    PI2RH_UNROLL
    for (int c = 0; c < kControlDim; ++c) blk->nominal[t][c] = u[c];
  }
}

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

// Model is AnalyticModel or an LwprModelT whose flat pointer is a device pointer here.
template <class Model, bool kTile>
class CudaOptimizerT final : public CudaOptimizer {
 public:
  ~CudaOptimizerT() override {
    if (stream_) cudaStreamSynchronize(stream_);
    cudaFree(d_blk_);
    cudaFree(d_eps_);
    cudaFree(d_cost_);
    cudaFree(d_w_);
    cudaFree(d_flat_);
    cudaFreeHost(h_up_);
    cudaFreeHost(h_down_);
    if (stream_) cudaStreamDestroy(stream_);
  }

  // flat/flat_bytes: the host LWPR export to upload (null for the analytic model).
  std::string configure(const OptimizerConfig& cfg, const Model& model, const NavigationCost& cost,
                        const void* flat, size_t flat_bytes) {
    if (std::string e = cfg.validate(model.params()); !e.empty()) return e;
    std::string why;
    if (!device_usable(&why)) return why;
    cfg_ = cfg;
    model_ = model;
    cost_ = cost;
    const size_t k = static_cast<size_t>(cfg.rollouts), t = static_cast<size_t>(cfg.horizon);
    std::string err;
    const auto ok = [&err](cudaError_t e, const char* what) {
      if (e == cudaSuccess) return true;
      err = std::string("CUDA set-up failed at ") + what + ": " + cudaGetErrorString(e);
      cudaGetLastError();
      return false;
    };
    if (!ok(cudaStreamCreateWithFlags(&stream_, cudaStreamNonBlocking), "cudaStreamCreate") ||
        !ok(cudaMalloc(&d_blk_, sizeof(DevBlock)), "cudaMalloc(block)") ||
        !ok(cudaMalloc(&d_eps_, t * kControlDim * k * sizeof(float)), "cudaMalloc(eps)") ||
        !ok(cudaMalloc(&d_cost_, k * sizeof(float)), "cudaMalloc(costs)") ||
        !ok(cudaMalloc(&d_w_, k * sizeof(float)), "cudaMalloc(weights)") ||
        !ok(cudaMallocHost(&h_up_, sizeof(DevBlock)), "cudaMallocHost(up)") ||
        !ok(cudaMallocHost(&h_down_, sizeof(DevBlock)), "cudaMallocHost(down)"))
      return err;
    if (flat) {
      if (!ok(cudaMalloc(&d_flat_, flat_bytes), "cudaMalloc(LWPR flat)") ||
          !ok(cudaMemcpy(d_flat_, flat, flat_bytes, cudaMemcpyHostToDevice),
              "cudaMemcpy(LWPR flat)"))
        return err;
      if constexpr (!std::is_same_v<Model, AnalyticModel>) {
        model_.flat = static_cast<decltype(model_.flat)>(d_flat_);
      }
    }
    if (!ok(cudaMemset(d_cost_, 0, k * sizeof(float)), "cudaMemset(costs)")) return err;
    configured_ = true;
    reset();
    return {};
  }

  void reset() noexcept override { warm_.reset(model_.params().hover_thrust_n()); }

  Status plan(const Stamped<State>& state, const Goal& goal, Stamped<Plan>* out) noexcept override {
    if (!configured_) return Status::kNotConfigured;
    for (int i = 0; i < kStateDim; ++i) {
      if (!std::isfinite(state.value[i])) return Status::kNonFinite;
    }
    const TimeNs dt_ns = s_to_ns(cfg_.dt_s);
    shift_warm_start(state.measured_ns, dt_ns);
    for (int i = 0; i < kStateDim; ++i) h_up_->x0[i] = static_cast<float>(state.value[i]);
    h_up_->failed_iteration = 0;
    h_up_->min_cost = h_up_->mean_cost = h_up_->effective_samples = 0.f;
    for (int t = 0; t < kMaxHorizon; ++t) {
      for (int c = 0; c < kControlDim; ++c) h_up_->nominal[t][c] = warm_.nominal[t][c];
    }
    cost_.set_goal(goal);
    if (!launch_all()) return device_failure();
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
  // Upload, every iteration's kernels, download, one synchronization. False on any CUDA error.
  bool launch_all() noexcept {
    if (cudaMemcpyAsync(d_blk_, h_up_, sizeof(DevBlock), cudaMemcpyHostToDevice, stream_) !=
        cudaSuccess)
      return false;
    RolloutArgs a{};
    a.k = cfg_.rollouts;
    a.t_n = cfg_.horizon;
    a.hold = cfg_.noise_hold_steps;
    a.dt = cfg_.dt_s;
    for (int c = 0; c < kControlDim; ++c) {
      const float sd = cfg_.noise_std[c];
      a.sd[c] = sd;
      a.inv_var[c] = sd > 0.f ? 1.f / (sd * sd) : 0.f;
      a.hover[c] = 0.f;
    }
    a.hover[kThrust] = model_.params().hover_thrust_n();
    a.lam_ctrl = cfg_.lambda * cost_.control_cost_scale();
    const unsigned grid =
        static_cast<unsigned>((cfg_.rollouts + kRolloutBlock - 1) / kRolloutBlock);
    for (int it = 0; it < cfg_.iterations; ++it) {
      a.stream = noise_stream(cfg_.seed, iteration_counter_ + static_cast<std::uint32_t>(it));
      a.iteration = it;
      // The test hook: 2048 threads per block exceeds every device's limit.
      const unsigned block = fail_next_launch_ ? 2048U : static_cast<unsigned>(kRolloutBlock);
      fail_next_launch_ = false;
      rollout_kernel<Model, NavigationCost, kTile>
          <<<grid, block, 0, stream_>>>(model_, cost_, a, d_blk_, d_eps_, d_cost_);
      if (cudaGetLastError() != cudaSuccess) return false;
      weights_kernel<<<1, kWeightThreads, 0, stream_>>>(d_cost_, cfg_.rollouts, cfg_.lambda, it,
                                                        d_blk_, d_w_);
      if (cudaGetLastError() != cudaSuccess) return false;
      update_kernel<<<static_cast<unsigned>(cfg_.horizon), kUpdateThreads, 0, stream_>>>(
          d_eps_, d_w_, cfg_.rollouts, model_.params(), d_blk_);
      if (cudaGetLastError() != cudaSuccess) return false;
    }
    if (cudaMemcpyAsync(h_down_, d_blk_, sizeof(DevBlock), cudaMemcpyDeviceToHost, stream_) !=
        cudaSuccess)
      return false;
    return cudaStreamSynchronize(stream_) == cudaSuccess;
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
    stats_.shift_steps =
        warm_.shift(t0_ns, dt_ns, cfg_.horizon, model_.params().hover_thrust_n());
  }

  OptimizerConfig cfg_;
  Model model_{};
  NavigationCost cost_{};
  bool configured_ = false;
  bool fail_next_launch_ = false;
  std::uint32_t iteration_counter_ = 0;
  WarmStart warm_;
  OptimizerStats stats_;
  cudaStream_t stream_ = nullptr;
  DevBlock* d_blk_ = nullptr;
  DevBlock* h_up_ = nullptr;    // pinned
  DevBlock* h_down_ = nullptr;  // pinned
  float* d_eps_ = nullptr;      // [horizon][kControlDim][rollouts]
  float* d_cost_ = nullptr;     // [rollouts]
  float* d_w_ = nullptr;        // [rollouts]
  void* d_flat_ = nullptr;
};

template <class Model, bool kTile>
std::unique_ptr<CudaOptimizer> make(const OptimizerConfig& cfg, const Model& model,
                                    const Task& task, const void* flat, size_t flat_bytes,
                                    std::string* error) {
  auto opt = std::make_unique<CudaOptimizerT<Model, kTile>>();
  const NavigationCost cost{task.cost, task.arena, Goal{}};
  if (std::string e = opt->configure(cfg, model, cost, flat, flat_bytes); !e.empty()) {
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
  // The CPU backend steps Gaussian-kernel models through the tile path: so does this one.
  const size_t bytes = sizeof(*model.flat);
  return model.is_tile_capable() ? make<Model, true>(cfg, model, task, model.flat, bytes, error)
                                 : make<Model, false>(cfg, model, task, model.flat, bytes, error);
}

}  // namespace

bool cuda_backend_available(std::string* why) { return device_usable(why); }

std::unique_ptr<CudaOptimizer> make_cuda_optimizer(const OptimizerConfig& cfg,
                                                   const AnalyticModel& model, const Task& task,
                                                   std::string* error) {
  return make<AnalyticModel, false>(cfg, model, task, nullptr, 0, error);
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
