// Compile-only check: instantiates the shared dynamics and cost in a kernel so nvcc sees them.
#include "control/cost.h"
#include "models/analytic_model.h"

namespace pi2rh {

__global__ void rollout_compile_check(AnalyticModel model, CostParams cost, Arena arena,
                                      const float* u, float* out) {
  float x[kStateDim] = {};
  float uk[kControlDim] = {u[0], u[1], u[2], u[3]};
  clamp_control(model.params(), uk);
  const float goal[3] = {0.f, 0.f, 1.f};
  int crashed = 0;
  float c = 0.f;
  for (int t = 0; t < 50; ++t) {
    model.step(x, uk, 0.02f, nullptr);
    c += state_cost(cost, arena, x, goal, &crashed);
  }
  out[threadIdx.x] = c;
}

}  // namespace pi2rh
