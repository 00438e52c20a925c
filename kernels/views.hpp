#pragma once
// What the kernels read and write, as plain pointers: the signature shows the data touched.
#include <cstddef>
#include <cstdint>
#include <optional>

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

struct PairArrays {   // one entry per candidate pair (i < j), aligned for SIMD loads
  std::size_t count;  // the pairs in the list (the arrays may be longer: SandPairs' rooms)
  const std::uint32_t *i, *j;
  double *shear_x, *shear_y, *shear_z;  // shear spring on i (history), N
  // What a pair does to each of its particles is one 8-double record [force on it (N) x y z,
  // g/2 (m) | torque on it (N m) x y z, half the energy the contact dissipated (J; 0 without the
  // energy ledger)]. The kernel adds i's record into sums (one record
  // per particle: forces and torques summed, g/2 the largest), and j's there too where
  // route[k] is kLocal (j in i's particle block, which one task owns); otherwise it writes j's
  // record to out + kOutStride * route[k], for the gather to add once the blocks up to j's are
  // done.
  double* sums;
  double* out;
  const std::uint32_t* route;
  // The rolling springs on i (N m), where the table resists rolling (ParamTable::rolling); else
  // null.
  double *roll_x = nullptr, *roll_y = nullptr, *roll_z = nullptr;
  // j's records written to out by streaming stores (full lines, no read for ownership; the
  // kernel ends with a store fence): SimulationConfig::slot_stores.
  bool stream_out = false;
};
inline constexpr std::uint32_t kLocal = 0xFFFFFFFFu;

// Record rec added into a particle's sum (both kOutStride doubles [f g/2 | t 0]): sum += rec,
// but the largest g/2.
inline void add_record(double* sum, const double* rec) {
  for (std::size_t c = 0; c < kOutStride; ++c)
    sum[c] = c == 3 ? (sum[c] < rec[c] ? rec[c] : sum[c]) : sum[c] + rec[c];
}

struct ParamTable {
  int materials;
  const PairParams* pairs;     // materials x materials
  bool uniform;                // every entry equal: broadcast instead of gather
  LawPolicy law{};             // how the law treats its edge cases (contact_law.hpp), every pair
  bool energy_ledger = false;  // also each contact's dissipated energy (record slot 7, J)
  bool rolling = false;        // some pair resists rolling (table_rolls): the kernels carry the
                               // rolling springs (PairArrays::roll_*, the entries' roll_*)
  // Every sand-sand pair's parameters where all the grains have one material (the pair kernel
  // broadcasts them, as for a uniform table); null: looked up per pair.
  const PairParams* sand_pair = nullptr;
};

// scalar: reference loop; simd: xsimd batches gathering from the SoA arrays; packed: xsimd
// batches loading the packed layout with an in-register transpose (AVX-512; elsewhere = simd).
enum class KernelKind { scalar, simd, packed };

const char* to_string(KernelKind k);
std::optional<KernelKind> kernel_from_string(const char* name);  // nullopt: an unknown name

}  // namespace dem
