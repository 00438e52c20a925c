#pragma once
// The batched pair kernels' pieces (internal to kernels/pair_kernels*.cpp): loading a batch of
// particle states, the law on each full batch and the ragged tail, delivering the records.
// The instantiations for the spec's law and for the others live in two translation units
// (pair_kernels.cpp, pair_kernels_other_laws.cpp), which a parallel build compiles at once.
// Include it from those two files only: everything below has internal linkage, so any other
// includer would compile its own copies.
#include <algorithm>
#include <cstdint>
#include <stdexcept>

#include "kinematics.hpp"

namespace dem::pair_batches {

// (internal linkage, as when all of it lived in one .cpp: each translation unit keeps its own
// copies, and GCC inlines and lays them out as it did)
namespace {

using simd::Batch;
using IndexBatch = xsimd::batch<std::int64_t>;
static_assert(IndexBatch::size == Batch::size);

inline double load(const double* a, std::uint32_t i) {
  return a[i];
}
inline Batch load(const double* a, const IndexBatch& i) {
  return Batch::gather(a, i);
}

template <class T, class I>
[[gnu::always_inline]] inline SphereState<T> load_sphere(const SphereArrays& s, const I& i) {
  return {{load(s.x, i), load(s.y, i), load(s.z, i)},
          {load(s.vx, i), load(s.vy, i), load(s.vz, i)},
          {load(s.wx, i), load(s.wy, i), load(s.wz, i)},
          load(s.radius, i),
          load(s.inv_mass, i)};
}

// Eight (or four, two) 32-bit pair indices widened to the 64-bit lanes the gathers take.
inline IndexBatch load_indices(const std::uint32_t* p) {
#if XSIMD_WITH_AVX512F
  static_assert(IndexBatch::size == 8);
  return IndexBatch(_mm512_cvtepu32_epi64(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))));
#elif XSIMD_WITH_AVX2
  static_assert(IndexBatch::size == 4);
  return IndexBatch(_mm256_cvtepu32_epi64(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))));
#else
  alignas(64) std::int64_t wide[IndexBatch::size];
  for (std::size_t l = 0; l < IndexBatch::size; ++l) wide[l] = p[l];
  return IndexBatch::load_aligned(wide);
#endif
}

ParamsOf<Batch> gather_params(const ParamTable& t, const std::uint16_t* material,
                              const std::uint32_t* i, const std::uint32_t* j) {
  const PairParams* lane[Batch::size];
  for (std::size_t l = 0; l < Batch::size; ++l)
    lane[l] = &t.pairs[material[i[l]] * t.materials + material[j[l]]];
  return lane_params(lane);
}

// Pair k's record for j (rec) delivered: into j's sum if it is local, else to its slot.
inline void deliver_j(const PairArrays& p, std::uint32_t route, std::uint32_t j,
                      const double* rec) {
  if (route == kLocal)
    add_record(p.sums + kOutStride * j, rec);
  else
    std::copy(rec, rec + kOutStride, p.out + kOutStride * route);
}

// The first `lanes` lanes of a batch of pairs delivered in pair order: each pair's record for
// i into i's sum, then its record for j (f for i, -f for j; t_i, t_j their torques).
[[gnu::always_inline]] inline void deliver(const PairArrays& p, const std::uint32_t* ii,
                                           const std::uint32_t* jj, const std::uint32_t* route,
                                           std::size_t lanes, const Vec3<Batch>& f, const Batch& h,
                                           const Vec3<Batch>& ti, const Vec3<Batch>& tj,
                                           const Batch& half_dissipated) {
#if XSIMD_WITH_AVX512F
  // Lane l's record is the low (or high) 256 bits of a force chunk and of its torque chunk.
  auto records = [&](const simd::Chunks& lo, const Vec3<Batch>& torque, __m512d rec[8]) {
    const simd::Chunks hi = simd::to_chunks(torque.x, torque.y, torque.z, half_dissipated);
    constexpr int kLow = _MM_SHUFFLE(1, 0, 1, 0), kHigh = _MM_SHUFFLE(3, 2, 3, 2);
    rec[0] = _mm512_shuffle_f64x2(lo.c02, hi.c02, kLow);
    rec[2] = _mm512_shuffle_f64x2(lo.c02, hi.c02, kHigh);
    rec[1] = _mm512_shuffle_f64x2(lo.c13, hi.c13, kLow);
    rec[3] = _mm512_shuffle_f64x2(lo.c13, hi.c13, kHigh);
    rec[4] = _mm512_shuffle_f64x2(lo.c46, hi.c46, kLow);
    rec[6] = _mm512_shuffle_f64x2(lo.c46, hi.c46, kHigh);
    rec[5] = _mm512_shuffle_f64x2(lo.c57, hi.c57, kLow);
    rec[7] = _mm512_shuffle_f64x2(lo.c57, hi.c57, kHigh);
  };
  // j's force chunks [-f g/2] are i's [f g/2] with three signs flipped.
  const simd::Chunks force_i = simd::to_chunks(f.x, f.y, f.z, h);
  const __m512d flip = _mm512_setr_pd(-0.0, -0.0, -0.0, 0.0, -0.0, -0.0, -0.0, 0.0);
  const simd::Chunks force_j{_mm512_xor_pd(force_i.c02, flip), _mm512_xor_pd(force_i.c13, flip),
                             _mm512_xor_pd(force_i.c46, flip), _mm512_xor_pd(force_i.c57, flip)};
  __m512d for_i[8], for_j[8];
  records(force_i, ti, for_i);
  records(force_j, tj, for_j);
  for (std::size_t l = 0; l < lanes; ++l) {
    simd::add_record(p.sums + kOutStride * ii[l], for_i[l]);
    if (route[l] == kLocal)  // (a branch-free form, masked load from the slot, was slower)
      simd::add_record(p.sums + kOutStride * jj[l], for_j[l]);
    else if (p.stream_out)
      _mm512_stream_pd(p.out + kOutStride * route[l], for_j[l]);
    else
      _mm512_store_pd(p.out + kOutStride * route[l], for_j[l]);
  }
#else
  alignas(64) double v[11][Batch::size];
  f.x.store_aligned(v[0]), f.y.store_aligned(v[1]), f.z.store_aligned(v[2]);
  h.store_aligned(v[3]), ti.x.store_aligned(v[4]), ti.y.store_aligned(v[5]);
  ti.z.store_aligned(v[6]), tj.x.store_aligned(v[7]), tj.y.store_aligned(v[8]);
  tj.z.store_aligned(v[9]), half_dissipated.store_aligned(v[10]);
  for (std::size_t l = 0; l < lanes; ++l) {
    const double for_i[8] = {v[0][l], v[1][l], v[2][l], v[3][l],
                             v[4][l], v[5][l], v[6][l], v[10][l]};
    const double for_j[8] = {-v[0][l], -v[1][l], -v[2][l], v[3][l],
                             v[7][l],  v[8][l],  v[9][l],  v[10][l]};
    add_record(p.sums + kOutStride * ii[l], for_i);
    deliver_j(p, route[l], jj[l], for_j);
  }
#endif
}

// The torques of a pair on i and j: each sphere's arm r - g/2 times M = n x Fs, and the
// rolling resistance moment, +Mr on i and -Mr on j (zero without it).
template <bool rolling, class T>
[[gnu::always_inline]] inline void pair_torques(const PairOutput<T>& r, const T& ri, const T& rj,
                                                Vec3<T>& ti, Vec3<T>& tj) {
  ti = (ri - r.half_overlap) * r.moment, tj = (rj - r.half_overlap) * r.moment;
  if constexpr (rolling) ti = ti + r.rolling, tj = tj - r.rolling;
}

constexpr std::size_t kPrefetchBatches = 5;

// A batch's histories: the shear springs and, with rolling resistance, the rolling springs.
struct BatchHistory {
  double *sx, *sy, *sz, *rx, *ry, *rz;
};

// Runs body(i, j, history, route, lanes) on each full batch of W pairs in
// [begin, end), then on the ragged tail as one padded batch (lanes past the end repeat the
// tail's first pair; only the first `lanes` lanes are delivered and written back). Every pair
// goes through the same vector code wherever it sits in the list, so a result never depends on
// the list's length or blocking.
// prefetch(k) is told, before the batch at k, of a batch kPrefetchBatches later (within range).
template <bool rolling, class Body, class Prefetch>
void over_batches(const PairArrays& p, std::size_t begin, std::size_t end, Body&& body,
                  Prefetch&& prefetch) {
  constexpr std::size_t W = Batch::size;
  const std::size_t vec_end = begin + (end - begin) / W * W;
  for (std::size_t k = begin; k < vec_end; k += W) {
    if (k + (kPrefetchBatches + 1) * W <= vec_end) prefetch(k + kPrefetchBatches * W);
    BatchHistory h{p.shear_x + k, p.shear_y + k, p.shear_z + k, nullptr, nullptr, nullptr};
    if constexpr (rolling) h.rx = p.roll_x + k, h.ry = p.roll_y + k, h.rz = p.roll_z + k;
    body(p.i + k, p.j + k, h, p.route + k, W);
  }
  if (vec_end == end) return;
  const std::size_t n = end - vec_end;
  alignas(64) std::uint32_t ii[W], jj[W], route[W];
  alignas(64) double sx[W], sy[W], sz[W], rx[W], ry[W], rz[W];
  for (std::size_t l = 0; l < W; ++l) {
    const std::size_t k = vec_end + (l < n ? l : 0);
    ii[l] = p.i[k], jj[l] = p.j[k], route[l] = p.route[k];
    sx[l] = p.shear_x[k], sy[l] = p.shear_y[k], sz[l] = p.shear_z[k];
    if constexpr (rolling) rx[l] = p.roll_x[k], ry[l] = p.roll_y[k], rz[l] = p.roll_z[k];
  }
  body(ii, jj, BatchHistory{sx, sy, sz, rx, ry, rz}, route, n);
  for (std::size_t l = 0; l < n; ++l) {
    const std::size_t k = vec_end + l;
    p.shear_x[k] = sx[l], p.shear_y[k] = sy[l], p.shear_z[k] = sz[l];
    if constexpr (rolling) p.roll_x[k] = rx[l], p.roll_y[k] = ry[l], p.roll_z[k] = rz[l];
  }
}

// Which law policies an instantiation of the batched kernels is compiled for: the spec's (the
// paper's and the peers' models), or the others (LAMMPS's and the mixes VALIDATION.md measures),
// each set in its own translation unit so that the two compile side by side.
enum class LawSet : std::uint8_t { spec, others };
constexpr bool compiled_for(LawSet set, const LawPolicy& law) {
  return (set == LawSet::spec) == (law == kSpecLaw);
}
// The set whose instantiations run a table: with_law's choice (a table with rolling resistance
// runs the spec's law, whatever t.law says; the simulation refuses that pairing anyway).
inline LawSet law_set(const ParamTable& t) {
  return t.rolling || t.law == kSpecLaw ? LawSet::spec : LawSet::others;
}

// The law on one batch, whatever the loader of the particle states. A uniform table is
// broadcast once and read in place (a copy per batch had GCC call memcpy and spill the batch
// around the call).
template <LawSet laws, class Loader, class Prefetch>
void evaluate_batches(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                      std::size_t begin, std::size_t end, Loader&& load, Prefetch&& prefetch) {
  // every pair's parameters, where one entry serves them all (null: each pair's looked up)
  const PairParams* const one = t.uniform ? &t.pairs[0] : t.sand_pair;
  const ParamsOf<Batch> uniform = broadcast_params(one != nullptr ? *one : t.pairs[0]);
  const Batch bdt(dt);
  auto run = [&]<LawTerms terms, LawPolicy law>(auto&& params) {
    over_batches<terms.rolling>(
        p, begin, end,
        // (always inlined: with one instantiation per law, GCC's growth limits had it called)
        [&](const std::uint32_t* ii, const std::uint32_t* jj, const BatchHistory& h,
            const std::uint32_t* route, std::size_t lanes) __attribute__((always_inline)) {
          const SphereState<Batch> a = load(ii), b = load(jj);
          const ParamsOf<Batch>& q = params(ii, jj);
          Vec3<Batch> shear{Batch::load_unaligned(h.sx), Batch::load_unaligned(h.sy),
                            Batch::load_unaligned(h.sz)};
          Vec3<Batch> roll;
          if constexpr (terms.rolling)
            roll = {Batch::load_unaligned(h.rx), Batch::load_unaligned(h.ry),
                    Batch::load_unaligned(h.rz)};
          const PairOutput<Batch> out = sphere_sphere_contact<Batch, terms, law>(
              a, b, q, shear, bdt, BallBallRule::ball, &roll);
          shear.x.store_unaligned(h.sx), shear.y.store_unaligned(h.sy);
          shear.z.store_unaligned(h.sz);
          if constexpr (terms.rolling)
            roll.x.store_unaligned(h.rx), roll.y.store_unaligned(h.ry),
                roll.z.store_unaligned(h.rz);
          Vec3<Batch> ti, tj;
          pair_torques<terms.rolling>(out, a.radius, b.radius, ti, tj);
          deliver(p, ii, jj, route, lanes, out.force, out.half_overlap, ti, tj,
                  terms.energy_ledger ? Batch(0.5) * out.dissipated : Batch(0.0));
        },
        prefetch);
  };
  const auto broadcast = [&](const std::uint32_t*, const std::uint32_t*) -> const ParamsOf<Batch>& {
    return uniform;
  };
  const auto gathered = [&](const std::uint32_t* ii, const std::uint32_t* jj) {
    return gather_params(t, s.material, ii, jj);
  };
  // The spec's and LAMMPS's laws broadcast the one entry that serves every pair (a uniform
  // table, or grains of one material); the other policies and rolling resistance gather the
  // lanes' parameters from any table (the same numbers: one instantiation instead of two).
  with_law(t, [&]<LawTerms terms, LawPolicy law>() {
    if constexpr (!compiled_for(laws, law))  // (the caller chose the set by law_set(t))
      throw std::logic_error("pair kernels: a law policy outside the set this was compiled for");
    else if constexpr (!terms.deformability)  // (only ever for a uniform table)
      run.template operator()<terms, law>(broadcast);
    else if constexpr ((law != kSpecLaw && law != kLammpsLaw) || terms.rolling)
      run.template operator()<terms, law>(gathered);
    else if (one != nullptr)
      run.template operator()<terms, law>(broadcast);
    else
      run.template operator()<terms, law>(gathered);
  });
}

// The particles' states gathered from the arrays, lane by lane (any SIMD width).
struct GatheredStates {
  const SphereArrays& s;
  [[gnu::always_inline]] SphereState<Batch> operator()(const std::uint32_t* idx) const {
    return load_sphere<Batch>(s, load_indices(idx));
  }
};
struct NoPrefetch {
  void operator()(std::size_t) const {}
};

}  // namespace

// pair_forces_simd under any law policy but the spec's (pair_kernels_other_laws.cpp).
void simd_other_laws(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                     std::size_t begin, std::size_t end);

}  // namespace dem::pair_batches
