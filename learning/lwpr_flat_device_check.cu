// Compile-only check: the flat LWPR predictor as device code (fused path, as rollouts use it, and
// the blocked path), so device-side breakage shows up on every build where nvcc is present.
#include "learning/lwpr_flat.h"

namespace pi2rh {

__global__ void flat_predict_kernel(const LwprFlatQuad* model, const float* x, float* mean,
                                    float* var, int n) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  lwpr_flat_predict(*model, x + 4 * i, mean + 3 * i, var + 3 * i);
}

__global__ void flat_variants_kernel(LwprFlat<2, 1, 64> model, const float* x, float* out) {
  float xn[2];
  lwpr_flat_normalize(model, x + 2 * threadIdx.x, xn);
  float m, v;
  const float sw = lwpr_flat_predict_fused(model, 0, xn, &m, &v);
  float mb;
  lwpr_flat_predict_blocked(model, 0, xn, &mb, static_cast<float*>(nullptr));
  out[threadIdx.x] = m + v + sw + mb + fast_exp(-1.0f);
}

}  // namespace pi2rh
