#include "wall_kernels.hpp"

#include <algorithm>
#include <array>

#include "kinematics.hpp"

namespace dem {

// (GCC 12's false 'uninitialized' warnings from its AVX-512 headers: kernels/CMakeLists.txt)

namespace {

using simd::Batch;
constexpr std::size_t W = Batch::size;

// Lanes [0, W) of a batch of entries: the particle states, from the packed rows where there
// are some (one or two cache lines per particle, hot from the pair kernel) or the arrays.
SphereState<Batch> load_spheres(const SphereArrays& s, const std::uint32_t* p) {
#if XSIMD_WITH_AVX512F
  if (s.packed != nullptr) return load_packed_sphere(s.packed, p);
#endif
  alignas(64) double v[11][W];
  for (std::size_t l = 0; l < W; ++l) {
    const std::uint32_t q = p[l];
    if (s.packed != nullptr) {  // [x y z r | vx vy vz 1/m | wx wy wz 0]
      const double* k = s.packed + kPackedStride * q;
      const double f[11] = {k[0], k[1], k[2], k[4], k[5], k[6], k[8], k[9], k[10], k[3], k[7]};
      for (int c = 0; c < 11; ++c) v[c][l] = f[c];
      continue;
    }
    const double f[11] = {s.x[q],  s.y[q],  s.z[q],  s.vx[q],     s.vy[q],      s.vz[q],
                          s.wx[q], s.wy[q], s.wz[q], s.radius[q], s.inv_mass[q]};
    for (int c = 0; c < 11; ++c) v[c][l] = f[c];
  }
  auto b = [&](int c) { return Batch::load_aligned(v[c]); };
  return {{b(0), b(1), b(2)}, {b(3), b(4), b(5)}, {b(6), b(7), b(8)}, b(9), b(10)};
}

// A plane's point, normal and velocity, in the order of the tables below.
std::array<double, 9> plane_fields(const Plane& q) {
  return {q.point.x,  q.point.y,    q.point.z,    q.normal.x,  q.normal.y,
          q.normal.z, q.velocity.x, q.velocity.y, q.velocity.z};
}

// The planes' fields as nine per-plane tables (plane w in lane w), each lane's entry picked
// from them by its wall index: one permute per field when the planes fit in a batch, else a
// lookup per lane.
struct PlaneTables {
  alignas(64) double field[9][W];
  PlaneList planes;

  explicit PlaneTables(const PlaneList& ps) : field{}, planes(ps) {
    for (std::size_t w = 0; w < ps.size && w < W; ++w) {
      const auto f = plane_fields(ps[w]);
      for (int c = 0; c < 9; ++c) field[c][w] = f[c];
    }
  }
  void pick(const std::uint16_t* wall, std::size_t e0, std::size_t n, Batch out[9]) const {
#if XSIMD_WITH_AVX512F
    if (planes.size <= W) {
      alignas(64) std::int64_t idx[W];
      for (std::size_t l = 0; l < W; ++l) idx[l] = wall[e0 + (l < n ? l : 0)];
      const __m512i i = _mm512_load_si512(idx);
      for (int c = 0; c < 9; ++c)
        out[c] = Batch(_mm512_permutexvar_pd(i, _mm512_load_pd(field[c])));
      return;
    }
#endif
    alignas(64) double v[9][W];
    for (std::size_t l = 0; l < W; ++l) {
      const auto f = plane_fields(planes[wall[e0 + (l < n ? l : 0)]]);
      for (int c = 0; c < 9; ++c) v[c][l] = f[c];
    }
    for (int c = 0; c < 9; ++c) out[c] = Batch::load_aligned(v[c]);
  }
};

// The lanes' contact parameters, looked up per lane (a uniform table is broadcast instead).
ParamsOf<Batch> wall_params(const ParamTable& t, const SphereArrays& s, const PlaneList& planes,
                            const std::uint32_t* p, const std::uint16_t* wall, std::size_t e0,
                            std::size_t n) {
  const PairParams* lane[W];
  for (std::size_t l = 0; l < W; ++l)
    lane[l] =
        &t.pairs[s.material[p[l]] * t.materials + planes[wall[e0 + (l < n ? l : 0)]].material];
  return lane_params(lane);
}

}  // namespace

DeepestOverlap wall_forces(const SphereArrays& s, const WallEntries& en, const PlaneList& planes,
                           const ParamTable& t, double dt, std::size_t begin, std::size_t end) {
  // Planes only (no disc, whose rim needs its own geometry): W entries at a time through the
  // same templated law, the ragged tail as one padded batch (its extra lanes repeat its first
  // entry and are not stored), so an entry's result never depends on where it sits.
  const bool planes_only =
      std::all_of(planes.begin(), planes.end(), [](const Plane& w) { return w.radius == 0.0; });
  if (!planes_only) return wall_forces_scalar(s, en, planes, t, dt, begin, end);
  const PlaneTables tables(planes);
  const ParamsOf<Batch> uniform = broadcast_params(t.pairs[0]);
  DeepestOverlap deepest;
  auto run = [&]<LawTerms terms, LawPolicy law>() {
    for (std::size_t e0 = begin; e0 < end; e0 += W) {
      const std::size_t n = std::min(W, end - e0);
      alignas(64) std::uint32_t p[W];
      for (std::size_t l = 0; l < W; ++l) p[l] = en.particle[e0 + (l < n ? l : 0)];
      Batch pl[9];  // plane point, normal, velocity
      tables.pick(en.wall, e0, n, pl);
      const auto get = [&](const double* from) {  // a full batch, or padded
        if (n == W) return Batch::load_unaligned(from + e0);
        alignas(64) double lane[W];
        for (std::size_t l = 0; l < W; ++l) lane[l] = from[e0 + (l < n ? l : 0)];
        return Batch::load_aligned(lane);
      };
      Vec3<Batch> shear{get(en.shear_x), get(en.shear_y), get(en.shear_z)}, roll;
      if constexpr (terms.rolling) roll = {get(en.roll_x), get(en.roll_y), get(en.roll_z)};
      const SphereState<Batch> a = load_spheres(s, p);
      ParamsOf<Batch> looked_up;  // (filled only for a table that is not uniform)
      if (!t.uniform) looked_up = wall_params(t, s, planes, p, en.wall, e0, n);
      const ParamsOf<Batch>& q = t.uniform ? uniform : looked_up;
      const PairOutput<Batch> out = sphere_plane_contact<Batch, terms, law>(
          a, {pl[0], pl[1], pl[2]}, {pl[3], pl[4], pl[5]}, q, shear, Batch(dt),
          {pl[6], pl[7], pl[8]}, &roll);
      Vec3<Batch> torque = (a.radius - out.half_overlap) * out.moment;  // arm * n x Fs
      if constexpr (terms.rolling) torque = torque + out.rolling;
      const auto put = [&](const Batch& x, double* to) {  // the first n lanes
        if (n == W) return x.store_unaligned(to + e0);
        alignas(64) double lane[W];
        x.store_aligned(lane);
        std::copy(lane, lane + n, to + e0);
      };
      put(shear.x, en.shear_x), put(shear.y, en.shear_y), put(shear.z, en.shear_z);
      if constexpr (terms.rolling)
        put(roll.x, en.roll_x), put(roll.y, en.roll_y), put(roll.z, en.roll_z);
      put(out.force.x, en.force_x), put(out.force.y, en.force_y), put(out.force.z, en.force_z);
      put(torque.x, en.torque_x), put(torque.y, en.torque_y), put(torque.z, en.torque_z);
      if constexpr (terms.energy_ledger) put(out.dissipated, en.dissipated);
      const Batch ratio = (Batch(2.0) * out.half_overlap) / a.radius;  // g / r
      if (xsimd::any(ratio > Batch(deepest.ratio))) {  // rare: the lanes in entry order
        alignas(64) double lane[W];
        ratio.store_aligned(lane);
        for (std::size_t l = 0; l < n; ++l) deepest.take(lane[l], p[l], en.wall[e0 + l]);
      }
    }
  };
  with_law(t, run);  // (a table that is not uniform gets every term)
  return deepest;
}

DeepestOverlap wall_forces_scalar(const SphereArrays& s, const WallEntries& en,
                                  const PlaneList& planes, const ParamTable& t, double dt,
                                  std::size_t begin, std::size_t end) {
  DeepestOverlap deepest;
  with_law(t, [&]<LawTerms terms, LawPolicy law>() {
    for (std::size_t e = begin; e < end; ++e) {
      const std::uint32_t p = en.particle[e];
      const Plane& w = planes[en.wall[e]];
      const SphereState<double> a = sphere_at(s, p);
      const ParamsOf<double> q = params_of(t.pairs[s.material[p] * t.materials + w.material]);
      Vec3d shear{en.shear_x[e], en.shear_y[e], en.shear_z[e]}, roll{};
      if constexpr (terms.rolling) roll = {en.roll_x[e], en.roll_y[e], en.roll_z[e]};
      double gap;
      const Plane seen = w.seen_from(a.position, gap);  // a disc: its face or its rim
      const PairOutput<double> out = sphere_plane_contact<double, terms, law>(
          a, seen.point, seen.normal, q, shear, dt, w.velocity, &roll);
      if constexpr (terms.rolling)
        en.roll_x[e] = roll.x, en.roll_y[e] = roll.y, en.roll_z[e] = roll.z;
      if constexpr (terms.energy_ledger) en.dissipated[e] = out.dissipated;
      en.shear_x[e] = shear.x, en.shear_y[e] = shear.y, en.shear_z[e] = shear.z;
      en.force_x[e] = out.force.x, en.force_y[e] = out.force.y, en.force_z[e] = out.force.z;
      const double arm = s.radius[p] - out.half_overlap;
      en.torque_x[e] = arm * out.moment.x, en.torque_y[e] = arm * out.moment.y,
      en.torque_z[e] = arm * out.moment.z;
      if constexpr (terms.rolling)
        en.torque_x[e] += out.rolling.x, en.torque_y[e] += out.rolling.y,
            en.torque_z[e] += out.rolling.z;
      deepest.take((2.0 * out.half_overlap) / s.radius[p], p, en.wall[e]);
    }
  });
  return deepest;
}

}  // namespace dem
