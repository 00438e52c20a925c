// Scalar reference kernel versus the xsimd kernel on one evaluation of the same state.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "engine/simulation.hpp"
#include "engine/walls.hpp"
#include "kernels/kinematics.hpp"
#include "kernels/pair_kernels.hpp"
#include "support.hpp"

namespace dem {
namespace {

struct RandomPairs {  // random spheres and a pair list with sheared history
  explicit RandomPairs(std::size_t n, std::uint32_t seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-1, 1), ur(0.03, 0.06);
    for (auto* a : {&x, &y, &z, &vx, &vy, &vz, &wx, &wy, &wz, &r, &im}) a->resize(n);
    mat.assign(n, 0);
    for (std::size_t k = 0; k < n; ++k) {
      x[k] = 0.3 * u(rng), y[k] = 0.3 * u(rng), z[k] = 0.3 * u(rng);
      vx[k] = u(rng), vy[k] = u(rng), vz[k] = u(rng), wx[k] = 10 * u(rng), wy[k] = 10 * u(rng),
      wz[k] = 10 * u(rng);
      r[k] = ur(rng), im[k] = 1.0 / (2600 * 4.18879 * r[k] * r[k] * r[k]);
      mat[k] = std::uint16_t(k % 2);
    }
    for (std::uint32_t a = 0; a < n; ++a)
      for (std::uint32_t b = a + 1; b < n; ++b) {
        const double dx = x[b] - x[a], dy = y[b] - y[a], dz = z[b] - z[a],
                     reach = r[a] + r[b] + 0.01;
        if (dx * dx + dy * dy + dz * dz < reach * reach) pi.push_back(a), pj.push_back(b);
      }
    const std::size_t np = pi.size();
    for (auto* a : {&sx, &sy, &sz}) {
      a->resize(np);
      for (auto& v : *a) v = 20 * u(rng);  // some over the Coulomb limit, some below
    }
    for (auto* a : {&rx, &ry, &rz}) {  // rolling springs, N m: some over mu_r rbar kn g
      a->resize(np);
      for (auto& v : *a) v = 0.05 * u(rng);
    }
    // every third pair's record for j goes to a slot (as if j were in another block), in
    // reverse pair order so that a slot mix-up shows; the others are added into j's sum
    std::uint32_t slots = 0;
    route.assign(np, kLocal);
    for (std::size_t k = np; k-- > 0;)
      if (k % 3 == 0) route[k] = slots++;
    sums.assign(kOutStride * n, 0.0);
    out.assign(kOutStride * slots, 0.0);
  }
  SphereArrays spheres() {
    packed.assign(kPackedStride * x.size(), 0.0);
    for (std::size_t k = 0; k < x.size(); ++k) {
      const double v[12] = {x[k],  y[k],  z[k],  r[k],  vx[k], vy[k],
                            vz[k], im[k], wx[k], wy[k], wz[k], 0.0};
      std::copy(v, v + 12, packed.begin() + std::ptrdiff_t(kPackedStride * k));
    }
    SphereArrays a{x.data(),  y.data(),  z.data(),  vx.data(), vy.data(), vz.data(),
                   wx.data(), wy.data(), wz.data(), r.data(),  im.data(), mat.data()};
    a.packed = packed.data();
    return a;
  }
  PairArrays pairs(bool rolling = false) {
    PairArrays p{pi.size(), pi.data(),   pj.data(),  sx.data(),   sy.data(),
                 sz.data(), sums.data(), out.data(), route.data()};
    if (rolling) p.roll_x = rx.data(), p.roll_y = ry.data(), p.roll_z = rz.data();
    return p;
  }
  AlignedVector<double> x, y, z, vx, vy, vz, wx, wy, wz, r, im, packed;
  AlignedVector<std::uint16_t> mat;
  AlignedVector<std::uint32_t> pi, pj, route;
  AlignedVector<double> sx, sy, sz, rx, ry, rz, sums, out;
};

void expect_close(const AlignedVector<double>& a, const AlignedVector<double>& b, double scale,
                  const char* what) {
  double worst = 0;
  for (std::size_t k = 0; k < a.size(); ++k) worst = std::max(worst, std::abs(a[k] - b[k]));
  EXPECT_LE(worst, 1e-12 * scale) << what;
}

// The eight law policies: the spec's, LAMMPS's and the six mixes (each its own instantiation).
std::vector<LawPolicy> every_law_policy() {
  std::vector<LawPolicy> laws;
  for (const NormalForce n : {NormalForce::compressive, NormalForce::tensile})
    for (const FrictionCap c : {FrictionCap::elastic_spring, FrictionCap::damped_total})
      for (const SpringFrame f : {SpringFrame::every_step, SpringFrame::above_round_off})
        laws.push_back(LawPolicy{n, c, f});
  return laws;
}

std::string law_name(const LawPolicy& law) {
  return law == kSpecLaw ? "spec law"
         : law == kLammpsLaw
             ? "LAMMPS law"
             : "mixed law " + std::to_string(int(law.normal)) + std::to_string(int(law.friction)) +
                   std::to_string(int(law.frame));
}

TEST(Kernels, ScalarAndVectorKernelsAgreeToRoundOff) {
  // Three tables: uniform with every law term (critical dashpots); uniform with the peers'
  // model (given stiffness, mass-proportional dashpots only: the kernels' specialised fast path,
  // with_law); two materials (each lane its own parameters).
  // Each under every law policy (the spec's, LAMMPS's, the six mixes), and with the energy
  // ledger (record slot 7); tables 0 and 2 also with PFC's rolling resistance (the spec's law;
  // the rolling springs compared too).
  for (const LawPolicy law : every_law_policy())
    for (const bool ledger : {false, true})
      for (const bool rolling : {false, true})
        for (KernelKind kind : {KernelKind::simd, KernelKind::packed})
          for (int table : {0, 1, 2}) {
            if (rolling && (law != kSpecLaw || table == 1)) continue;
            SCOPED_TRACE(std::string(to_string(kind)) + " table " + std::to_string(table) + " " +
                         law_name(law) + (ledger ? " ledger" : "") + (rolling ? " rolling" : ""));
            const bool uniform = table < 2;
            RandomPairs a(1500, 42), b(1500, 42);
            ASSERT_GT(a.pi.size(), 500u);
            PairParams p0 = PairParams::given(2e6, 2e5, 0.5, 0.05, 0.05).with_mass_damping(190, 95);
            PairParams p1 = PairParams::deformability(30e6, 10, 0.4, 0.01, 0.02);
            const PairParams peers = PairParams::given(2e6, 2e5, 0.5).with_mass_damping(190, 95);
            if (table == 1) {
              const LawTerms used = terms_used(peers);
              ASSERT_FALSE(used.deformability || used.critical_damping) << "not the fast path";
            }
            if (rolling) p0 = p0.with_rolling_friction(0.3), p1 = p1.with_rolling_friction(0.1);
            const PairParams table2[4] = {p0, p1, p1, p0};
            const PairParams table1[1] = {table == 1 ? peers : p0};
            ParamTable t = uniform ? ParamTable{1, table1, true} : ParamTable{2, table2, false};
            t.law = law;
            t.energy_ledger = ledger;
            t.rolling = rolling;
            ASSERT_EQ(table_rolls(t), rolling);
            if (uniform) a.mat.assign(a.mat.size(), 0), b.mat.assign(b.mat.size(), 0);
            const AlignedVector<double> rx0 = a.rx;
            pair_forces_scalar(a.spheres(), a.pairs(rolling), t, 2e-5, 0, a.pi.size());
            pair_forces(kind, b.spheres(), b.pairs(rolling), t, 2e-5, 0, b.pi.size());
            double fscale = 0, mscale = 0, fworst = 0, mworst = 0, hworst = 0, dscale = 0,
                   dworst = 0;
            for (auto [u_all, v_all] : {std::pair{&a.sums, &b.sums}, std::pair{&a.out, &b.out}})
              for (std::size_t k = 0; k < u_all->size(); k += kOutStride) {  // sums, then slots
                const double* u = u_all->data() + k;
                const double* v = v_all->data() + k;
                for (int c = 0; c < 3; ++c) {
                  fscale = std::max(fscale, std::abs(u[c])),
                  mscale = std::max(mscale, std::abs(u[4 + c]));
                  fworst = std::max(fworst, std::abs(u[c] - v[c])),
                  mworst = std::max(mworst, std::abs(u[4 + c] - v[4 + c]));
                }
                hworst = std::max(hworst, std::abs(u[3] - v[3]));
                dscale = std::max(dscale, std::abs(u[7]));
                dworst = std::max(dworst, std::abs(u[7] - v[7]));
              }
            ASSERT_GT(fscale, 1.0);
            EXPECT_LE(fworst, 1e-12 * fscale) << "force";
            EXPECT_LE(mworst, 1e-12 * mscale) << "torque";
            EXPECT_LE(hworst, 1e-15) << "half overlap";
            if (ledger) {
              EXPECT_GT(dscale, 0.0) << "the ledger counts";
              EXPECT_LE(dworst, 1e-12 * dscale) << "dissipated";
            } else {
              EXPECT_EQ(dscale, 0.0) << "no ledger, no energies";
            }
            for (auto [u, v, name] :
                 {std::tuple{&a.sx, &b.sx, "sx"}, {&a.sy, &b.sy, "sy"}, {&a.sz, &b.sz, "sz"}})
              expect_close(*u, *v, fscale, name);
            for (auto [u, v, name] :
                 {std::tuple{&a.rx, &b.rx, "rx"}, {&a.ry, &b.ry, "ry"}, {&a.rz, &b.rz, "rz"}})
              expect_close(*u, *v, 1.0, name);
            // the rolling springs move only with the term (and then: some capped, all changed)
            std::size_t changed = 0;
            for (std::size_t k = 0; k < rx0.size(); ++k) changed += a.rx[k] != rx0[k];
            if (rolling)
              EXPECT_EQ(changed, rx0.size());
            else
              EXPECT_EQ(changed, 0u);
          }
}

// The sand-wall contacts: the vector law (planes only, W entries at a time, the ragged tail as a
// padded batch) against the scalar one, one material and two (each entry its own parameters).
TEST(Kernels, VectorAndScalarWallContactsAgreeToRoundOff) {
  for (const LawPolicy law : {kSpecLaw, kLammpsLaw})
    for (const bool rolling : {false, true})
      for (const bool uniform : {true, false}) {
        if (rolling && law != kSpecLaw) continue;  // (rolling resistance: the spec's law only)
        const bool ledger = uniform;               // (the energy ledger with one material)
        SCOPED_TRACE(std::string(uniform ? "one material, ledger" : "two materials") +
                     (law == kSpecLaw ? ", spec law" : ", LAMMPS law") +
                     (rolling ? ", rolling" : ""));
        RandomPairs s(301, 7);  // the spheres only; 301: a ragged tail
        if (uniform) s.mat.assign(s.mat.size(), 0);
        const std::vector<Plane> planes =
            box_walls({{-0.33, -0.33, -0.33}, {0.33, 0.33, 0.33}}, false, uniform ? 0 : 1);
        const double mu_r = rolling ? 0.2 : 0.0;
        const PairParams p0 = PairParams::given(2e6, 2e5, 0.5, 0.05, 0.05)
                                  .with_mass_damping(190, 95)
                                  .with_rolling_friction(mu_r);
        const PairParams p1 =
            PairParams::deformability(30e6, 10, 0.4, 0.01, 0.02).with_rolling_friction(mu_r);
        const PairParams table2[4] = {p0, p1, p1, p0};
        const PairParams table1[1] = {p1};
        ParamTable t = uniform ? ParamTable{1, table1, true} : ParamTable{2, table2, false};
        t.law = law;
        t.energy_ledger = ledger;
        t.rolling = rolling;
        std::mt19937_64 rng(3);
        std::uniform_real_distribution<double> u(-1, 1);
        WallContacts a;
        for (std::uint32_t p = 0; p < s.x.size(); ++p)
          for (std::uint16_t w = 0; w < planes.size(); ++w) {
            double gap;
            planes[w].seen_from({s.x[p], s.y[p], s.z[p]}, gap);
            if (gap < s.r[p] + 0.05) a.particle.push_back(p), a.wall.push_back(w);
          }
        ASSERT_GT(a.size(), 20u);
        for (auto* v : {&a.shear_x, &a.shear_y, &a.shear_z}) {
          v->resize(a.size());
          for (auto& x : *v) x = 20 * u(rng);
        }
        for (auto* v : {&a.roll_x, &a.roll_y, &a.roll_z}) {
          v->resize(a.size());
          for (auto& x : *v) x = 0.05 * u(rng);
        }
        for (auto* v : {&a.force_x, &a.force_y, &a.force_z, &a.torque_x, &a.torque_y, &a.torque_z,
                        &a.dissipated})
          v->assign(a.size(), 0.0);
        const AlignedVector<double> roll0 = a.roll_x;
        WallContacts b = a;
        const SphereArrays arrays = s.spheres();
        const DeepestOverlap da = a.compute(arrays, planes, t, 2e-5, 0, a.size());
        const DeepestOverlap db = b.compute_scalar(arrays, planes, t, 2e-5, 0, b.size());
        double scale = 0;
        for (const double f : b.force_z) scale = std::max(scale, std::abs(f));
        ASSERT_GT(scale, 1.0);
        for (auto [x, y, name] : {std::tuple{&a.force_x, &b.force_x, "fx"},
                                  {&a.force_y, &b.force_y, "fy"},
                                  {&a.force_z, &b.force_z, "fz"},
                                  {&a.torque_x, &b.torque_x, "tx"},
                                  {&a.torque_y, &b.torque_y, "ty"},
                                  {&a.torque_z, &b.torque_z, "tz"},
                                  {&a.shear_x, &b.shear_x, "sx"},
                                  {&a.shear_y, &b.shear_y, "sy"},
                                  {&a.shear_z, &b.shear_z, "sz"},
                                  {&a.roll_x, &b.roll_x, "rx"},
                                  {&a.roll_y, &b.roll_y, "ry"},
                                  {&a.roll_z, &b.roll_z, "rz"},
                                  {&a.dissipated, &b.dissipated, "dissipated"}})
          expect_close(*x, *y, scale, name);
        EXPECT_EQ(a.roll_x != roll0, rolling) << "the rolling springs move with the term only";
        const double most = *std::max_element(a.dissipated.begin(), a.dissipated.end());
        if (ledger) {
          EXPECT_GT(most, 0.0);
        } else {
          EXPECT_EQ(most, 0.0);
        }
        EXPECT_EQ(da.particle, db.particle);
        EXPECT_NEAR(da.ratio, db.ratio, 1e-14);
      }
}

TEST(Kernels, GrainsOfOneMaterialBroadcastTheirEntryBitwiseAsLookedUp) {
  // The paper's tables have three materials (sand, walls, rock), so they are not uniform, but
  // every sand-sand pair reads the one entry (sand, sand): the pair kernel broadcasts it
  // (ParamTable::sand_pair) instead of looking it up per lane. The same numbers, so the same
  // result bit for bit, for each vector kernel and each law it broadcasts under (the scalar
  // reference looks every pair up: GrainsOfTwoMaterialsGetEachPairsOwnEntry compares with it).
  const PairParams sand = PairParams::deformability(30e6, 10, 0.4, 0.01, 0.02);
  const PairParams other = PairParams::given(2e6, 2e5, 0.5, 0.05, 0.05);
  const PairParams table[9] = {other, other, other, other, sand, other, other, other, other};
  for (const LawPolicy law : {kSpecLaw, kLammpsLaw})
    for (const KernelKind kind : {KernelKind::packed, KernelKind::simd}) {
      SCOPED_TRACE(std::string(to_string(kind)) + (law == kSpecLaw ? ", spec law" : ", LAMMPS"));
      RandomPairs looked_up(1501, 5), broadcast(1501, 5);  // 1501: a ragged tail
      for (RandomPairs* r : {&looked_up, &broadcast}) r->mat.assign(r->mat.size(), 1);
      ParamTable t{3, table, false};
      t.law = law;
      pair_forces(kind, looked_up.spheres(), looked_up.pairs(), t, 2e-5, 0, looked_up.pi.size());
      t.sand_pair = &table[4];
      pair_forces(kind, broadcast.spheres(), broadcast.pairs(), t, 2e-5, 0, broadcast.pi.size());
      double most = 0.0;
      for (const double f : looked_up.sums) most = std::max(most, std::abs(f));
      EXPECT_GT(most, 1.0);
      EXPECT_EQ(looked_up.sums, broadcast.sums);
      EXPECT_EQ(looked_up.out, broadcast.out);
      EXPECT_EQ(looked_up.sx, broadcast.sx);
      EXPECT_EQ(looked_up.sz, broadcast.sz);
      RandomPairs wrong(1501, 5);  // another entry named: the vector kernels read that one
      wrong.mat.assign(wrong.mat.size(), 1);
      t.sand_pair = &table[0];
      pair_forces(kind, wrong.spheres(), wrong.pairs(), t, 2e-5, 0, wrong.pi.size());
      EXPECT_NE(looked_up.sums, wrong.sums);
    }
}

TEST(Kernels, GrainsOfTwoMaterialsGetEachPairsOwnEntry) {
  // The pair kernel broadcasts one entry only where every grain has the same material. Grains of
  // two (stiffnesses 10x apart, a lattice 5 % into each other, no gravity): the vector kernels'
  // forces after a step agree with the scalar reference, which looks every pair up, in a new
  // simulation and in one continued from its captured state; one material's entry for all
  // would be off by up to 10x.
  auto forces = [](KernelKind kind, bool restored) {
    SimulationConfig c;
    c.domain = {{0, 0, 0}, {0.3, 0.3, 0.3}};
    c.gravity = {0, 0, 0};
    c.time_step = 1e-5;
    c.skin = 0.004;
    c.materials = 2;
    c.threads = 2;
    c.particle_block = 64;
    auto sim = std::make_unique<Simulation>(c);
    sim->set_kernel(kind);
    sim->set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2));
    sim->set_contact(1, 1, PairParams::given(2e5, 2e4, 0.5, 0.2, 0.2));
    sim->set_contact(0, 1, PairParams::given(6e4, 6e3, 0.5, 0.2, 0.2));
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> jitter(-1e-4, 1e-4);
    for (int k = 0; k < 512; ++k) {
      SphereSpec s;
      s.radius = 0.01, s.density = 2600.0, s.material = (k * 7) % 3 == 0 ? 1 : 0;
      s.position = {0.05 + 0.019 * (k % 8) + jitter(rng), 0.05 + 0.019 * ((k / 8) % 8),
                    0.05 + 0.019 * (k / 64) + jitter(rng)};
      sim->add_sphere(s);
    }
    if (restored) {
      sim->step(1);
      const SimulationState st = sim->capture_state();
      sim = std::make_unique<Simulation>(st);
      sim->set_kernel(kind);
    }
    sim->step(1);
    const ParticleStore& p = sim->particles();
    std::vector<double> by_id(p.size());  // |F| of each grain, by id (the order is re-sorted)
    for (std::size_t i = 0; i < p.size(); ++i)
      by_id[p.id[i]] = std::sqrt(p.fx[i] * p.fx[i] + p.fy[i] * p.fy[i] + p.fz[i] * p.fz[i]);
    return by_id;
  };
  for (const bool restored : {false, true}) {
    const std::vector<double> reference = forces(KernelKind::scalar, restored);
    const double most = *std::max_element(reference.begin(), reference.end());
    ASSERT_GT(most, 1.0);
    for (const KernelKind kind : {KernelKind::packed, KernelKind::simd}) {
      const std::vector<double> f = forces(kind, restored);
      double worst = 0.0;
      for (std::size_t k = 0; k < f.size(); ++k)
        worst = std::max(worst, std::abs(f[k] - reference[k]));
      EXPECT_LE(worst, 1e-9 * most) << to_string(kind) << (restored ? ", restored" : "");
    }
  }
}

TEST(Kernels, DeliverEachPairToBothParticlesInPairOrder) {
  // A plain pass over the pairs with the law itself: the record [F, g/2, (ri - g/2) M, 0] added
  // into i's sum, [-F, g/2, (rj - g/2) M, 0] into j's or written to the pair's slot, sums taking
  // the largest g/2. The scalar kernel is this pass (bitwise); the vector kernels agree to
  // round-off.
  RandomPairs ref(1500, 7);
  ref.mat.assign(ref.mat.size(), 0);
  const PairParams p0 = PairParams::given(2e6, 2e5, 0.5, 0.05, 0.05);
  const ParamTable t{1, &p0, true};
  const double dt = 2e-5;
  std::size_t touching = 0;
  for (std::size_t k = 0; k < ref.pi.size(); ++k) {
    const std::uint32_t i = ref.pi[k], j = ref.pj[k];
    auto sphere = [&](std::uint32_t q) {
      return SphereState<double>{{ref.x[q], ref.y[q], ref.z[q]},
                                 {ref.vx[q], ref.vy[q], ref.vz[q]},
                                 {ref.wx[q], ref.wy[q], ref.wz[q]},
                                 ref.r[q],
                                 ref.im[q]};
    };
    Vec3d shear{ref.sx[k], ref.sy[k], ref.sz[k]};
    const PairOutput<double> o =
        sphere_sphere_contact(sphere(i), sphere(j), params_of(p0), shear, dt);
    ref.sx[k] = shear.x, ref.sy[k] = shear.y, ref.sz[k] = shear.z;
    const double h = o.half_overlap;
    touching += h > 0.0;
    const Vec3d ti = (ref.r[i] - h) * o.moment, tj = (ref.r[j] - h) * o.moment;
    const double for_i[8] = {o.force.x, o.force.y, o.force.z, h, ti.x, ti.y, ti.z, 0.0};
    const double for_j[8] = {-o.force.x, -o.force.y, -o.force.z, h, tj.x, tj.y, tj.z, 0.0};
    auto add = [](double* sum, const double* rec) {
      for (int c = 0; c < 8; ++c) sum[c] = c == 3 ? std::max(sum[c], rec[c]) : sum[c] + rec[c];
    };
    add(&ref.sums[kOutStride * i], for_i);
    if (ref.route[k] == kLocal)
      add(&ref.sums[kOutStride * j], for_j);
    else
      std::copy(for_j, for_j + 8, &ref.out[kOutStride * ref.route[k]]);
    if (h > 0.0) {  // the normal part of the force on i points away from j
      const double along = (ref.x[j] - ref.x[i]) * o.force.x + (ref.y[j] - ref.y[i]) * o.force.y +
                           (ref.z[j] - ref.z[i]) * o.force.z;
      EXPECT_LE(along, 1e-12 * (1.0 + std::sqrt(norm2(o.force)))) << k;
    }
  }
  ASSERT_GT(touching, 100u);
  for (KernelKind kind : {KernelKind::scalar, KernelKind::simd, KernelKind::packed}) {
    SCOPED_TRACE(to_string(kind));
    RandomPairs a(1500, 7);
    a.mat.assign(a.mat.size(), 0);
    pair_forces(kind, a.spheres(), a.pairs(), t, dt, 0, a.pi.size());
    double scale = 0, worst = 0;
    for (auto [u, v] : {std::pair{&ref.sums, &a.sums}, std::pair{&ref.out, &a.out}})
      for (std::size_t c = 0; c < u->size(); ++c) {
        if (kind == KernelKind::scalar) {
          EXPECT_EQ((*u)[c], (*v)[c]) << c;
        }
        scale = std::max(scale, std::abs((*u)[c]));
        worst = std::max(worst, std::abs((*u)[c] - (*v)[c]));
      }
    EXPECT_LE(worst, 1e-12 * scale);
    ASSERT_GT(scale, 1.0);
  }
}

TEST(Kernels, EngineStepAgreesBetweenKernels) {
  auto run = [](KernelKind k) {
    SimulationConfig c;
    c.domain = {{0, 0, 0}, {0.4, 0.4, 0.8}};
    c.time_step = 5e-5;
    c.skin = 0.004;
    c.kernel = k;
    Simulation sim(c);
    sim.set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.1, 0.1));
    sim.add_box_walls(c.domain, true);
    for (const auto& s : test::lattice_spheres(800, c.domain, 0.01, 0.02, 4)) sim.add_sphere(s);
    sim.set_kernel(KernelKind::simd);
    sim.step(1500);  // both runs share the same history up to here
    sim.set_kernel(k);
    sim.step(1);
    return test::state_by_id(sim);
  };
  const auto a = run(KernelKind::scalar);
  for (KernelKind k : {KernelKind::simd, KernelKind::packed}) {
    const auto b = run(k);
    double fscale = 0, worst = 0;
    for (std::size_t i = 0; i < a.size(); i += 15)
      for (int c = 9; c < 12; ++c) {
        fscale = std::max(fscale, std::abs(a[i + c]));
        worst = std::max(worst, std::abs(a[i + c] - b[i + c]));
      }
    EXPECT_LE(worst, 1e-12 * fscale) << to_string(k);
  }
}

TEST(Kernels, NamesRoundTripAndUnknownIsRefused) {
  EXPECT_EQ(kernel_from_string("simd"), KernelKind::simd);
  EXPECT_EQ(kernel_from_string("scalar"), KernelKind::scalar);
  EXPECT_EQ(kernel_from_string("packed"), KernelKind::packed);
  EXPECT_FALSE(kernel_from_string("avx9000").has_value());
}

}  // namespace
}  // namespace dem
