#pragma once
// What the kernels read and write, as plain pointers: the signature shows the data touched.
#include <cstddef>
#include <cstdint>

#include "contact_params.hpp"

namespace dem {

struct SphereArrays {  // read-only slices of the particle store
  const double *x, *y, *z, *vx, *vy, *vz, *wx, *wy, *wz, *radius, *inv_mass;
  const std::uint16_t* material;
};

struct PairArrays {  // one entry per candidate pair (i < j), aligned for SIMD loads
  std::size_t count;
  const std::uint32_t *i, *j;
  double *shear_x, *shear_y, *shear_z;     // shear spring on i (history), N
  double *force_x, *force_y, *force_z;     // force on i, N
  double *moment_x, *moment_y, *moment_z;  // n x Fs, N
  double* half_overlap;                    // g/2, m
};

struct ParamTable {
  int materials;
  const PairParams* pairs;  // materials x materials
  bool uniform;             // every entry equal: broadcast instead of gather
};

enum class KernelKind { scalar, simd };

const char* to_string(KernelKind k);
KernelKind kernel_from_string(const char* name);  // throws dem::Error on an unknown name

}  // namespace dem
