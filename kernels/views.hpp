#pragma once
// What the kernels read and write, as plain pointers: the signature shows the data touched.
#include <cstddef>
#include <cstdint>

#include "contact_params.hpp"

namespace dem {

struct SphereArrays {  // read-only slices of the particle store
  const double *x, *y, *z, *vx, *vy, *vz, *wx, *wy, *wz, *radius, *inv_mass;
  const std::uint16_t* material;
  // Optional: the same kinematics packed per particle, 12 doubles [x y z r | vx vy vz 1/m |
  // wx wy wz 0], 64-byte aligned (the `packed` kernel reads it; nullptr where absent).
  const double* packed = nullptr;
};
inline constexpr std::size_t kPackedStride = 12;
inline constexpr std::size_t kOutStride = 8;

struct PairArrays {  // one entry per candidate pair (i < j), aligned for SIMD loads
  std::size_t count;
  const std::uint32_t *i, *j;
  double *shear_x, *shear_y, *shear_z;  // shear spring on i (history), N
  // One 64-byte record per pair: force on i (N) x y z, g/2 (m), moment n x Fs (N) x y z, 0.
  // One cache line per pair for the gather, which reads each pair twice (once per particle).
  double* out;
};

struct ParamTable {
  int materials;
  const PairParams* pairs;  // materials x materials
  bool uniform;             // every entry equal: broadcast instead of gather
};

// scalar: reference loop; simd: xsimd batches gathering from the SoA arrays; packed: xsimd
// batches loading the packed layout with an in-register transpose (AVX-512; elsewhere = simd).
enum class KernelKind { scalar, simd, packed };

const char* to_string(KernelKind k);
KernelKind kernel_from_string(const char* name);  // throws dem::Error on an unknown name

}  // namespace dem
