// Host/device portability for code shared by the CPU and CUDA backends.
// PI2RH_HD marks inline functions that nvcc compiles for both sides; under a host compiler it is
// empty. Code under PI2RH_HD uses plain float arrays, no Eigen, no virtual calls, no exceptions.
#pragma once

#if defined(__CUDACC__)
#define PI2RH_HD __host__ __device__ __forceinline__
#define PI2RH_DEVICE_CODE 1
#else
#define PI2RH_HD inline
#define PI2RH_DEVICE_CODE 0
#endif

// Fully unroll a short fixed-trip loop in per-rollout code (lets the rollout loop around it
// vectorize on the CPU; the usual unrolling on the GPU).
#if defined(__CUDA_ARCH__)
#define PI2RH_UNROLL _Pragma("unroll")
#elif defined(__CUDACC__)
#define PI2RH_UNROLL  // nvcc's host pass: neither cudafe nor g++ take the other's pragma
#elif defined(__GNUC__) && !defined(__clang__)
#define PI2RH_UNROLL _Pragma("GCC unroll 16")
#elif defined(__clang__)
#define PI2RH_UNROLL _Pragma("clang loop unroll(full)")
#else
#define PI2RH_UNROLL
#endif

namespace pi2rh {

template <typename T>
PI2RH_HD T clampv(T v, T lo, T hi) {
  return v < lo ? lo : (v > hi ? hi : v);
}

template <typename T>
PI2RH_HD T sq(T v) {
  return v * v;
}

}  // namespace pi2rh
