#pragma once
// Sand-sand contact forces over a range of the flat pair list. Both variants evaluate the same
// templated law (sphere_sphere_contact); they differ only in how they load and store.
#include "views.hpp"

namespace dem {

void pair_forces_scalar(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                        std::size_t begin, std::size_t end);
// Any range: whole batches from begin, a ragged tail as one padded batch. A range run in
// parallel with others must hold whole particle blocks (route: views.hpp).
void pair_forces_simd(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                      std::size_t begin, std::size_t end);

// Same, loading particle data from s.packed by transposing 4-double chunks (no gathers); under
// the spec's law only (another law policy runs pair_forces_simd: the same numbers, fewer
// instantiations to compile).
void pair_forces_packed(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                        std::size_t begin, std::size_t end);

void fence_streamed_records();  // a store fence (sfence) where the kernels stream

inline void pair_forces(KernelKind k, const SphereArrays& s, const PairArrays& p,
                        const ParamTable& t, double dt, std::size_t begin, std::size_t end) {
  if (k == KernelKind::packed && s.packed != nullptr)
    pair_forces_packed(s, p, t, dt, begin, end);
  else if (k == KernelKind::scalar)
    pair_forces_scalar(s, p, t, dt, begin, end);
  else
    pair_forces_simd(s, p, t, dt, begin, end);
  // streaming stores are weakly ordered: fenced before whoever reads the slots is told the
  // block is done (every kernel and law path that delivers through pair_batches::deliver)
  if (p.stream_out) fence_streamed_records();
}

std::size_t simd_width();

}  // namespace dem
