#include "walls.hpp"

#include <algorithm>
#include <array>

#include "kernels/kinematics.hpp"
#include "parallel.hpp"

namespace dem {

std::vector<Plane> box_walls(const Box& box, bool open_top, int material) {
  std::vector<Plane> w{{box.lower, {0, 0, 1}, material},
                       {box.lower, {1, 0, 0}, material},
                       {box.upper, {-1, 0, 0}, material},
                       {box.lower, {0, 1, 0}, material},
                       {box.upper, {0, -1, 0}, material}};
  if (!open_top) w.push_back({box.upper, {0, 0, -1}, material});
  return w;
}

std::vector<WallShear> WallContacts::carry_history(
    const std::vector<std::uint32_t>& new_of_old) const {
  std::vector<WallShear> out;
  for (std::size_t e = 0; e < size(); ++e)
    if (shear_x[e] != 0.0 || shear_y[e] != 0.0 || shear_z[e] != 0.0)
      out.push_back({new_of_old.empty() ? particle[e] : new_of_old[particle[e]],
                     wall[e],
                     {shear_x[e], shear_y[e], shear_z[e]}});
  std::sort(out.begin(), out.end(), [](const WallShear& a, const WallShear& b) {
    return a.particle != b.particle ? a.particle < b.particle : a.wall < b.wall;
  });
  return out;
}

void WallContacts::build(const ListedCentres& at, std::size_t n, const std::vector<Plane>& planes,
                         double skin, const std::vector<WallShear>& history, std::size_t block) {
  std::vector<std::vector<Entry>> local(block_count(n, block));
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    for (std::size_t p = p0; p < p1; ++p) list_particle(at, p, planes, skin, local[b]);
  });
  assign(local, history);
}

void WallContacts::refresh(const ListedCentres& at, std::size_t n, const std::uint8_t* moved,
                           const std::vector<Plane>& planes, double skin, std::size_t block) {
  // Nothing to do unless a moved particle had an entry or gets one (the usual case: the grains
  // that move are away from the walls).
  std::vector<std::uint8_t> touched(block_count(n, block), 0);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    std::size_t e = first_entry_of(std::uint32_t(p0));
    std::vector<Entry> scratch;
    for (std::size_t p = p0; p < p1 && touched[b] == 0; ++p) {
      if (moved[p] == 0) continue;
      while (e < size() && particle[e] < p) ++e;
      list_particle(at, p, planes, skin, scratch);
      touched[b] = (e < size() && particle[e] == p) || !scratch.empty();
    }
  });
  if (std::find(touched.begin(), touched.end(), 1) == touched.end()) return;
  const std::vector<WallShear> history = carry_history({});
  std::vector<std::vector<Entry>> local(block_count(n, block));
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    std::size_t e = first_entry_of(std::uint32_t(p0));
    for (std::size_t p = p0; p < p1; ++p) {
      if (moved[p] != 0) {
        list_particle(at, p, planes, skin, local[b]);
        continue;
      }
      while (e < size() && particle[e] < p) ++e;
      for (; e < size() && particle[e] == p; ++e) local[b].push_back({particle[e], wall[e]});
    }
  });
  assign(local, history);
}

void WallContacts::list_particle(const ListedCentres& at, std::size_t p,
                                 const std::vector<Plane>& planes, double skin,
                                 std::vector<Entry>& out) {
  for (std::size_t w = 0; w < planes.size(); ++w) {
    double gap;
    planes[w].seen_from(at.position(p), gap);
    if (gap < at.radius[p] + skin) out.push_back({std::uint32_t(p), std::uint16_t(w)});
  }
}

void WallContacts::assign(const std::vector<std::vector<Entry>>& local,
                          const std::vector<WallShear>& history) {
  std::size_t total = 0;
  for (auto& l : local) total += l.size();
  particle.resize(total), wall.resize(total);
  for (auto* a : {&shear_x, &shear_y, &shear_z, &force_x, &force_y, &force_z, &torque_x, &torque_y,
                  &torque_z, &dissipated})
    a->assign(total, 0.0);
  std::size_t e = 0;
  for (auto& l : local)
    for (auto [p, w] : l) particle[e] = p, wall[e] = w, ++e;
  // history: both lists are sorted by (particle, wall): merge
  std::size_t h = 0;
  for (e = 0; e < total && h < history.size(); ++e) {
    while (h < history.size() &&
           (history[h].particle < particle[e] ||
            (history[h].particle == particle[e] && history[h].wall < wall[e])))
      ++h;
    if (h < history.size() && history[h].particle == particle[e] && history[h].wall == wall[e]) {
      shear_x[e] = history[h].shear.x, shear_y[e] = history[h].shear.y,
      shear_z[e] = history[h].shear.z;
    }
  }
}

// GCC 12 flags the self-initialised _mm512_undefined_pd() of its own intrinsics (the unused merge
// source of sqrt and max) once the batched plane law is inlined here: a false positive.
#pragma GCC diagnostic ignored "-Wuninitialized"
#if !defined(__clang__)  // (a GCC warning; clang does not know it)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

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
  const std::vector<Plane>* planes;

  explicit PlaneTables(const std::vector<Plane>& ps) : field{}, planes(&ps) {
    for (std::size_t w = 0; w < ps.size() && w < W; ++w) {
      const auto f = plane_fields(ps[w]);
      for (int c = 0; c < 9; ++c) field[c][w] = f[c];
    }
  }
  void pick(const std::uint16_t* wall, std::size_t e0, std::size_t n, Batch out[9]) const {
#if XSIMD_WITH_AVX512F
    if (planes->size() <= W) {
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
      const auto f = plane_fields((*planes)[wall[e0 + (l < n ? l : 0)]]);
      for (int c = 0; c < 9; ++c) v[c][l] = f[c];
    }
    for (int c = 0; c < 9; ++c) out[c] = Batch::load_aligned(v[c]);
  }
};

// The lanes' contact parameters, looked up per lane (a uniform table is broadcast instead).
ParamsOf<Batch> wall_params(const ParamTable& t, const SphereArrays& s,
                            const std::vector<Plane>& planes, const std::uint32_t* p,
                            const std::uint16_t* wall, std::size_t e0, std::size_t n) {
  const PairParams* lane[W];
  for (std::size_t l = 0; l < W; ++l)
    lane[l] =
        &t.pairs[s.material[p[l]] * t.materials + planes[wall[e0 + (l < n ? l : 0)]].material];
  return lane_params(lane);
}

}  // namespace

DeepestOverlap WallContacts::compute(const SphereArrays& s, const std::vector<Plane>& planes,
                                     const ParamTable& t, double dt, std::size_t begin,
                                     std::size_t end) {
  // Planes only (no disc, whose rim needs its own geometry): W entries at a time through the
  // same templated law, the ragged tail as one padded batch (its extra lanes repeat its first
  // entry and are not stored), so an entry's result never depends on where it sits.
  const bool planes_only =
      std::all_of(planes.begin(), planes.end(), [](const Plane& w) { return w.radius == 0.0; });
  if (!planes_only) return compute_scalar(s, planes, t, dt, begin, end);
  const PlaneTables tables(planes);
  const ParamsOf<Batch> uniform = broadcast_params(t.pairs[0]);
  DeepestOverlap deepest;
  auto run = [&]<LawTerms terms, LawPolicy law>() {
    for (std::size_t e0 = begin; e0 < end; e0 += W) {
      const std::size_t n = std::min(W, end - e0);
      alignas(64) std::uint32_t p[W];
      for (std::size_t l = 0; l < W; ++l) p[l] = particle[e0 + (l < n ? l : 0)];
      Batch pl[9];  // plane point, normal, velocity
      tables.pick(wall.data(), e0, n, pl);
      const auto get = [&](const AlignedVector<double>& from) {  // a full batch, or padded
        if (n == W) return Batch::load_unaligned(from.data() + e0);
        alignas(64) double lane[W];
        for (std::size_t l = 0; l < W; ++l) lane[l] = from[e0 + (l < n ? l : 0)];
        return Batch::load_aligned(lane);
      };
      Vec3<Batch> shear{get(shear_x), get(shear_y), get(shear_z)};
      const SphereState<Batch> a = load_spheres(s, p);
      ParamsOf<Batch> looked_up;  // (filled only for a table that is not uniform)
      if (!t.uniform) looked_up = wall_params(t, s, planes, p, wall.data(), e0, n);
      const ParamsOf<Batch>& q = t.uniform ? uniform : looked_up;
      const PairOutput<Batch> out =
          sphere_plane_contact<Batch, terms, law>(a, {pl[0], pl[1], pl[2]}, {pl[3], pl[4], pl[5]},
                                                  q, shear, Batch(dt), {pl[6], pl[7], pl[8]});
      const Vec3<Batch> torque = (a.radius - out.half_overlap) * out.moment;  // arm * n x Fs
      const auto put = [&](const Batch& x, AlignedVector<double>& to) {       // the first n lanes
        if (n == W) return x.store_unaligned(to.data() + e0);
        alignas(64) double lane[W];
        x.store_aligned(lane);
        std::copy(lane, lane + n, to.data() + e0);
      };
      put(shear.x, shear_x), put(shear.y, shear_y), put(shear.z, shear_z);
      put(out.force.x, force_x), put(out.force.y, force_y), put(out.force.z, force_z);
      put(torque.x, torque_x), put(torque.y, torque_y), put(torque.z, torque_z);
      if constexpr (terms.energy_ledger) put(out.dissipated, dissipated);
      const Batch ratio = (Batch(2.0) * out.half_overlap) / a.radius;  // g / r
      if (xsimd::any(ratio > Batch(deepest.ratio))) {  // rare: the lanes in entry order
        alignas(64) double lane[W];
        ratio.store_aligned(lane);
        for (std::size_t l = 0; l < n; ++l) deepest.take(lane[l], p[l], wall[e0 + l]);
      }
    }
  };
  with_law(t, run);  // (a table that is not uniform gets every term)
  return deepest;
}

DeepestOverlap WallContacts::compute_scalar(const SphereArrays& s, const std::vector<Plane>& planes,
                                            const ParamTable& t, double dt, std::size_t begin,
                                            std::size_t end) {
  DeepestOverlap deepest;
  with_law(t, [&]<LawTerms terms, LawPolicy law>() {
    for (std::size_t e = begin; e < end; ++e) {
      const std::uint32_t p = particle[e];
      const Plane& w = planes[wall[e]];
      const SphereState<double> a = sphere_at(s, p);
      const ParamsOf<double> q = params_of(t.pairs[s.material[p] * t.materials + w.material]);
      Vec3d shear{shear_x[e], shear_y[e], shear_z[e]};
      double gap;
      const Plane seen = w.seen_from(a.position, gap);  // a disc: its face or its rim
      const PairOutput<double> out = sphere_plane_contact<double, terms, law>(
          a, seen.point, seen.normal, q, shear, dt, w.velocity);
      if constexpr (terms.energy_ledger) dissipated[e] = out.dissipated;
      shear_x[e] = shear.x, shear_y[e] = shear.y, shear_z[e] = shear.z;
      force_x[e] = out.force.x, force_y[e] = out.force.y, force_z[e] = out.force.z;
      const double arm = s.radius[p] - out.half_overlap;
      torque_x[e] = arm * out.moment.x, torque_y[e] = arm * out.moment.y,
      torque_z[e] = arm * out.moment.z;
      deepest.take((2.0 * out.half_overlap) / s.radius[p], p, wall[e]);
    }
  });
  return deepest;
}

void WallContacts::subtract_reactions(std::size_t begin, std::size_t end, Vec3d* per_wall) const {
  for (std::size_t e = begin; e < end; ++e)
    per_wall[wall[e]] -= Vec3d{force_x[e], force_y[e], force_z[e]};
}

std::size_t WallContacts::first_entry_of(std::uint32_t p) const {
  return std::size_t(std::lower_bound(particle.begin(), particle.end(), p) - particle.begin());
}

}  // namespace dem
