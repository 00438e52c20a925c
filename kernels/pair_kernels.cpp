#include "pair_kernels.hpp"

#include <cstring>
#include <string>

#include "engine/errors.hpp"
#include "kinematics.hpp"

namespace dem {

const char* to_string(KernelKind k) {
  return k == KernelKind::simd ? "simd" : "scalar";
}

KernelKind kernel_from_string(const char* name) {
  if (std::strcmp(name, "simd") == 0) return KernelKind::simd;
  if (std::strcmp(name, "scalar") == 0) return KernelKind::scalar;
  throw Error(std::string("unknown kernel '") + name + "' (expected 'scalar' or 'simd')");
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
    p.force_x[k] = out.force.x, p.force_y[k] = out.force.y, p.force_z[k] = out.force.z;
    p.moment_x[k] = out.moment.x, p.moment_y[k] = out.moment.y, p.moment_z[k] = out.moment.z;
    p.half_overlap[k] = out.half_overlap;
  }
}

void pair_forces_simd(const SphereArrays& s, const PairArrays& p, const ParamTable& t, double dt,
                      std::size_t begin, std::size_t end) {
  constexpr std::size_t W = Batch::size;
  const std::size_t vec_end = begin + (end - begin) / W * W;
  const ParamsOf<Batch> uniform = broadcast_params(t.pairs[0]);
  const Batch bdt(dt);
  for (std::size_t k = begin; k < vec_end; k += W) {
    const IndexBatch ii = load_indices(p.i + k), jj = load_indices(p.j + k);
    const SphereState<Batch> a = load_sphere<Batch>(s, ii), b = load_sphere<Batch>(s, jj);
    const ParamsOf<Batch> q = t.uniform ? uniform : gather_params(t, s.material, p.i + k, p.j + k);
    Vec3<Batch> shear{Batch::load_aligned(p.shear_x + k), Batch::load_aligned(p.shear_y + k),
                      Batch::load_aligned(p.shear_z + k)};
    const PairOutput<Batch> out = sphere_sphere_contact(a, b, q, shear, bdt);
    shear.x.store_aligned(p.shear_x + k), shear.y.store_aligned(p.shear_y + k),
        shear.z.store_aligned(p.shear_z + k);
    out.force.x.store_aligned(p.force_x + k), out.force.y.store_aligned(p.force_y + k);
    out.force.z.store_aligned(p.force_z + k);
    out.moment.x.store_aligned(p.moment_x + k), out.moment.y.store_aligned(p.moment_y + k);
    out.moment.z.store_aligned(p.moment_z + k);
    out.half_overlap.store_aligned(p.half_overlap + k);
  }
  pair_forces_scalar(s, p, t, dt, vec_end, end);
}

}  // namespace dem
