// Google Benchmark: the contact kernel (scalar vs SIMD), the neighbour rebuild, and whole steps
// of the 76,801-sphere bed (1 and 2 threads, with and without the 0.5 m rock pushed in; each
// contact model of `dem bench --model`).
#include <benchmark/benchmark.h>
#include <malloc.h>
#include <oneapi/tbb/task_arena.h>

#include <random>

#include "cases/lib/bench_bed.hpp"
#include "cases/lib/prepare.hpp"
#include "engine/parallel.hpp"
#include "kernels/pair_kernels.hpp"

namespace dem::cases {
namespace {

void BM_PairKernel(benchmark::State& state) {
  const auto kind = KernelKind(state.range(0));
  auto sim = bed_simulation(large_bed(), 1, kind);
  sim->step(1);  // lists built, state real
  // One evaluation of every pair of the bed per iteration, single thread, kernel only.
  const ParticleStore& s = sim->particles();
  SphereArrays a{s.x.data(),  s.y.data(),      s.z.data(),        s.vx.data(),
                 s.vy.data(), s.vz.data(),     s.wx.data(),       s.wy.data(),
                 s.wz.data(), s.radius.data(), s.inv_mass.data(), s.material.data()};
  a.packed = sim->packed_kinematics();
  SandPairs& pairs = const_cast<SandPairs&>(sim->pairs());
  const PairArrays p = pairs.arrays();
  const PairParams table[1] = {peer_timing_model()};
  const ParamTable t{1, table, true};
  // With a second argument, the same on that many threads (kernel-alone thread scaling: no
  // walls, no gather, nothing else sharing the threads). One task per particle block, as in
  // the engine: each clears and sums its own particles.
  const int threads = state.range(1) > 0 ? int(state.range(1)) : 1;
  tbb::task_arena arena(threads);
  auto block = [&](std::size_t, std::size_t p0, std::size_t p1) {
    pairs.clear_sums(p0, p1);
    const std::size_t b = p0 / pairs.block();  // (a block's pairs: its room's slack left out)
    pair_forces(kind, a, p, t, 0.0, pairs.block_begin(b), pairs.block_end(b));
  };
  for (auto _ : state) {  // NOLINT(clang-analyzer-deadcode.DeadStores): benchmark idiom
    arena.execute([&] { for_blocks(s.size(), pairs.block(), block); });
    benchmark::ClobberMemory();
  }
  state.counters["pairs_per_s"] =
      benchmark::Counter(double(p.count), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["contacts_per_s"] = benchmark::Counter(
      double(sim->sand_contacts()), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(to_string(kind));
}
BENCHMARK(BM_PairKernel)
    ->ArgNames({"kernel", "threads"})
    ->Args({int(KernelKind::scalar), 1})
    ->Args({int(KernelKind::simd), 1})
    ->Args({int(KernelKind::packed), 1})
    ->Args({int(KernelKind::packed), 2})
    ->Unit(benchmark::kMillisecond);

void BM_Rebuild(benchmark::State& state) {
  auto sim = bed_simulation(large_bed(), int(state.range(0)), KernelKind::simd);
  sim->step(1);
  for (auto _ : state) /* NOLINT(clang-analyzer-deadcode.DeadStores) */
    sim->rebuild_now(Ordering::morton);
  state.counters["particles_per_s"] = benchmark::Counter(
      double(sim->particle_count()), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Rebuild)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

// args: threads, rock (0/1), kernel, unordered (0: Morton order; 1: shuffled once, never re-sorted)
void BM_Step(benchmark::State& state) {
  const int threads = int(state.range(0));
  const bool rock = state.range(1) != 0;
  const auto kind = KernelKind(state.range(2));
  const auto ordering = state.range(3) == 0 ? Ordering::morton : Ordering::none;
  auto sim = bed_simulation(large_bed(), threads, kind, ordering);
  if (ordering == Ordering::none) {  // shuffle once so "no ordering" means a random memory order
    shuffle_order(*sim);
  }
  if (rock) push_rock(*sim, 31.3);
  sim->step(20);  // warm: lists built, caches hot
  const auto rebuilds0 = sim->rebuilds();
  sim->reset_phase_times();
  for (auto _ : state) /* NOLINT(clang-analyzer-deadcode.DeadStores) */
    sim->step(1);
  const double n = double(sim->particle_count());
  state.counters["particle_steps_per_s"] =
      benchmark::Counter(n, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["rebuilds"] = double(sim->rebuilds() - rebuilds0);
  state.counters["contacts_per_particle"] = sim->coordination_number();
  state.SetLabel(std::string(to_string(kind)) + (rock ? " +rock" : "") +
                 (ordering == Ordering::none ? " unordered" : ""));
}
BENCHMARK(BM_Step)
    ->ArgNames({"threads", "rock", "kernel", "unordered"})
    ->Args({1, 0, int(KernelKind::packed), 0})
    ->Args({2, 0, int(KernelKind::packed), 0})
    ->Args({1, 1, int(KernelKind::packed), 0})
    ->Args({2, 1, int(KernelKind::packed), 0})
    ->Args({2, 0, int(KernelKind::simd), 0})
    ->Args({2, 0, int(KernelKind::scalar), 0})
    ->Args({2, 0, int(KernelKind::packed), 1})
    ->Iterations(300)
    ->Unit(benchmark::kMillisecond);

// args: model (BenchModel), threads, rock (0/1): whole steps of each contact model (`dem bench
// --model`), the packed kernel, Morton order.
void BM_StepModel(benchmark::State& state) {
  const auto model = BenchModel(state.range(0));
  const int threads = int(state.range(1));
  const bool rock = state.range(2) != 0;
  auto sim = bed_simulation(large_bed(), threads, KernelKind::packed, Ordering::morton, 0.0, model);
  if (rock) push_rock(*sim, 31.3, 0.5, model == BenchModel::peers ? 0 : kRock);
  sim->step(20);
  for (auto _ : state) /* NOLINT(clang-analyzer-deadcode.DeadStores) */
    sim->step(1);
  state.counters["particle_steps_per_s"] = benchmark::Counter(
      double(sim->particle_count()), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["dt_s"] = sim->config().time_step;
  state.SetLabel(std::string(to_string(model)) + (rock ? " +rock" : ""));
}
BENCHMARK(BM_StepModel)
    ->ArgNames({"model", "threads", "rock"})
    ->ArgsProduct({{int(BenchModel::peers), int(BenchModel::paper),
                    int(BenchModel::lammps_validation)},
                   {1, 2},
                   {0, 1}})
    ->Iterations(200)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace dem::cases

int main(int argc, char** argv) {
  mallopt(M_MMAP_THRESHOLD, 32 << 20);  // keep freed memory: fresh pages are expensive on the VMs
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
