// The batched pair kernels under the law policies other than the spec's (LAMMPS's and the
// mixes docs/VALIDATION.md measures): half the instantiations, compiled beside pair_kernels.cpp.
#include "pair_batches.hpp"

namespace dem::pair_batches {

void simd_other_laws(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                     std::size_t begin, std::size_t end) {
  evaluate_batches<LawSet::others>(s, p, t, dt, begin, end, GatheredStates{s}, NoPrefetch{});
}

}  // namespace dem::pair_batches
