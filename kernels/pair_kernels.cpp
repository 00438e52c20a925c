#include "pair_kernels.hpp"

#include <cstring>
#include <string>

#include "kinematics.hpp"
#include "pair_batches.hpp"

namespace dem {

const char* to_string(KernelKind k) {
  switch (k) {
    case KernelKind::scalar:
      return "scalar";
    case KernelKind::simd:
      return "simd";
    case KernelKind::packed:
      return "packed";
  }
  return "?";
}

std::optional<KernelKind> kernel_from_string(const char* name) {
  for (const KernelKind k : {KernelKind::scalar, KernelKind::simd, KernelKind::packed})
    if (std::strcmp(name, to_string(k)) == 0) return k;
  return std::nullopt;
}

std::size_t simd_width() {
  return simd::kWidth;
}

void fence_streamed_records() {
#if XSIMD_WITH_AVX512F
  _mm_sfence();
#endif
}

void pair_forces_scalar(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                        std::size_t begin, std::size_t end) {
  using namespace pair_batches;
  with_law(t, [&]<LawTerms terms, LawPolicy law>() {
    for (std::size_t k = begin; k < end; ++k) {
      const std::uint32_t i = p.i[k], j = p.j[k];
      const SphereState<double> a = load_sphere<double>(s, i), b = load_sphere<double>(s, j);
      const ParamsOf<double> q = params_of(t.pairs[s.material[i] * t.materials + s.material[j]]);
      Vec3d shear{p.shear_x[k], p.shear_y[k], p.shear_z[k]}, roll{};
      if constexpr (terms.rolling) roll = {p.roll_x[k], p.roll_y[k], p.roll_z[k]};
      const PairOutput<double> out =
          sphere_sphere_contact<double, terms, law>(a, b, q, shear, dt, BallBallRule::ball, &roll);
      p.shear_x[k] = shear.x, p.shear_y[k] = shear.y, p.shear_z[k] = shear.z;
      if constexpr (terms.rolling) p.roll_x[k] = roll.x, p.roll_y[k] = roll.y, p.roll_z[k] = roll.z;
      Vec3d ti, tj;
      pair_torques<terms.rolling>(out, a.radius, b.radius, ti, tj);
      const Vec3d f = out.force;
      const double h = out.half_overlap;
      const double d = 0.5 * out.dissipated;  // (0 without the ledger)
      const double for_i[8] = {f.x, f.y, f.z, h, ti.x, ti.y, ti.z, d};
      const double for_j[8] = {-f.x, -f.y, -f.z, h, tj.x, tj.y, tj.z, d};
      add_record(p.sums + kOutStride * i, for_i);
      deliver_j(p, p.route[k], j, for_j);
    }
  });
}

void pair_forces_simd(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                      std::size_t begin, std::size_t end) {
  using namespace pair_batches;
  if (law_set(t) == LawSet::others) return simd_other_laws(s, p, t, dt, begin, end);
  evaluate_batches<LawSet::spec>(s, p, t, dt, begin, end, GatheredStates{s}, NoPrefetch{});
}

void pair_forces_packed(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                        std::size_t begin, std::size_t end) {
#if XSIMD_WITH_AVX512F
  using namespace pair_batches;
  if (law_set(t) == LawSet::others)  // (the simd kernels: the same numbers)
    return pair_forces_simd(s, p, t, dt, begin, end);
  // The partners' packed rows (96 bytes, two cache lines) are scattered: fetched five batches
  // ahead; the first particles' rows run in order and the hardware streams them.
  evaluate_batches<LawSet::spec>(
      s, p, t, dt, begin, end,
      [&](const std::uint32_t* idx)
          __attribute__((always_inline)) { return load_packed_sphere(s.packed, idx); },
      [&](std::size_t k) __attribute__((always_inline)) {
        for (std::size_t l = 0; l < Batch::size; ++l) {
          const double* row = s.packed + kPackedStride * p.j[k + l];
          __builtin_prefetch(row);
          __builtin_prefetch(row + 8);
        }
      });
#else
  pair_forces_simd(s, p, t, dt, begin, end);
#endif
}

}  // namespace dem
