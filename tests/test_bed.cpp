// A settled bed: statics (the walls carry its weight) and determinism (thread count).
#include <gtest/gtest.h>
#include <oneapi/tbb/global_control.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>

#include "cases/lib/bed.hpp"
#include "engine/simulation.hpp"
#include "support.hpp"

namespace dem {
namespace {

constexpr double kRmin = 0.01, kRmax = 0.02;

SimulationConfig bed_config(int threads) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {0.4, 0.4, 0.8}};
  c.time_step = 5e-5;  // lightest grain: contact time ~ pi sqrt(m*/kn) = 2.1e-3 s, 40+ steps
  c.skin = 0.004;
  c.threads = threads;
  c.particle_block = 128;  // many blocks even in a small bed
  return c;
}

void fill_bed(Simulation& sim, std::size_t n, std::uint32_t seed) {
  sim.set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2));
  sim.add_box_walls(sim.config().domain, true);
  for (const auto& s : test::lattice_spheres(n, sim.config().domain, kRmin, kRmax, seed))
    sim.add_sphere(s);
}

TEST(SettledBed, WallsCarryTheWeight) {
  Simulation sim(bed_config(2));
  fill_bed(sim, 1000, 3);
  // Strong local damping until the bed is at rest, then none. Grains still shift now and then
  // after 3 s, and the bed may keep creeping at ~1e-8 J per grain (~1e-4 m/s; local damping acts
  // on forces, not on a steady creep): whether it gets below 1e-8 J by 6 s is a matter of the
  // trajectory's last bits, so "at rest" here is below 5e-8 J per grain.
  const double settle_time = cases::settle(sim, 6.0, 1e-8, 0.5, 200);
  ASSERT_LT(sim.energies().kinetic_sand, 5e-8 * double(sim.particle_count()))
      << "not at rest after " << settle_time << " s";
  sim.step(200);  // the reaction of an undamped bed
  double weight = 0;
  for (std::size_t i = 0; i < sim.particle_count(); ++i) weight += 9.8 * sim.particles().mass(i);
  Vec3d carried{};
  for (std::size_t w = 0; w < sim.walls().size(); ++w) carried += sim.wall_force(w);
  std::printf(
      "walls carry %.5f of the weight (%zu spheres, coordination %.2f, at rest after %.2f s)\n",
      -carried.z / weight, sim.particle_count(), sim.coordination_number(), settle_time);
  EXPECT_NEAR(-carried.z / weight, 1.0, 0.005) << "kinetic energy " << sim.energies().kinetic_sand;
  EXPECT_NEAR(carried.x / weight, 0.0, 1e-3);
  EXPECT_GT(sim.coordination_number(), 3.0);
}

TEST(Determinism, OneAndTwoThreadsBitwiseIdentical) {
  auto run = [](int threads, KernelKind kernel) {
    Simulation sim(bed_config(threads));
    sim.set_kernel(kernel);
    fill_bed(sim, 1200, 9);
    sim.set_local_damping(0.5);
    sim.step(10000);  // fall and pile up
    sim.set_local_damping(0.05);
    sim.step(1000);
    EXPECT_GT(sim.sand_contacts(), 400u);  // piled up: in contact (about 500)
    return test::state_by_id(sim);
  };
  for (KernelKind k : {KernelKind::packed, KernelKind::simd, KernelKind::scalar}) {
    const auto one = run(1, k), two = run(2, k);
    ASSERT_EQ(one.size(), two.size());
    std::size_t differing = 0;
    for (std::size_t i = 0; i < one.size(); ++i) differing += one[i] != two[i];
    EXPECT_EQ(differing, 0u) << to_string(k);
  }
}

TEST(Determinism, ThreadCountsOneToSevenBitwiseIdentical) {
  // A rock falling into a piling bed (every contact kind), 1, 2, 3, 4 and 7 threads: each block
  // owns its sums, every sum has a fixed order, so the thread count changes nothing.
  // (TBB allows no more threads than cores unless told: here 7 really run, on any machine)
  const tbb::global_control allow(tbb::global_control::max_allowed_parallelism, 8);
  auto run = [](int threads) {
    Simulation sim(bed_config(threads));
    fill_bed(sim, 800, 11);
    sim.set_local_damping(0.5);
    sim.step(4000);
    double top = 0.0;
    for (std::size_t i = 0; i < sim.particle_count(); ++i)
      top = std::max(top, sim.particles().z[i] + sim.particles().radius[i]);
    const BodyId rock =
        sim.add_large_sphere({{0.2, 0.2, top + 0.061}, {0.0, 0.0, -2.0}, {}, 0.06, 50.0, 0});
    sim.set_local_damping(0.05);
    int touched = 0;
    sim.add_observer(50, [&](const Simulation& s) { touched += s.body(rock).sand_contacts; });
    sim.step(2000);
    EXPECT_GT(touched, 0);
    std::vector<double> state = test::state_by_id(sim);
    const Vec3d b = sim.body(rock).position, v = sim.body(rock).velocity;
    state.insert(state.end(), {b.x, b.y, b.z, v.x, v.y, v.z});
    return state;
  };
  const auto one = run(1);
  for (const int threads : {2, 3, 4, 7}) EXPECT_EQ(one, run(threads)) << threads << " threads";
}

TEST(SettledBed, ARestingRockIsCarriedWithItsWeight) {
  // A rock set on a settled bed comes to rest: the contact force on it is its weight.
  Simulation sim(bed_config(2));
  fill_bed(sim, 1000, 3);
  cases::settle(sim, 6.0, 1e-8, 0.5, 200);
  double top = 0.0;
  for (std::size_t i = 0; i < sim.particle_count(); ++i)
    top = std::max(top, sim.particles().z[i] + sim.particles().radius[i]);
  const double M = 2.0, R = 0.05;
  const BodyId rock = sim.add_large_sphere({{0.2, 0.2, top + R + 0.002}, {}, {}, R, M, 0});
  sim.set_local_damping(0.5);
  sim.step(40000);  // 2 s: down, settled (the rock undamped: its contacts' damping settles it)
  // The sand's force on the rock over 0.1 s more (the mean over the bed's last tremble)
  double sum = 0.0, fastest = 0.0;
  int n = 0;
  sim.add_observer(1, [&](const Simulation& s) {
    sum += s.body(rock).contact_force.z, ++n;
    fastest = std::max(fastest, std::abs(s.body(rock).velocity.z));
  });
  sim.step(2000);
  const LargeBody& b = sim.body(rock);
  EXPECT_GT(b.sand_contacts, 2);
  EXPECT_LT(fastest, 1e-3);
  EXPECT_NEAR(sum / n, M * 9.8, 1e-3 * M * 9.8);
  // (on this bed the rock may end up leaning on the floor through a gap: the resultant is the
  // sand's and the walls' forces, each reported apart)
  EXPECT_GT(b.sand_force.z, 0.9 * M * 9.8);
  EXPECT_EQ(b.contact_force.z, b.sand_force.z + b.wall_force.z + b.body_force.z);
}

TEST(Determinism, StepsTakenOneByOneOrTogetherAreBitwiseIdentical) {
  // step(n) fuses each step's gather with the next step's kick and drift (unless an observer is
  // due in between): the same operations, so the same state as n calls of step(1), with a
  // falling large body and contacts forming on the way.
  auto run = [](int how) {
    Simulation sim(bed_config(2));
    fill_bed(sim, 400, 4);
    const BodyId body =
        sim.add_large_sphere({{0.2, 0.2, 0.6}, {0.0, 0.0, -2.0}, {}, 0.06, 50.0, 0});
    sim.set_local_damping(0.3);
    int seen = 0;
    if (how == 2) sim.add_observer(7, [&](const Simulation&) { ++seen; });
    if (how == 1)
      for (int k = 0; k < 3000; ++k) sim.step(1);
    else
      sim.step(3000);
    if (how == 2) {
      EXPECT_EQ(seen, 3000 / 7);
    }
    std::vector<double> state = test::state_by_id(sim);
    const Vec3d b = sim.body(body).position, v = sim.body(body).velocity;
    state.insert(state.end(), {b.x, b.y, b.z, v.x, v.y, v.z});
    return state;
  };
  const auto together = run(0);
  EXPECT_EQ(together, run(1));
  EXPECT_EQ(together, run(2));
}

TEST(Determinism, SameRunTwiceWithOrderingOff) {
  auto run = [] {
    SimulationConfig c = bed_config(2);
    c.ordering = Ordering::none;
    Simulation sim(c);
    fill_bed(sim, 400, 2);
    sim.step(300);
    return test::state_by_id(sim);
  };
  EXPECT_EQ(run(), run());
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

TEST(InnerList, PruningChangesNothingBitwise) {
  // The inner (pruned) list holds every contact, so running with it or with the outer list
  // alone (inner_skin = skin) gives the same state, bit for bit, while far fewer pairs are
  // evaluated.
  auto run = [](double inner_skin, std::size_t* evaluated, std::uint64_t* prunes) {
    SimulationConfig c = bed_config(2);
    c.inner_skin = inner_skin;
    Simulation sim(c);
    fill_bed(sim, 1200, 5);
    sim.set_local_damping(0.5);
    sim.step(6000);
    sim.set_local_damping(0.02);
    sim.step(600);
    *evaluated = sim.pair_count();
    *prunes = sim.prunes();
    return test::state_by_id(sim);
  };
  std::size_t pruned_pairs = 0, full_pairs = 0;
  std::uint64_t prunes = 0, no_prunes = 0;
  const auto pruned = run(0.001, &pruned_pairs, &prunes);
  const auto full = run(0.004, &full_pairs, &no_prunes);
  EXPECT_EQ(pruned, full);
  EXPECT_LT(pruned_pairs, full_pairs);
  EXPECT_GT(prunes, 0u);
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

TEST(Gather, EveryPairReachesBothParticlesOnce) {
  // A pair whose j is in i's particle block is summed in the kernel (kLocal); any other has one
  // slot among j's, each particle's slots in pair order, owned by it and holding nothing else.
  // Folding adds a particle's slots to its sum, in order.
  Simulation sim(bed_config(2));
  fill_bed(sim, 600, 11);
  sim.set_local_damping(0.5);
  sim.step(8000);  // fallen and in contact, lists rebuilt and re-selected on the way
  const SandPairs& P = sim.pairs();
  const ParticleStore& s = sim.particles();
  const std::size_t n = s.size(), block = sim.config().particle_block;
  ASSERT_EQ(P.block(), block);
  std::vector<std::size_t> next(n);
  for (std::size_t p = 0; p < n; ++p) next[p] = P.slot_begin(p);
  std::size_t routed = 0;
  P.for_each_pair([&](std::size_t k) {
    const std::size_t i = P.i[k], j = P.j[k];
    if (i / block == j / block) {
      EXPECT_EQ(P.route(k), kLocal) << k;
      return;
    }
    EXPECT_EQ(P.route(k), next[j]) << k;
    EXPECT_EQ(P.slot_owner(next[j]++), j) << k;
    ++routed;
  });
  // The step's records (its sums, folded, and its slots) as the input of a fold of a copy.
  SandPairs folded = P;
  folded.fold_slots(0, n);
  std::size_t with_pairs = 0;
  for (std::size_t p = 0; p < n; ++p) {
    EXPECT_EQ(next[p], P.slot_begin(p + 1)) << p;  // the slots hold nothing else
    std::array<double, kOutStride> want;
    std::copy(P.sum_record(p), P.sum_record(p) + kOutStride, want.begin());
    for (std::size_t q = P.slot_begin(p); q < P.slot_begin(p + 1); ++q)
      for (std::size_t c = 0; c < kOutStride; ++c)
        want[c] = c == 3 ? std::max(want[c], P.slot_record(q)[c]) : want[c] + P.slot_record(q)[c];
    for (std::size_t c = 0; c < kOutStride; ++c)  // the same additions in the same order
      EXPECT_EQ(folded.sum_record(p)[c], want[c]) << p << " " << c;
    with_pairs += want[3] > 0.0;
  }
  EXPECT_EQ(P.slot_count(), routed);
  EXPECT_GT(routed, P.size() / 20);  // blocks of 128: many pairs cross a block boundary
  EXPECT_GT(with_pairs, n / 4);      // grains in contact, not an empty list
}

TEST(Gather, BlockSizeChangesOnlyTheRoundOff) {
  // Blocks of 64 (most pairs cross a block boundary: slots) and of 4096 (one block: every pair
  // summed in the kernel) give the same motion to round-off: no pair lost or counted twice.
  auto run = [](std::size_t block) {
    SimulationConfig c = bed_config(2);
    c.particle_block = block;
    Simulation sim(c);
    fill_bed(sim, 600, 5);
    sim.set_local_damping(0.5);
    sim.step(8000);  // fallen and in contact
    return test::state_by_id(sim);
  };
  const auto a = run(64), b = run(4096);
  ASSERT_EQ(a.size(), b.size());
  double vscale = 0, worst = 0;
  for (std::size_t i = 0; i < a.size(); i += 15)
    for (int c = 3; c < 6; ++c) {  // velocities
      vscale = std::max(vscale, std::abs(a[i + c]));
      worst = std::max(worst, std::abs(a[i + c] - b[i + c]));
    }
  ASSERT_GT(vscale, 0.1);
  EXPECT_LE(worst, 1e-9 * vscale);
  EXPECT_GT(worst, 0.0);  // the sums were added in another order: not the same run twice
}

}  // namespace
}  // namespace dem

namespace dem {
namespace {

// A piled bed with a large sphere dropped into it: contacts of every kind, with shear history,
// and many partial rebuilds (partial_share 1: partial whenever the grains searched again since
// the last full rebuild are fewer than all). Returns the state and the body's, and the rebuilds
// while the body falls.
std::vector<double> rock_into_bed(SimulationConfig c, std::uint64_t* full, std::uint64_t* partial,
                                  std::uint64_t* pipelined = nullptr,
                                  std::uint64_t* prunes = nullptr) {
  Simulation sim(c);
  fill_bed(sim, 1200, 5);
  sim.set_local_damping(0.5);
  sim.step(10000);  // fallen and piled up
  sim.set_local_damping(0.02);
  double top = 0.0;
  for (std::size_t p = 0; p < sim.particle_count(); ++p)
    top = std::max(top, sim.particles().z[p] + sim.particles().radius[p]);
  const BodyId rock = sim.add_large_sphere(
      {{0.2, 0.2, top + 0.065}, {0.2, 0.0, -1.0}, {}, 0.06, 0.5, 0, false, 0.0});
  const std::uint64_t full0 = sim.rebuilds(), partial0 = sim.partial_rebuilds(),
                      pipelined0 = sim.pipelined_passes(), prunes0 = sim.prunes();
  sim.step(1500);
  *full = sim.rebuilds() - full0, *partial = sim.partial_rebuilds() - partial0;
  if (pipelined != nullptr) *pipelined = sim.pipelined_passes() - pipelined0;
  if (prunes != nullptr) *prunes = sim.prunes() - prunes0;
  std::vector<double> state = test::state_by_id(sim);
  const LargeBody& b = sim.body(rock);
  for (const Vec3d& q : {b.position, b.velocity, b.spin})
    state.insert(state.end(), {q.x, q.y, q.z});
  EXPECT_GT(sim.sand_contacts(), 400u);
  EXPECT_LT(b.position.z, top);  // into the bed
  return state;
}

TEST(PartialRebuild, ChangesNothingBitwiseInTheSameOrder) {
  // A partial rebuild searches only the grains that moved a quarter skin; the lists still hold
  // every contact (and every spring), so with the particle order kept (no Morton re-sort, which
  // a full rebuild would do) the run is the one full rebuilds give, bit for bit, with fewer
  // grid searches of the whole bed.
  SimulationConfig c = bed_config(2);
  c.ordering = Ordering::none;
  std::uint64_t full_only = 0, none = 0, full = 0, partial = 0;
  c.partial_share = 0.0;
  const auto reference = rock_into_bed(c, &full_only, &none);
  c.partial_share = 1.0;
  const auto with_partial = rock_into_bed(c, &full, &partial);
  std::printf("rock falling: %llu full rebuilds; with partial ones: %llu full + %llu partial\n",
              (unsigned long long)full_only, (unsigned long long)full, (unsigned long long)partial);
  EXPECT_EQ(none, 0u);
  EXPECT_GT(partial, 10u);
  EXPECT_LT(full, full_only);
  ASSERT_EQ(reference.size(), with_partial.size());
  std::size_t differing = 0;
  for (std::size_t k = 0; k < reference.size(); ++k) differing += reference[k] != with_partial[k];
  EXPECT_EQ(differing, 0u);
}

TEST(PartialRebuild, RenewalAtAPartialRebuildChangesNothingBitwise) {
  // Which crept grains a partial rebuild gives new inner references (partial_renewal: those
  // beyond this share of the inner skin) changes which rows are selected again and how often
  // the inner list is pruned, never a contact: the same state bit for bit.
  SimulationConfig c = bed_config(2);
  c.partial_share = 1.0;  // (every rebuild a partial one: many of them)
  std::uint64_t full = 0, partial = 0, prunes_none = 0, prunes_all = 0, prunes = 0;
  c.partial_renewal = 0.5;  // only those beyond the prune's limit (half the inner skin)
  const auto none = rock_into_bed(c, &full, &partial, nullptr, &prunes_none);
  EXPECT_GT(partial, 10u);
  c.partial_renewal = 0.0;  // every grain that moved at all
  const auto all = rock_into_bed(c, &full, &partial, nullptr, &prunes_all);
  c.partial_renewal = 0.3;  // the default
  const auto some = rock_into_bed(c, &full, &partial, nullptr, &prunes);
  std::printf("prunes: %llu renewing none, %llu renewing all, %llu by default\n",
              (unsigned long long)prunes_none, (unsigned long long)prunes_all,
              (unsigned long long)prunes);
  EXPECT_LT(prunes_all, prunes_none);  // (the knob does something)
  ASSERT_EQ(none.size(), all.size());
  ASSERT_EQ(none.size(), some.size());
  std::size_t differing = 0;
  for (std::size_t k = 0; k < none.size(); ++k)
    differing += (none[k] != all[k]) + (none[k] != some[k]);
  EXPECT_EQ(differing, 0u);
  Simulation sim(bed_config(1));
  EXPECT_THROW(sim.set_partial_renewal(0.6), Error);
  EXPECT_THROW(sim.set_partial_renewal(-0.1), Error);
}

TEST(Determinism, PipelinedGatherChangesNothingBitwise) {
  // The kernel and the gather pipelined over the blocks (each block gathered once the kernel has
  // run on the blocks with pairs into it) and overlapped (the kernel's pass first, its tail
  // beside the first gathers) against the plain passes on one thread, every kernel block before
  // any gather: the same operations on the same values, so the same state bit for bit, for any
  // thread count (a rock into a piled bed: every contact kind, full and partial rebuilds).
  const tbb::global_control allow(tbb::global_control::max_allowed_parallelism, 8);
  std::uint64_t full = 0, partial = 0, pipelined = 0;
  SimulationConfig c = bed_config(1);
  c.pipeline = Pipeline::never;
  const auto phase_by_phase = rock_into_bed(c, &full, &partial, &pipelined);
  EXPECT_GT(partial, 0u);
  EXPECT_EQ(pipelined, 0u);
  for (const int threads : {2, 3}) {  // overlapped
    c.threads = threads;
    EXPECT_EQ(phase_by_phase, rock_into_bed(c, &full, &partial, &pipelined))
        << threads << " threads, the kernel's pass first";
  }
  // (the 1,500 steps and the one force pass the rock's arrival asks for before them)
  c.pipeline = Pipeline::always;
  for (const int threads : {1, 2, 3}) {
    c.threads = threads;
    EXPECT_EQ(phase_by_phase, rock_into_bed(c, &full, &partial, &pipelined))
        << threads << " threads";
    EXPECT_EQ(pipelined, 1501u) << "every pass pipelined (else this compares the same path)";
  }
  // timed: the two ways alternated at the first 16 passes (its trial), then the faster
  c.pipeline = Pipeline::timed;
  c.threads = 2;
  EXPECT_EQ(phase_by_phase, rock_into_bed(c, &full, &partial, &pipelined));
  Simulation fresh(c);
  fill_bed(fresh, 1200, 5);
  fresh.step(15);  // the first force pass and 15 steps: the trial, every other pass pipelined
  EXPECT_EQ(fresh.pipelined_passes(), 8u);
}

TEST(Determinism, StreamedSlotRecordsChangeNothingBitwise) {
  // The records of the pairs that cross blocks written to their slots by streaming stores (the
  // default) or plain ones: the same values, so the same state bit for bit, pipelined or not,
  // for any thread count.
  const tbb::global_control allow(tbb::global_control::max_allowed_parallelism, 8);
  std::uint64_t full = 0, partial = 0, pipelined = 0;
  SimulationConfig c = bed_config(2);
  c.pipeline = Pipeline::never;
  c.slot_stores = SlotStores::cached;
  const auto cached = rock_into_bed(c, &full, &partial, &pipelined);
  EXPECT_GT(partial, 0u);
  c.slot_stores = SlotStores::stream;
  for (const Pipeline way : {Pipeline::never, Pipeline::always})
    for (const int threads : {1, 2, 3}) {
      c.pipeline = way, c.threads = threads;
      EXPECT_EQ(cached, rock_into_bed(c, &full, &partial, &pipelined))
          << threads << " threads, pipelined " << (way == Pipeline::always);
    }
  // the gathering kernel streams through the same delivery (and the same fence)
  c.kernel = KernelKind::simd, c.threads = 2, c.pipeline = Pipeline::always;
  EXPECT_EQ(cached, rock_into_bed(c, &full, &partial, &pipelined)) << "simd kernel";
}

TEST(SlotStores, AutomaticStreamsOnTwoThreadsOrMore) {
  // (on one thread the records are still in the core's cache when its gather reads them)
  SimulationConfig c;
  for (const int threads : {1, 2, 3}) {
    c.threads = threads;
    c.slot_stores = SlotStores::automatic;
    EXPECT_EQ(c.streams_slot_records(), threads > 1) << threads << " threads";
    c.slot_stores = SlotStores::stream;
    EXPECT_TRUE(c.streams_slot_records()) << threads << " threads";
    c.slot_stores = SlotStores::cached;
    EXPECT_FALSE(c.streams_slot_records()) << threads << " threads";
  }
}

TEST(Determinism, FastGrainFlagsChangeNothingBitwise) {
  // Which grains count as fast (they keep every Verlet pair in the inner list and are not
  // watched for the inner skin) changes the inner list and how often it is re-selected, never a
  // contact: the same state bit for bit, for any thread count. No gravity, 1,000 grains in a
  // cubic pack between walls, each pressed on its neighbours, and a few more thrown at it at
  // 0.1 m/s: while they bounce off it (they stay above 0.05 m/s), fast by the 64-step rule
  // (above 0.031 m/s) as long as they are at most 2 % of the grains, never by the 16-step one
  // (0.125 m/s).
  const tbb::global_control allow(tbb::global_control::max_allowed_parallelism, 8);
  auto run = [](double steps, int threads, int thrown, std::uint64_t* prunes) {
    SimulationConfig c = bed_config(threads);
    c.gravity = {0.0, 0.0, 0.0};
    c.domain = {{0.09, 0.09, 0.09}, {0.29, 0.29, 0.40}};  // the pack's walls, room above
    c.fast_grain_steps = steps;
    Simulation sim(c);
    sim.set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2));
    sim.add_box_walls(c.domain, true);
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> radius(0.010001, 0.010003);
    for (int k = 0; k < 1000; ++k) {  // pitch 0.02 m: each grain overlaps six others by ~4 um
      SphereSpec g;
      g.radius = radius(rng), g.density = 2650.0;
      const int row = k / 10 % 10, layer = k / 100;  // (a 10 x 10 x 10 lattice)
      g.position = {0.1 + 0.02 * (k % 10), 0.1 + 0.02 * row, 0.1 + 0.02 * layer};
      sim.add_sphere(g);
    }
    for (int k = 0; k < thrown; ++k) {  // thrown at the pack from 2 mm above it: they bounce back
      SphereSpec g;
      g.radius = 0.0095, g.density = 2650.0;
      const int row = k / 10;
      g.position = {0.1 + 0.02 * (k % 10), 0.1 + 0.02 * row, 0.302};
      g.velocity = {0.001 * (k % 3), 0.0, -0.1};
      sim.add_sphere(g);
    }
    sim.step(1500);
    *prunes = sim.prunes();
    EXPECT_GT(sim.sand_contacts(), 1000u);
    return test::state_by_id(sim);
  };
  std::uint64_t at16 = 0, prunes = 0;
  const auto reference = run(16.0, 2, 5, &at16);  // five thrown: 0.5 % of the grains
  for (const int threads : {1, 2, 3}) {
    EXPECT_EQ(reference, run(64.0, threads, 5, &prunes)) << threads << " threads";
    EXPECT_LT(prunes, at16) << "the thrown grains flagged: fewer re-selections";
  }
  std::printf("five thrown: %llu re-selections at 16 steps, %llu at 64\n", (unsigned long long)at16,
              (unsigned long long)prunes);
  EXPECT_EQ(reference, run(1.0, 2, 5, &prunes)) << "no grain flagged";
  // thirty thrown (3 %): too many for the 64-step rule, which falls back to the 16-step one
  std::uint64_t many16 = 0;
  const auto many = run(16.0, 2, 30, &many16);
  EXPECT_EQ(many, run(64.0, 2, 30, &prunes));
  EXPECT_EQ(prunes, many16) << "the same flags, so the same re-selections";
  EXPECT_GT(many16, 0u);
  SimulationConfig bad = bed_config(1);
  bad.fast_grain_steps = 0.0;  // a speed limit of infinity: refused, named
  try {
    Simulation refused(bad);
    ADD_FAILURE() << "fast_grain_steps = 0 accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("fast_grain_steps"), std::string::npos) << e.what();
  }
}

TEST(PartialRebuild, GrainsThrownAtTheWallsBounceAsWithFullRebuilds) {
  // No gravity, grains at rest away from the walls, and the one nearest each of five walls
  // thrown at it: only partial rebuilds list them against the walls (the grains thrown are few),
  // and each bounces as with full rebuilds, bit for bit (particle order kept).
  auto run = [](double share, std::uint64_t* partial) {
    SimulationConfig c = bed_config(2);
    c.ordering = Ordering::none;
    c.gravity = {0.0, 0.0, 0.0};
    c.partial_share = share;
    Simulation sim(c);
    sim.set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5, 0.2, 0.2));
    sim.add_box_walls(c.domain, true);
    for (const auto& s :
         test::lattice_spheres(400, {{0.05, 0.05, 0.05}, {0.35, 0.35, 0.8}}, kRmin, kRmax, 6))
      sim.add_sphere(s);
    const Vec3d towards[5] = {{0, 0, -1}, {-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}};
    std::vector<ParticleId> thrown;
    for (const Vec3d& d : towards) {  // the grain nearest the wall the direction d points at
      std::size_t best = 0;
      for (std::size_t p = 1; p < sim.particle_count(); ++p)
        if (dot(sim.particles().position(p), d) > dot(sim.particles().position(best), d)) best = p;
      thrown.push_back(sim.particles().id[best]);
      sim.set_velocity(thrown.back(), 1.5 * d);
    }
    std::vector<double> back(thrown.size(), 0.0);  // the fastest each came back from its wall
    sim.add_observer(10, [&](const Simulation& s) {
      for (std::size_t k = 0; k < thrown.size(); ++k)
        back[k] = std::max(back[k], -dot(s.velocity(thrown[k]), towards[k]));
    });
    sim.step(3000);  // the farthest wall is 0.13 m away
    *partial = sim.partial_rebuilds();
    for (std::size_t k = 0; k < thrown.size(); ++k)
      EXPECT_GT(back[k], 0.5) << "grain " << thrown[k] << " did not bounce";
    return test::state_by_id(sim);
  };
  std::uint64_t none = 0, partial = 0;
  const auto reference = run(0.0, &none);
  const auto with_partial = run(1.0, &partial);
  EXPECT_EQ(none, 0u);
  EXPECT_GT(partial, 10u);
  EXPECT_EQ(reference, with_partial);
}

TEST(PartialRebuild, OneAndTwoThreadsBitwiseIdentical) {
  // With the Morton order (re-sorted at the full rebuilds only) and partial rebuilds between.
  std::uint64_t full1 = 0, partial1 = 0, full2 = 0, partial2 = 0;
  SimulationConfig c = bed_config(1);
  c.partial_share = 1.0;
  const auto one = rock_into_bed(c, &full1, &partial1);
  c.threads = 2;
  const auto two = rock_into_bed(c, &full2, &partial2);
  EXPECT_GT(partial1, 10u);
  EXPECT_EQ(partial1, partial2);
  EXPECT_EQ(full1, full2);
  EXPECT_EQ(one, two);
}

}  // namespace
}  // namespace dem
