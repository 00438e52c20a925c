#include "pair_kernels.hpp"

#include <algorithm>
#include <cstring>
#include <string>

#include "engine/errors.hpp"
#include "kinematics.hpp"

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

KernelKind kernel_from_string(const char* name) {
  if (std::strcmp(name, "simd") == 0) return KernelKind::simd;
  if (std::strcmp(name, "scalar") == 0) return KernelKind::scalar;
  if (std::strcmp(name, "packed") == 0) return KernelKind::packed;
  throw Error(std::string("unknown kernel '") + name + "' (expected 'scalar', 'simd' or 'packed')");
}

std::size_t simd_width() {
  return simd::kWidth;
}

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
inline SphereState<T> load_sphere(const SphereArrays& s, const I& i) {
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
  alignas(64) double v[9][Batch::size];
  for (std::size_t l = 0; l < Batch::size; ++l) {
    const PairParams& q = t.pairs[material[i[l]] * t.materials + material[j[l]]];
    v[0][l] = q.stiffness.kn0, v[1][l] = q.stiffness.ks0, v[2][l] = q.stiffness.estar;
    v[3][l] = q.stiffness.inv_kappa, v[4][l] = q.friction, v[5][l] = q.normal_beta,
    v[6][l] = q.shear_beta, v[7][l] = q.normal_gamma, v[8][l] = q.shear_gamma;
  }
  auto b = [&](int k) { return Batch::load_aligned(v[k]); };
  return {{b(0), b(1), b(2), b(3)}, b(4), b(5), b(6), b(7), b(8)};
}

ParamsOf<Batch> broadcast_params(const PairParams& q) {
  return {{Batch(q.stiffness.kn0), Batch(q.stiffness.ks0), Batch(q.stiffness.estar),
           Batch(q.stiffness.inv_kappa)},
          Batch(q.friction),
          Batch(q.normal_beta),
          Batch(q.shear_beta),
          Batch(q.normal_gamma),
          Batch(q.shear_gamma)};
}

// The eight lanes of a batch of pair outputs written as eight 8-double records.
inline void store_outputs(double* o, const PairOutput<Batch>& r) {
#if XSIMD_WITH_AVX512F
  // 4 batches -> 8 chunks of 4 (the inverse of load_transposed), twice.
  auto chunks = [&](const Batch& a, const Batch& b, const Batch& c, const Batch& d,
                    std::size_t offset) {
    const __m512d u0 = _mm512_unpacklo_pd(a, b), u1 = _mm512_unpackhi_pd(a, b);  // a0 b0 | a2 b2 ..
    const __m512d u2 = _mm512_unpacklo_pd(c, d), u3 = _mm512_unpackhi_pd(c, d);
    const __m512i even = _mm512_setr_epi64(0, 1, 8, 9, 2, 3, 10, 11),
                  odd = _mm512_setr_epi64(4, 5, 12, 13, 6, 7, 14, 15);
    const __m512d l02 = _mm512_permutex2var_pd(u0, even, u2),
                  l46 = _mm512_permutex2var_pd(u0, odd, u2);
    const __m512d l13 = _mm512_permutex2var_pd(u1, even, u3),
                  l57 = _mm512_permutex2var_pd(u1, odd, u3);
    _mm256_store_pd(o + 0 * kOutStride + offset, _mm512_castpd512_pd256(l02));
    _mm256_store_pd(o + 2 * kOutStride + offset, _mm512_extractf64x4_pd(l02, 1));
    _mm256_store_pd(o + 4 * kOutStride + offset, _mm512_castpd512_pd256(l46));
    _mm256_store_pd(o + 6 * kOutStride + offset, _mm512_extractf64x4_pd(l46, 1));
    _mm256_store_pd(o + 1 * kOutStride + offset, _mm512_castpd512_pd256(l13));
    _mm256_store_pd(o + 3 * kOutStride + offset, _mm512_extractf64x4_pd(l13, 1));
    _mm256_store_pd(o + 5 * kOutStride + offset, _mm512_castpd512_pd256(l57));
    _mm256_store_pd(o + 7 * kOutStride + offset, _mm512_extractf64x4_pd(l57, 1));
  };
  chunks(r.force.x, r.force.y, r.force.z, r.half_overlap, 0);
  chunks(r.moment.x, r.moment.y, r.moment.z, Batch(0.0), 4);
#else
  alignas(64) double v[7][Batch::size];
  r.force.x.store_aligned(v[0]), r.force.y.store_aligned(v[1]), r.force.z.store_aligned(v[2]);
  r.half_overlap.store_aligned(v[3]), r.moment.x.store_aligned(v[4]),
      r.moment.y.store_aligned(v[5]);
  r.moment.z.store_aligned(v[6]);
  for (std::size_t l = 0; l < Batch::size; ++l) {
    double* rec = o + kOutStride * l;
    for (int c = 0; c < 7; ++c) rec[c] = v[c][l];
    rec[7] = 0.0;
  }
#endif
}

#if XSIMD_WITH_AVX512F
// Eight particles' 4-double chunks (packed + 12*idx + offset) transposed into 4 batches.
inline void load_transposed(const double* packed, const std::uint32_t* idx, std::size_t offset,
                            Batch out[4]) {
  auto ld = [&](int l) { return _mm256_load_pd(packed + kPackedStride * idx[l] + offset); };
  const __m512d t0 =
      _mm512_insertf64x4(_mm512_castpd256_pd512(ld(0)), ld(4), 1);  // a0 b0 c0 d0 | a4 ..
  const __m512d t1 = _mm512_insertf64x4(_mm512_castpd256_pd512(ld(1)), ld(5), 1);
  const __m512d t2 = _mm512_insertf64x4(_mm512_castpd256_pd512(ld(2)), ld(6), 1);
  const __m512d t3 = _mm512_insertf64x4(_mm512_castpd256_pd512(ld(3)), ld(7), 1);
  const __m512d u0 = _mm512_unpacklo_pd(t0, t1);  // a0 a1 c0 c1 | a4 a5 c4 c5
  const __m512d u1 = _mm512_unpackhi_pd(t0, t1);  // b0 b1 d0 d1 | b4 b5 d4 d5
  const __m512d u2 = _mm512_unpacklo_pd(t2, t3);  // a2 a3 c2 c3 | a6 a7 c6 c7
  const __m512d u3 = _mm512_unpackhi_pd(t2, t3);
  const __m512i lo = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13),
                hi = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  out[0] = Batch(_mm512_permutex2var_pd(u0, lo, u2));
  out[1] = Batch(_mm512_permutex2var_pd(u1, lo, u3));
  out[2] = Batch(_mm512_permutex2var_pd(u0, hi, u2));
  out[3] = Batch(_mm512_permutex2var_pd(u1, hi, u3));
}

inline SphereState<Batch> load_packed_sphere(const double* packed, const std::uint32_t* idx) {
  Batch a[4], b[4], c[4];
  load_transposed(packed, idx, 0, a);  // x y z r
  load_transposed(packed, idx, 4, b);  // vx vy vz 1/m
  load_transposed(packed, idx, 8, c);  // wx wy wz 0
  return {{a[0], a[1], a[2]}, {b[0], b[1], b[2]}, {c[0], c[1], c[2]}, a[3], b[3]};
}
#endif

}  // namespace

void pair_forces_scalar(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                        std::size_t begin, std::size_t end) {
  for (std::size_t k = begin; k < end; ++k) {
    const std::uint32_t i = p.i[k], j = p.j[k];
    const SphereState<double> a = load_sphere<double>(s, i), b = load_sphere<double>(s, j);
    const ParamsOf<double> q = params_of(t.pairs[s.material[i] * t.materials + s.material[j]]);
    Vec3d shear{p.shear_x[k], p.shear_y[k], p.shear_z[k]};
    const PairOutput<double> out = sphere_sphere_contact(a, b, q, shear, dt);
    p.shear_x[k] = shear.x, p.shear_y[k] = shear.y, p.shear_z[k] = shear.z;
    double* o = p.out + kOutStride * k;
    o[0] = out.force.x, o[1] = out.force.y, o[2] = out.force.z, o[3] = out.half_overlap;
    o[4] = out.moment.x, o[5] = out.moment.y, o[6] = out.moment.z, o[7] = 0.0;
  }
}

namespace {

constexpr std::size_t kPrefetchBatches = 2;

// Runs body(i, j, shear_x, shear_y, shear_z, out) on each full batch of W pairs in [begin, end),
// then on the ragged tail as one padded batch (lanes past the end repeat a valid pair and are
// not written back). Every pair goes through the same vector code wherever it sits in the list,
// so a result never depends on the list's length or blocking.
// prefetch(k) is told, before the batch at k, of a batch kPrefetchBatches later (within range).
template <class Body, class Prefetch>
void over_batches(const PairArrays& p, std::size_t begin, std::size_t end, Body&& body,
                  Prefetch&& prefetch) {
  constexpr std::size_t W = Batch::size;
  const std::size_t vec_end = begin + (end - begin) / W * W;
  for (std::size_t k = begin; k < vec_end; k += W) {
    if (k + (kPrefetchBatches + 1) * W <= vec_end) prefetch(k + kPrefetchBatches * W);
    body(p.i + k, p.j + k, p.shear_x + k, p.shear_y + k, p.shear_z + k, p.out + kOutStride * k);
  }
  if (vec_end == end) return;
  const std::size_t n = end - vec_end;
  alignas(64) std::uint32_t ii[W], jj[W];
  alignas(64) double sx[W], sy[W], sz[W], out[W * kOutStride];
  for (std::size_t l = 0; l < W; ++l) {
    const std::size_t k = vec_end + (l < n ? l : 0);
    ii[l] = p.i[k], jj[l] = p.j[k];
    sx[l] = p.shear_x[k], sy[l] = p.shear_y[k], sz[l] = p.shear_z[k];
  }
  body(ii, jj, sx, sy, sz, out);
  for (std::size_t l = 0; l < n; ++l) {
    const std::size_t k = vec_end + l;
    p.shear_x[k] = sx[l], p.shear_y[k] = sy[l], p.shear_z[k] = sz[l];
    std::copy(out + kOutStride * l, out + kOutStride * (l + 1), p.out + kOutStride * k);
  }
}

// The law on one batch, whatever the loader of the particle states.
template <class Loader, class Prefetch>
void evaluate_batches(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                      std::size_t begin, std::size_t end, Loader&& load, Prefetch&& prefetch) {
  const ParamsOf<Batch> uniform = broadcast_params(t.pairs[0]);
  const Batch bdt(dt);
  over_batches(p, begin, end,
               [&](const std::uint32_t* ii, const std::uint32_t* jj, double* sx, double* sy,
                   double* sz, double* o) {
                 const SphereState<Batch> a = load(ii), b = load(jj);
                 const ParamsOf<Batch> q =
                     t.uniform ? uniform : gather_params(t, s.material, ii, jj);
                 Vec3<Batch> shear{Batch::load_aligned(sx), Batch::load_aligned(sy),
                                   Batch::load_aligned(sz)};
                 const PairOutput<Batch> out = sphere_sphere_contact(a, b, q, shear, bdt);
                 shear.x.store_aligned(sx), shear.y.store_aligned(sy), shear.z.store_aligned(sz);
                 store_outputs(o, out);
               },
               prefetch);
}

}  // namespace

void pair_forces_simd(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                      std::size_t begin, std::size_t end) {
  evaluate_batches(
      s, p, t, dt, begin, end,
      [&](const std::uint32_t* idx) { return load_sphere<Batch>(s, load_indices(idx)); },
      [](std::size_t) {});
}

void pair_forces_packed(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                        std::size_t begin, std::size_t end) {
#if XSIMD_WITH_AVX512F
  // The partners' packed rows (96 bytes, two cache lines) are scattered: fetched two batches
  // ahead; the first particles' rows run in order and the hardware streams them.
  evaluate_batches(
      s, p, t, dt, begin, end,
      [&](const std::uint32_t* idx) { return load_packed_sphere(s.packed, idx); },
      [&](std::size_t k) {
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
