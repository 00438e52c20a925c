// Integration (velocity Verlet, kick-drift-kick): the first half kick and drift, and the gather
// that sums every particle block's contacts in a fixed order and gives the second half kick
// (fused with the next step's first when nothing looks at the state in between).
#include <algorithm>
#include <cmath>

#include "kernels/transpose.hpp"
#include "parallel.hpp"
#include "simulation.hpp"
#include "simulation_internal.hpp"

namespace dem {

namespace {
double sign(double v) {
  return double((v > 0.0) - (v < 0.0));
}
// Local (non-viscous) damping: each component reduced by alpha*|F| against the velocity.
double locally_damped(double f, double v, double alpha) {
  return f - alpha * std::abs(f) * sign(v);
}
Vec3d locally_damped(const Vec3d& f, const Vec3d& v, double alpha) {
  return {locally_damped(f.x, v.x, alpha), locally_damped(f.y, v.y, alpha),
          locally_damped(f.z, v.z, alpha)};
}
// The power local damping takes, over alpha: sum |F_c| |v_c| over the force and torque
// components (the energy ledger's).
double damping_power(const Vec3d& f, const Vec3d& t, const Vec3d& v, const Vec3d& w) {
  return std::abs(f.x) * std::abs(v.x) + std::abs(f.y) * std::abs(v.y) +
         std::abs(f.z) * std::abs(v.z) + std::abs(t.x) * std::abs(w.x) +
         std::abs(t.y) * std::abs(w.y) + std::abs(t.z) * std::abs(w.z);
}
}  // namespace

void Simulation::kick_drift() {
  const auto t0 = Clock::now();
  if (drift_done_) {  // the previous step's gather did the sand's (step(): fused)
    advance_walls_and_bodies();
    times_.integrate += seconds_since(t0);
    return;
  }
  begin_drift();
  for_blocks(store_.size(), config_.particle_block,
             [&](std::size_t b, std::size_t p0, std::size_t p1) { kick_drift_block(b, p0, p1); });
  advance_walls_and_bodies();
  times_.integrate += seconds_since(t0);
}

void Simulation::begin_drift() {
  block_drift2_.assign(block_count(store_.size(), config_.particle_block), 0.0);
  block_inner_drift2_.assign(block_drift2_.size(), 0.0);
}

void Simulation::store_velocities(std::size_t i, const Batch3& v, const Batch3& w) {
  ParticleStore& s = store_;
  v.x.store_unaligned(s.vx.data() + i), v.y.store_unaligned(s.vy.data() + i);
  v.z.store_unaligned(s.vz.data() + i);
  w.x.store_unaligned(s.wx.data() + i), w.y.store_unaligned(s.wy.data() + i);
  w.z.store_unaligned(s.wz.data() + i);
}

[[gnu::always_inline]] inline void Simulation::drift_batch(std::size_t i, const Batch3& f,
                                                           const Batch3& t, const Batch3& v,
                                                           const Batch3& w, const Batch3& x0,
                                                           simd::Batch& drift2,
                                                           simd::Batch& inner2) {
  using simd::Batch;
  [[maybe_unused]] constexpr std::size_t W = Batch::size;
  ParticleStore& s = store_;
  const double dt = config_.time_step;
  const auto larger = [](const Batch& u, const Batch& q) {  // std::max(u, q), lane by lane
    return xsimd::select(u < q, q, u);
  };
  const auto ld = [&](const AlignedVector<double>& a) {
    return Batch::load_unaligned(a.data() + i);
  };
  const Batch bhalf(0.5 * dt), bdt(dt), zero(0.0);
  const Batch im = ld(s.inv_mass) * bhalf, ii = ld(s.inv_inertia) * bhalf;
  const Batch vx = v.x + f.x * im, vy = v.y + f.y * im,
              vz = v.z + f.z * im;  // v(t+dt/2)
  const Batch wx = w.x + t.x * ii, wy = w.y + t.y * ii, wz = w.z + t.z * ii;
  const Batch x = x0.x + vx * bdt, y = x0.y + vy * bdt,
              z = x0.z + vz * bdt;  // x(t+dt)
  const Batch* fields[9] = {&x, &y, &z, &vx, &vy, &vz, &wx, &wy, &wz};
  AlignedVector<double>* arrays[9] = {&s.x, &s.y, &s.z, &s.vx, &s.vy, &s.vz, &s.wx, &s.wy, &s.wz};
  for (int k = 0; k < 9; ++k) fields[k]->store_unaligned(arrays[k]->data() + i);
  double* const rows = packed_.data() + kPackedStride * i;  // [x y z r | v 1/m | w 0]
#if XSIMD_WITH_AVX512F
  simd::store_transposed(x, y, z, ld(s.radius), [&](int l) { return rows + kPackedStride * l; });
  simd::store_transposed(vx, vy, vz, ld(s.inv_mass),
                         [&](int l) { return rows + kPackedStride * l + 4; });
  simd::store_transposed(wx, wy, wz, zero, [&](int l) { return rows + kPackedStride * l + 8; });
#else
  alignas(64) double lane[9][W];
  for (int k = 0; k < 9; ++k) fields[k]->store_aligned(lane[k]);
  for (std::size_t l = 0; l < W; ++l) {  // the packed rows: x y z . | v . | w .
    double* r = rows + kPackedStride * l;
    r[0] = lane[0][l], r[1] = lane[1][l], r[2] = lane[2][l];
    r[4] = lane[3][l], r[5] = lane[4][l], r[6] = lane[5][l];
    r[8] = lane[6][l], r[9] = lane[7][l], r[10] = lane[8][l];
  }
#endif
  const Batch dx = x - ld(ref_x_), dy = y - ld(ref_y_), dz = z - ld(ref_z_);
  drift2 = larger(drift2, dx * dx + dy * dy + dz * dz);
  const Batch ix = x - ld(inner_ref_x_), iy = y - ld(inner_ref_y_), iz = z - ld(inner_ref_z_);
  const Batch inner = ix * ix + iy * iy + iz * iz;
#if XSIMD_WITH_AVX512F
  const __mmask8 kept = simd::flagged_lanes(keep_all_.data() + i);
  inner2 = larger(inner2, Batch(_mm512_maskz_mov_pd(__mmask8(~kept), inner)));
#else
  alignas(64) double keep[W];
  for (std::size_t l = 0; l < W; ++l) keep[l] = keep_all_[i + l] != 0 ? 1.0 : 0.0;
  inner2 = larger(inner2, xsimd::select(Batch::load_aligned(keep) != zero, zero, inner));
#endif
}

void Simulation::kick_drift_block(std::size_t b, std::size_t p0, std::size_t p1) {
  const double dt = config_.time_step, half = 0.5 * dt;
  ParticleStore& s = store_;
  // Eight particles at a time (drift_batch), the block's last few one by one with the same
  // operations (no fused multiply-add anywhere: -ffp-contract=off, the build's rule), so a
  // particle's result never depends on its lane, nor on the build's SIMD width. The two loops are
  // written out: one generic body for both (tried) made this pass 10-30 % slower
  // (docs/PERFORMANCE.md).
  using simd::Batch;
  constexpr std::size_t W = Batch::size;
  Batch drift2_lanes(0.0), inner2_lanes(0.0);
  std::size_t i = p0;
  for (; i + W <= p1; i += W) {
    const auto ld = [&](const AlignedVector<double>& a) {
      return Batch::load_unaligned(a.data() + i);
    };
    drift_batch(i, {ld(s.fx), ld(s.fy), ld(s.fz)}, {ld(s.tx), ld(s.ty), ld(s.tz)},
                {ld(s.vx), ld(s.vy), ld(s.vz)}, {ld(s.wx), ld(s.wy), ld(s.wz)},
                {ld(s.x), ld(s.y), ld(s.z)}, drift2_lanes, inner2_lanes);
  }
  double drift2 = simd::largest_lane(drift2_lanes), inner2 = simd::largest_lane(inner2_lanes);
  for (; i < p1; ++i) {
    const double im = s.inv_mass[i] * half, ii = s.inv_inertia[i] * half;
    s.vx[i] = s.vx[i] + s.fx[i] * im, s.vy[i] = s.vy[i] + s.fy[i] * im,
    s.vz[i] = s.vz[i] + s.fz[i] * im;  // v(t+dt/2)
    s.wx[i] = s.wx[i] + s.tx[i] * ii, s.wy[i] = s.wy[i] + s.ty[i] * ii,
    s.wz[i] = s.wz[i] + s.tz[i] * ii;
    s.x[i] = s.x[i] + s.vx[i] * dt, s.y[i] = s.y[i] + s.vy[i] * dt,
    s.z[i] = s.z[i] + s.vz[i] * dt;  // x(t+dt)
    double* k = packed_.data() + kPackedStride * i;
    k[0] = s.x[i], k[1] = s.y[i], k[2] = s.z[i], k[4] = s.vx[i], k[5] = s.vy[i], k[6] = s.vz[i];
    k[8] = s.wx[i], k[9] = s.wy[i], k[10] = s.wz[i];
    const double dx = s.x[i] - ref_x_[i], dy = s.y[i] - ref_y_[i], dz = s.z[i] - ref_z_[i];
    drift2 = std::max(drift2, dx * dx + dy * dy + dz * dz);
    const double ix = s.x[i] - inner_ref_x_[i], iy = s.y[i] - inner_ref_y_[i],
                 iz = s.z[i] - inner_ref_z_[i];
    const double inner = ix * ix + iy * iy + iz * iz;
    inner2 = std::max(inner2, keep_all_[i] != 0 ? 0.0 : inner);
  }
  block_inner_drift2_[b] = std::max(block_inner_drift2_[b], inner2);  // (a gather's batches
  block_drift2_[b] = std::max(block_drift2_[b], drift2);              // may have set some)
}

void Simulation::advance_walls_and_bodies() {
  const double dt = config_.time_step, half = 0.5 * dt;
  for (auto& p : planes_) p.point += dt * p.velocity;  // moving walls (loading plates)
  for (auto& b : bodies_) {
    if (!b.kinematic) {
      b.velocity += (half / b.mass) * b.force;
      kick_spin(b, half);
    }
    b.position += dt * b.velocity;
    if (b.is_clump()) {  // turned keeping its angular momentum (a free body's w follows its
                         // axes), by the spin at the half turn (second order)
      const Vec3d L = angular_momentum(b.orientation, b.principal_inertia, b.spin);
      const Vec3d w_half = b.kinematic
                               ? b.spin
                               : dem::angular_velocity(rotated_by(b.orientation, b.spin, half),
                                                       b.principal_inertia, L);
      b.orientation = rotated_by(b.orientation, w_half, dt);
      if (!b.kinematic) b.spin = dem::angular_velocity(b.orientation, b.principal_inertia, L);
    }
  }
}

// w += T dt/2 I for a sphere; for a clump through its angular momentum, L = R I R^T w (its
// principal moments in the body frame): L += T dt/2, w = R I^-1 R^T L.
void Simulation::kick_spin(LargeBody& b, double half) {
  if (!b.is_clump()) {
    b.spin += (half / b.inertia) * b.torque;
    return;
  }
  const Vec3d L = angular_momentum(b.orientation, b.principal_inertia, b.spin) + half * b.torque;
  b.spin = dem::angular_velocity(b.orientation, b.principal_inertia, L);
}

// The gather, in pieces: begin_gather() sizes the per-block results, gather_block() sums the
// forces of one particle block (its sand-wall contacts first), end_gather() combines the blocks
// in block order.
void Simulation::begin_gather() {
  const std::size_t blocks = block_count(store_.size(), config_.particle_block);
  block_wall_reaction_.assign(blocks * planes_.size(), Vec3d{});
  block_wall_seconds_.assign(blocks, 0.0);
  block_gather_seconds_.assign(blocks, 0.0);
  block_first_bad_.assign(blocks, kNone);
  block_first_out_.assign(blocks, kNone);
  block_max_overlap_.assign(blocks, {0.0, kNone});
  block_deepest_wall_.assign(blocks, DeepestOverlap{});
  block_kinetic_.assign(blocks, 0.0);
  block_contact_dissipated_.assign(blocks, 0.0);
  block_damping_dissipated_.assign(blocks, 0.0);
}

void Simulation::gather_block(std::size_t blk, bool kick, double dt, bool drift_next) {
  const auto tg = Clock::now();
  const std::size_t p0 = blk * config_.particle_block,
                    p1 = std::min(store_.size(), p0 + config_.particle_block);
  reduce_block(blk, p0, p1, dt);
  const std::size_t vec_end = integrate_block(blk, p0, p1, kick, drift_next);
  block_gather_seconds_[blk] = seconds_since(tg);
  if (drift_next && vec_end < p1) {  // the tail's next kick and drift (the batches had theirs)
    const auto td = Clock::now();
    kick_drift_block(blk, vec_end, p1);
    block_drift_seconds_[blk] = seconds_since(td);
  }
}

// Every contact of the block's particles summed into their records [f g/2 | t 0] in the pairs'
// sums, in a fixed order: the pairs' records (row, then column: the kernel's sum, then the
// slots), then the wall entries (their contacts computed here, while in cache), then the
// large-body entries. Flat passes over the slots and entries (a loop per particle over its few
// slots and entries mispredicted its exits).
void Simulation::reduce_block(std::size_t blk, std::size_t p0, std::size_t p1, double dt) {
  SandPairs& P = pairs_;
  WallContacts& W = wall_contacts_;
  const BodyContacts& B = body_contacts_;
  const std::size_t we = W.first_entry_of(std::uint32_t(p0)),
                    we_end = W.first_entry_of(std::uint32_t(p1));
  {  // the sand-wall contacts of this block's particles, and their force on the walls
    const auto tw = Clock::now();
    block_deepest_wall_[blk] = W.compute(sphere_arrays(), planes_, param_table(), dt, we, we_end);
    W.subtract_reactions(we, we_end, block_wall_reaction_.data() + blk * planes_.size());
    block_wall_seconds_[blk] = seconds_since(tw);
  }
  P.fold_slots(p0, p1);
  const auto add_entries = [&](const auto& E, const auto& particle, std::size_t e0,
                               std::size_t e1) {
    for (std::size_t e = e0; e < e1; ++e) {
      double* rec = P.sums.data() + kOutStride * particle[e];
      rec[0] += E.force_x[e], rec[1] += E.force_y[e], rec[2] += E.force_z[e];
      rec[4] += E.torque_x[e], rec[5] += E.torque_y[e], rec[6] += E.torque_z[e];
      if (energy_ledger_) rec[7] += E.dissipated[e];
    }
  };
  add_entries(W, W.particle, we, we_end);
  add_entries(B, B.sand, B.first_entry_of(std::uint32_t(p0)), B.first_entry_of(std::uint32_t(p1)));
}

namespace {
using simd::Batch;
constexpr std::size_t L = Batch::size;

// The instability guard's records of one gather block, observed while it is integrated: the
// deepest sand-sand overlap (ratio 2 (g/2) / r, at its first particle), the first particle with
// a non-finite state, the first out of the domain (floor and sides, beyond twice the largest
// radius). The batches' lanes first, folded, then the block's tail one by one.
class BlockGuard {
 public:
  BlockGuard(const Box& domain, double margin, bool guard_domain)
      : lo_(domain.lower - Vec3d{margin, margin, margin}),
        hi_(domain.upper + Vec3d{margin, margin, margin}),
        guard_domain_(guard_domain) {
    alignas(64) double lane_index[L];
    for (std::size_t l = 0; l < L; ++l) lane_index[l] = double(l);
    lanes_ = Batch::load_aligned(lane_index);
  }
  // Eight particles from i: their overlap ratios, and x + y + z + v + w (finite?) and centres.
  [[gnu::always_inline]] void observe(std::size_t i, const Batch& ratio, const Batch& all,
                                      const Batch& x, const Batch& y, const Batch& z) {
    const auto larger = ratio > worst_ratio_;
    worst_ratio_ = xsimd::select(larger, ratio, worst_ratio_);
    worst_at_ = xsimd::select(larger, Batch(double(i)) + lanes_, worst_at_);
    const auto finite = xsimd::isfinite(all);
    const auto out = x < Batch(lo_.x) || x > Batch(hi_.x) || y < Batch(lo_.y) || y > Batch(hi_.y) ||
                     z < Batch(lo_.z);
    if (!xsimd::all(finite) || (guard_domain_ && xsimd::any(out))) {  // rare: find the lane
      alignas(64) double bad[L], outside[L];
      xsimd::select(finite, Batch(0.0), Batch(1.0)).store_aligned(bad);
      xsimd::select(out, Batch(1.0), Batch(0.0)).store_aligned(outside);
      for (std::size_t l = 0; l < L; ++l) {
        if (bad[l] != 0.0 && first_bad == kNoParticle) first_bad = i + l;
        if (outside[l] != 0.0 && guard_domain_ && first_out == kNoParticle) first_out = i + l;
      }
    }
  }
  void fold_lanes() {  // the largest ratio of the lanes, at its first particle
    alignas(64) double ratios[L], at[L];
    worst_ratio_.store_aligned(ratios), worst_at_.store_aligned(at);
    for (std::size_t l = 0; l < L; ++l) {
      const auto p = std::size_t(at[l]);
      if (at[l] >= 0.0 &&
          (ratios[l] > deepest.first || (ratios[l] == deepest.first && p < deepest.second)))
        deepest = {ratios[l], p};
    }
  }
  void observe(std::size_t p, double ratio, double all, double x, double y, double z) {
    if (ratio > deepest.first) deepest = {ratio, p};
    if (!std::isfinite(all) && first_bad == kNoParticle) first_bad = p;
    const bool out = x < lo_.x || x > hi_.x || y < lo_.y || y > hi_.y || z < lo_.z;
    if (out && guard_domain_ && first_out == kNoParticle) first_out = p;
  }

  static constexpr std::size_t kNoParticle = ~std::size_t(0);
  std::size_t first_bad = kNoParticle, first_out = kNoParticle;
  std::pair<double, std::size_t> deepest{0.0, kNoParticle};

 private:
  Vec3d lo_, hi_;
  bool guard_domain_;
  Batch lanes_, worst_ratio_ = Batch(0.0), worst_at_ = Batch(-1.0);
};
}  // namespace

// The block's particles from their summed records: gravity, local damping, the second half
// kick v(t+dt) = v + F dt/2m (and, fused, the next step's first half kick and drift), watched
// by the guard. Eight (the SIMD width) particles at a time, the block's last few one by one
// with the same operations in the same order (no fused multiply-adds in either), so that a
// particle's result never depends on its lane. Returns where the one-by-one tail begins.
std::size_t Simulation::integrate_block(std::size_t blk, std::size_t p0, std::size_t p1, bool kick,
                                        bool drift_next) {
  ParticleStore& s = store_;
  const double half = kick ? 0.5 * config_.time_step : 0.0, alpha = config_.local_damping;
  const Vec3d g = config_.gravity;
  const double* const records = pairs_.sums.data();
  const bool measure_kinetic = watcher_ != nullptr && kick;  // (for the watcher's next call)
  const bool ledger = energy_ledger_ && kick;                // (a step was taken)
  double kinetic2 = 0.0, contact_dissipated = 0.0, damping_dissipated = 0.0;
  BlockGuard guard(config_.domain, 2.0 * max_sand_radius_, config_.stop_outside_domain);
  static_assert(BlockGuard::kNoParticle == kNone);
  const std::size_t vec_end = p0 + (p1 - p0) / L * L;
  {
    const Batch bhalf(half), balpha(alpha), zero(0.0), one(1.0);
    const Batch gx(g.x), gy(g.y), gz(g.z);
    const auto damped = [&](const Batch& f, const Batch& v) {  // locally_damped, lane by lane
      const Batch sign = xsimd::select(v > zero, one, zero) - xsimd::select(v < zero, one, zero);
      return f - balpha * xsimd::abs(f) * sign;
    };
    Batch drift2_lanes(0.0), inner2_lanes(0.0), kinetic_lanes(0.0);
    Batch contact_lanes(0.0), damping_lanes(0.0);  // the energy ledger's
    for (std::size_t i = p0; i < vec_end; i += L) {
      Batch c[8];
      simd::load_records_transposed(records + kOutStride * i, c);
      const auto ld = [&](const AlignedVector<double>& a) {
        return Batch::load_unaligned(a.data() + i);
      };
      const Batch r = ld(s.radius), inv_m = ld(s.inv_mass);
      const Batch ratio = (Batch(2.0) * c[3]) / r;
      const Batch mass = one / inv_m;
      Batch fx = c[0] + mass * gx, fy = c[1] + mass * gy, fz = c[2] + mass * gz;
      Batch tx = c[4], ty = c[5], tz = c[6];
      const Batch vx = ld(s.vx), vy = ld(s.vy), vz = ld(s.vz);
      const Batch wx = ld(s.wx), wy = ld(s.wy), wz = ld(s.wz);
      if (ledger) {  // local damping takes alpha |F| |v| dt from each component
        contact_lanes += c[7];
        if (alpha > 0.0)
          damping_lanes += xsimd::abs(fx) * xsimd::abs(vx) + xsimd::abs(fy) * xsimd::abs(vy) +
                           xsimd::abs(fz) * xsimd::abs(vz) + xsimd::abs(tx) * xsimd::abs(wx) +
                           xsimd::abs(ty) * xsimd::abs(wy) + xsimd::abs(tz) * xsimd::abs(wz);
      }
      if (alpha > 0.0) {
        fx = damped(fx, vx), fy = damped(fy, vy), fz = damped(fz, vz);
        tx = damped(tx, wx), ty = damped(ty, wy), tz = damped(tz, wz);
      }
      const Batch im = inv_m * bhalf, ii = ld(s.inv_inertia) * bhalf;
      const Batch v1x = vx + fx * im, v1y = vy + fy * im, v1z = vz + fz * im;  // v(t+dt)
      const Batch w1x = wx + tx * ii, w1y = wy + ty * ii, w1z = wz + tz * ii;
      const Batch* forces[6] = {&fx, &fy, &fz, &tx, &ty, &tz};
      AlignedVector<double>* force_arrays[6] = {&s.fx, &s.fy, &s.fz, &s.tx, &s.ty, &s.tz};
      if (!drift_next)  // (a fused step's forces are used up here: the next kick is done)
        for (int f = 0; f < 6; ++f) forces[f]->store_unaligned(force_arrays[f]->data() + i);
      const Batch x = ld(s.x), y = ld(s.y), z = ld(s.z);
      if (drift_next)  // the next step's kick and drift, as kick_drift_block does them
        drift_batch(i, {fx, fy, fz}, {tx, ty, tz}, {v1x, v1y, v1z}, {w1x, w1y, w1z}, {x, y, z},
                    drift2_lanes, inner2_lanes);
      else
        store_velocities(i, {v1x, v1y, v1z}, {w1x, w1y, w1z});
      if (measure_kinetic)  // 2 x the kinetic energy at v(t+dt), w(t+dt)
        kinetic_lanes += mass * (v1x * v1x + v1y * v1y + v1z * v1z) +
                         (one / ld(s.inv_inertia)) * (w1x * w1x + w1y * w1y + w1z * w1z);
      guard.observe(i, ratio, x + y + z + v1x + v1y + v1z + w1x + w1y + w1z, x, y, z);
    }
    if (drift_next) {
      block_drift2_[blk] = simd::largest_lane(drift2_lanes);
      block_inner_drift2_[blk] = simd::largest_lane(inner2_lanes);
    }
    alignas(64) double kinetic[L];
    kinetic_lanes.store_aligned(kinetic);
    for (std::size_t l = 0; l < L; ++l) kinetic2 += kinetic[l];  // lane by lane, in order
    if (ledger) {
      alignas(64) double contact[L], damping[L];
      contact_lanes.store_aligned(contact), damping_lanes.store_aligned(damping);
      for (std::size_t l = 0; l < L; ++l)
        contact_dissipated += contact[l], damping_dissipated += damping[l];
    }
    guard.fold_lanes();
  }
  for (std::size_t p = vec_end; p < p1; ++p) {
    const double* rec = records + kOutStride * p;
    const double ratio = (2.0 * rec[3]) / s.radius[p];
    Vec3d f{rec[0], rec[1], rec[2]}, t{rec[4], rec[5], rec[6]};
    f += (1.0 / s.inv_mass[p]) * g;
    const Vec3d v = s.velocity(p), w = s.angular_velocity(p);
    if (ledger) contact_dissipated += rec[7], damping_dissipated += damping_power(f, t, v, w);
    if (alpha > 0.0) f = locally_damped(f, v, alpha), t = locally_damped(t, w, alpha);
    s.fx[p] = f.x, s.fy[p] = f.y, s.fz[p] = f.z;
    s.tx[p] = t.x, s.ty[p] = t.y, s.tz[p] = t.z;
    const double im = s.inv_mass[p] * half, ii = s.inv_inertia[p] * half;
    s.vx[p] = v.x + f.x * im, s.vy[p] = v.y + f.y * im, s.vz[p] = v.z + f.z * im;  // v(t+dt)
    s.wx[p] = w.x + t.x * ii, s.wy[p] = w.y + t.y * ii, s.wz[p] = w.z + t.z * ii;
    if (measure_kinetic)
      kinetic2 +=
          (1.0 / s.inv_mass[p]) * (s.vx[p] * s.vx[p] + s.vy[p] * s.vy[p] + s.vz[p] * s.vz[p]) +
          (1.0 / s.inv_inertia[p]) * (s.wx[p] * s.wx[p] + s.wy[p] * s.wy[p] + s.wz[p] * s.wz[p]);
    guard.observe(
        p, ratio,
        s.x[p] + s.y[p] + s.z[p] + s.vx[p] + s.vy[p] + s.vz[p] + s.wx[p] + s.wy[p] + s.wz[p],
        s.x[p], s.y[p], s.z[p]);
  }
  block_first_bad_[blk] = guard.first_bad;
  block_first_out_[blk] = guard.first_out;
  block_max_overlap_[blk] = guard.deepest;
  block_kinetic_[blk] = 0.5 * kinetic2;
  block_contact_dissipated_[blk] = contact_dissipated;
  block_damping_dissipated_[blk] = alpha * damping_dissipated * config_.time_step;
  return vec_end;
}

void Simulation::end_gather() {
  const std::size_t walls = planes_.size(), blocks = block_first_bad_.size();
  gathered_kinetic_ = 0.0;  // block by block, in block order
  for (std::size_t b = 0; b < blocks; ++b) gathered_kinetic_ += block_kinetic_[b];
  for (std::size_t b = 0; b < blocks; ++b)  // the energy ledger's (zeros when it is off)
    dissipated_.contacts += block_contact_dissipated_[b],
        dissipated_.local_damping += block_damping_dissipated_[b];
  // Force on each wall: the sand's, block by block in block order, then the large bodies'.
  wall_reaction_.assign(walls, Vec3d{});
  for (std::size_t b = 0; b < blocks; ++b)
    for (std::size_t w = 0; w < walls; ++w)
      wall_reaction_[w] += block_wall_reaction_[b * walls + w];
  for (std::size_t w = 0; w < walls && w < body_wall_reaction_.size(); ++w)
    wall_reaction_[w] += body_wall_reaction_[w];
  // Phase rows: the blocks' summed times over the thread count (their share of wall-clock time).
  double wall_s = 0.0, gather_s = 0.0;
  for (std::size_t b = 0; b < blocks; ++b)
    wall_s += block_wall_seconds_[b], gather_s += block_gather_seconds_[b];
  times_.walls += wall_s / double(config_.threads);
  times_.gather += (gather_s - wall_s) / double(config_.threads);
}

bool Simulation::finish_bodies(bool kick, bool drift_next) {
  // The bodies' second half kick needs only their contact forces (the bodies' phase): first,
  // so that a watcher sees them at the step's end before the sand's forces are summed (and the
  // last gather's records, which begin_gather resets, are still there for it).
  integrate_bodies_second_half(kick);
  if (kick) {
    time_ += config_.time_step;
    ++steps_;
    if (watcher_) {
      watch_reply_ = (*watcher_)(*this);
      if (watch_reply_ != Watch::go_on) drift_next = fuse_drift_ = false;  // looked at after it
    }
  }
  return drift_next;
}

void Simulation::sand_forces_and_kick(bool kick, double dt, bool drift_next) {
  drift_next = finish_bodies(kick, drift_next);
  begin_gather();
  if (drift_next) begin_drift();
  block_drift_seconds_.assign(block_first_bad_.size(), 0.0);
  const auto gather = [&](std::size_t blk, std::size_t, std::size_t) {
    gather_block(blk, kick, dt, drift_next);
  };
  const SandKernel kernel = sand_kernel(dt);  // one task per block of the list's (its routes')
  block_kernel_seconds_.assign(block_count(store_.size(), pairs_.block()), 0.0);
  const auto kernel_block = [&](std::size_t blk, std::size_t p0, std::size_t p1) {
    const auto t0 = Clock::now();
    kernel(p0, p1);
    block_kernel_seconds_[blk] = seconds_since(t0);
  };
  // Block b's particles are reached only by the pairs of blocks [reach(b), b] (a pair's j > i;
  // SandPairs::block_reach), so it is gathered once the kernel has run on those; that needs the
  // routes made for the gather's blocks (they are: simulation_lists.cpp), else the kernel runs
  // on every block first.
  const bool can_pipeline = pairs_.block() == config_.particle_block;
  const bool timed = config_.pipeline == Pipeline::timed && can_pipeline;
  const bool pipelined =
      can_pipeline && (config_.pipeline == Pipeline::always || (timed && pipeline_trial_.next()));
  const bool trial = timed && pipeline_trial_.trialling();  // (the clock read for trials only)
  const auto t_pass = trial ? Clock::now() : Clock::time_point{};
  if (can_pipeline) {  // (pipelined: each worker gathers its blocks as their kernels are done)
    for_blocks_two_passes(store_.size(), config_.particle_block, config_.threads,
                          pipelined ? TwoPassOrder::regions : TwoPassOrder::overlapped,
                          kernel_block, gather, pairs_.block_reach());
    pipelined_passes_ += pipelined;
  } else {
    for_blocks(store_.size(), pairs_.block(), kernel_block);
    for_blocks(store_.size(), config_.particle_block, gather);
  }
  if (timed) pipeline_trial_.record(pipelined, trial ? seconds_since(t_pass) : 0.0);
  // the phase rows: the blocks' summed times over the thread count (their share of wall time)
  double kernel_s = 0.0;
  for (const double t : block_kernel_seconds_) kernel_s += t;
  times_.sand_sand += kernel_s / double(config_.threads);
  end_gather();
  if (drift_next) {  // (the walls and bodies move in the next step's kick_drift)
    double drift_s = 0.0;
    for (const double t : block_drift_seconds_) drift_s += t;
    times_.integrate += drift_s / double(config_.threads);
  }
}

void Simulation::integrate_bodies_second_half(bool kick) {
  const double half = kick ? 0.5 * config_.time_step : 0.0;
  if (energy_ledger_ && kick) dissipated_.contacts += bodies_dissipated_;
  for (auto& b : bodies_) {
    if (b.kinematic) {
      b.force = b.contact_force, b.torque = b.contact_torque;
      continue;
    }
    Vec3d f = b.contact_force + b.mass * config_.gravity, t = b.contact_torque;
    if (energy_ledger_ && kick)
      dissipated_.local_damping +=
          b.local_damping * damping_power(f, t, b.velocity, b.spin) * config_.time_step;
    if (b.local_damping > 0.0)
      f = locally_damped(f, b.velocity, b.local_damping),
      t = locally_damped(t, b.spin, b.local_damping);
    b.force = f, b.torque = t;
    b.velocity += (half / b.mass) * f;
    kick_spin(b, half);
  }
}

}  // namespace dem
