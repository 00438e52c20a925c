// `dem bench`: the like-for-like timing run against the peers (same bed, same model).
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "cases/lib/bench_bed.hpp"
#include "cases/lib/prepare.hpp"
#include "commands.hpp"
#include "engine/checkpoint.hpp"
#include "engine/errors.hpp"
#include "huge_pages.hpp"
#include "kernels/pair_kernels.hpp"

namespace dem::app {

void add_bench_options(CLI::App& cmd, BenchOptions& o) {
  cmd.add_option("--bed", o.bed,
                 "the bed: a checkpoint (dem prepare) or a LAMMPS data file (default: the settled "
                 "benchmark bed, built once)");
  cmd.add_option("--steps", o.steps, "timed steps")->check(CLI::PositiveNumber);
  cmd.add_option("--warmup", o.warmup, "untimed steps first")->check(CLI::NonNegativeNumber);
  cmd.add_option("--threads", o.threads, "worker threads")->check(CLI::PositiveNumber);
  cmd.add_option("--kernel", o.kernel, "contact kernel")
      ->check(CLI::IsMember({"scalar", "simd", "packed"}));
  cmd.add_option(
         "--ordering", o.ordering,
         "particle order: morton (re-sorted at rebuilds), none (the file's order, kept), shuffled "
         "(a random order, kept)")
      ->check(CLI::IsMember({"morton", "none", "shuffled"}));
  cmd.add_option("--sort-every", o.sort_every,
                 "Morton re-sort at every N-th neighbour rebuild (1: each; 0: only the first)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--partial-share", o.partial_share,
                 "partial rebuilds (only the grains that moved a quarter skin searched again) "
                 "while those searched since the last full rebuild are at most this share of the "
                 "grains; 0: every rebuild full")
      ->check(CLI::Range(0.0, 1.0));
  cmd.add_option("--inner-renewal", o.inner_renewal,
                 "at an inner-list re-selection, the grains that drifted more than this share of "
                 "the inner skin get new references (and their rows are selected again)")
      ->check(CLI::Range(0.0, 0.5));
  cmd.add_option("--partial-renewal", o.partial_renewal,
                 "at a partial rebuild, the grains that drifted more than this share of the inner "
                 "skin get new references (with the relisted ones)")
      ->check(CLI::Range(0.0, 0.5));
  cmd.add_option("--fast-grain-steps", o.fast_grain_steps,
                 "grains that would use half the inner skin within this many steps keep all "
                 "their Verlet pairs in the inner list (while at most 2 % of the grains; else "
                 "16 steps, or this many if fewer); the same state either way")
      ->check(CLI::Range(1.0, 1e6));
  cmd.add_option("--pipeline", o.pipeline,
                 "the pair kernel and the gather: 'always' pipelined (each block gathered as soon "
                 "as the kernel has run on the blocks up to it), 'never' (the kernel on every "
                 "block, then the gather), or 'timed' (both timed now and then, the faster kept)")
      ->check(CLI::IsMember({"timed", "always", "never"}));
  cmd.add_flag("--no-pipeline", o.no_pipeline, "the same as --pipeline never");
  cmd.add_option("--slot-stores", o.slot_stores,
                 "the kernel's records for the pairs that cross blocks: 'stream' (streaming "
                 "stores), 'cached' (plain stores) or 'auto' (streamed on two threads or more, "
                 "the default); the same state every way; the JSON gives the way used")
      ->check(CLI::IsMember({"auto", "stream", "cached"}));
  cmd.add_option("--model", o.model,
                 "contact model: peers (the peers' timing model), paper (the paper's literal "
                 "model at its time step rule), lammps-validation (the LAMMPS cross-check's)")
      ->check(CLI::IsMember({"peers", "paper", "lammps-validation"}));
  cmd.add_flag("--rock", o.rock, "push the 0.5 m rock into the bed (kinematic, 31.3 m/s down)");
  cmd.add_option("--rock-speed", o.rock_speed, "rock speed, m/s")->check(CLI::PositiveNumber);
  cmd.add_option("--rock-radius", o.rock_radius, "rock radius, m (mass scales as the peers' rock)")
      ->check(CLI::PositiveNumber);
  cmd.add_flag("--json", o.json, "print one JSON object");
  cmd.add_option("--tile", o.tile, "n x n copies of the bed side by side (size scaling)")
      ->check(CLI::PositiveNumber);
  cmd.add_option("--crop", o.crop, "keep only x, y < crop (m) of the (tiled) bed")
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--inner-skin", o.inner_skin,
                 "inner (pruned) list skin, m (0: skin/20; 0.02: no pruning)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--write-data", o.write_data,
                 "write the bed as a LAMMPS data file (atom_style sphere) and exit");
}

namespace {
// The machine's CPU time so far, as Linux counts it (/proc/stat's first line, in clock ticks):
// all of it and what the hypervisor gave to other guests (steal). Nothing where it cannot be read.
struct CpuTicks {
  unsigned long long total = 0, steal = 0;
};
std::optional<CpuTicks> cpu_ticks() {
  std::ifstream in("/proc/stat");
  std::string cpu;
  unsigned long long v[8] = {};  // user nice system idle iowait irq softirq steal
  if (!(in >> cpu) || cpu != "cpu") return std::nullopt;
  for (auto& x : v)
    if (!(in >> x)) return std::nullopt;
  CpuTicks t;
  for (const auto x : v) t.total += x;
  t.steal = v[7];
  return t;
}
// The share of the machine's CPU time the hypervisor gave elsewhere between a and b (a VM's noisy
// neighbours: a timing taken while it is large is slow for reasons outside the program).
std::optional<double> steal_share(const std::optional<CpuTicks>& a,
                                  const std::optional<CpuTicks>& b) {
  if (!a || !b || b->total <= a->total) return std::nullopt;
  return double(b->steal - a->steal) / double(b->total - a->total);
}

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_maxrss) / 1024.0;
}

// FNV-1a over every grain's id, position, velocity and spin, in id order (the store's order
// changes at rebuilds): two runs end in the same state bitwise exactly when their digests agree,
// so kernels, thread counts and code changes can be compared from the command line.
std::uint64_t state_digest(const Simulation& sim) {
  const ParticleStore& s = sim.particles();
  std::vector<std::uint32_t> by_id(s.size());
  for (std::uint32_t p = 0; p < s.size(); ++p) by_id[p] = p;
  std::sort(by_id.begin(), by_id.end(), [&](auto a, auto b) { return s.id[a] < s.id[b]; });
  std::string bytes;
  bytes.reserve(s.size() * (sizeof(ParticleId) + 9 * sizeof(double)));
  for (const std::uint32_t p : by_id) {
    bytes.append(reinterpret_cast<const char*>(&s.id[p]), sizeof(ParticleId));
    for (const double v :
         {s.x[p], s.y[p], s.z[p], s.vx[p], s.vy[p], s.vz[p], s.wx[p], s.wy[p], s.wz[p]})
      bytes.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  return fnv1a64(bytes);
}
}  // namespace

int run_bench(const BenchOptions& o) {
  DataFile bed = o.bed.empty() ? cases::large_bed() : cases::read_bed(o.bed);
  if (o.tile > 1 || o.crop > 0) bed = cases::tiled_bed(bed, o.tile, o.crop);
  const Ordering ordering = o.ordering == "morton" ? Ordering::morton : Ordering::none;
  const std::optional<KernelKind> kernel = kernel_from_string(o.kernel.c_str());
  if (!kernel)
    throw Error("bench: unknown kernel '" + o.kernel + "' (expected 'scalar', 'simd' or 'packed')");
  const cases::BenchModel model = *cases::bench_model_from_string(o.model);
  auto sim = cases::bed_simulation(bed, o.threads, *kernel, ordering, o.inner_skin, model);
  if (!o.write_data.empty()) {
    write_lammps_data(o.write_data, *sim,
                      "dem bed export (atom_style sphere: id type diameter density x y z)");
    std::printf("wrote %s (%zu spheres)\n", o.write_data.c_str(), sim->particle_count());
    return 0;
  }
  sim->set_sort_every(o.sort_every);
  sim->set_partial_share(o.partial_share);
  sim->set_inner_renewal(o.inner_renewal);
  sim->set_partial_renewal(o.partial_renewal);
  sim->set_fast_grain_steps(o.fast_grain_steps);
  const std::string pipeline = o.no_pipeline ? "never" : o.pipeline;  // (--no-pipeline: never)
  sim->set_pipeline(pipeline == "always"  ? Pipeline::always
                    : pipeline == "never" ? Pipeline::never
                                          : Pipeline::timed);
  sim->set_slot_stores(o.slot_stores == "stream"   ? SlotStores::stream
                       : o.slot_stores == "cached" ? SlotStores::cached
                                                   : SlotStores::automatic);
  if (o.ordering == "shuffled") cases::shuffle_order(*sim);  // a random memory order, then kept
  if (o.rock)
    cases::push_rock(*sim, o.rock_speed, o.rock_radius,
                     model == cases::BenchModel::peers ? 0 : cases::kRock);
  sim->step(std::uint64_t(o.warmup));
  const auto rebuilds0 = sim->rebuilds(), partial0 = sim->partial_rebuilds(),
             relisted0 = sim->grains_relisted(), body0 = sim->body_list_rebuilds(),
             prunes0 = sim->prunes(), pipelined0 = sim->pipelined_passes();
  sim->reset_phase_times();
  const auto ticks0 = cpu_ticks();
  const auto t0 = std::chrono::steady_clock::now();
  sim->step(std::uint64_t(o.steps));
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::optional<double> steal = steal_share(ticks0, cpu_ticks());
  const double ms = 1e3 * wall / o.steps;
  const double pps = double(sim->particle_count()) * o.steps / wall;
  const PhaseTimes& p = sim->phase_times();
  const double cpp = sim->coordination_number();
  const auto rebuilds = sim->rebuilds() - rebuilds0, partial = sim->partial_rebuilds() - partial0,
             relisted = sim->grains_relisted() - relisted0,
             body_rebuilds = sim->body_list_rebuilds() - body0;
  // what the engine ran, not what was asked: the timed steps whose kernel and gather were
  // pipelined
  const std::uint64_t pipelined = sim->pipelined_passes() - pipelined0;
  const double rss_mb = peak_rss_mb();  // before the digest's buffers
  const std::optional<double> huge_mb = huge_pages_resident_mb();
  const std::uint64_t digest = state_digest(*sim);
  char steal_json[32] = "null";  // (JSON's null where /proc/stat cannot be read)
  if (steal) std::snprintf(steal_json, sizeof steal_json, "%.3f", *steal);
  char huge_json[32] = "null";
  if (huge_mb) std::snprintf(huge_json, sizeof huge_json, "%.1f", *huge_mb);
  if (o.json) {
    std::string phases;
    PhaseTimes::each(p, [&](const char* name, double t) {
      char item[64];
      std::snprintf(item, sizeof item, "%s\"%s\": %.4f", phases.empty() ? "" : ", ", name, t);
      phases += item;
    });
    std::printf(
        "{\"ms_per_step\": %.4f, \"particle_steps_per_s\": %.6g, \"contacts_per_particle\": %.4f, "
        "\"rebuilds\": %llu, \"partial_rebuilds\": %llu, \"grains_relisted\": %llu, "
        "\"partial_share\": %g, \"inner_renewal\": %g, \"partial_renewal\": %g, "
        "\"fast_grain_steps\": %g, \"slot_stores\": "
        "\"%s\", \"pipeline\": "
        "\"%s\", "
        "\"pipelined_steps\": "
        "%llu, "
        "\"body_list_rebuilds\": %llu, \"prunes\": %llu, \"candidates\": %zu, \"threads\": %d, "
        "\"model\": \"%s\", \"dt_s\": %.6g, "
        "\"kernel\": \"%s\", \"ordering\": \"%s\", \"sort_every\": %d, "
        "\"particles\": %zu, "
        "\"steps\": %d, \"rock\": %s, \"pairs\": %zu, \"peak_rss_mb\": %.1f, \"simd_width\": %zu, "
        "\"phases_s\": {%s}, \"steal_share\": %s, \"huge_pages\": %s, \"huge_pages_resident_mb\": "
        "%s, \"state_digest\": "
        "\"%016llx\"}\n",
        ms, pps, cpp, (unsigned long long)rebuilds, (unsigned long long)partial,
        (unsigned long long)relisted, o.partial_share, o.inner_renewal, o.partial_renewal,
        o.fast_grain_steps, sim->config().streams_slot_records() ? "stream" : "cached",
        pipeline.c_str(), (unsigned long long)pipelined, (unsigned long long)body_rebuilds,
        (unsigned long long)(sim->prunes() - prunes0), sim->candidate_count(), o.threads,
        o.model.c_str(), sim->config().time_step, o.kernel.c_str(), o.ordering.c_str(),
        o.sort_every, sim->particle_count(), o.steps, o.rock ? "true" : "false", sim->pair_count(),
        rss_mb, simd_width(), phases.c_str(), steal_json,
        huge_pages_asked(std::getenv("GLIBC_TUNABLES")) ? "true" : "false", huge_json,
        (unsigned long long)digest);
    return 0;
  }
  std::printf(
      "bed: %zu spheres, %zu candidate pairs (outer list), %zu evaluated (inner list), %.3f "
      "contacts "
      "per particle%s\n",
      sim->particle_count(), sim->candidate_count(), sim->pair_count(), cpp,
      o.rock ? ", rock pushed in" : "");
  std::printf("model %s, dt %g s\n", o.model.c_str(), sim->config().time_step);
  std::printf(
      "%d steps, %d threads, kernel %s (%zu lanes), ordering %s, inner skin %g m, kernel and "
      "gather: pipeline %s (%llu of %d steps pipelined)\n",
      o.steps, o.threads, o.kernel.c_str(), o.kernel != "scalar" ? simd_width() : std::size_t(1),
      o.ordering.c_str(), sim->config().inner_skin, pipeline.c_str(), (unsigned long long)pipelined,
      o.steps);
  std::printf(
      "  %.3f ms/step   %.4g particle-steps/s   %llu neighbour rebuilds (+ %llu partial), %llu "
      "inner-list selections, %llu body-list rebuilds\n",
      ms, pps, (unsigned long long)rebuilds, (unsigned long long)partial,
      (unsigned long long)(sim->prunes() - prunes0), (unsigned long long)body_rebuilds);
  if (steal)
    std::printf("  CPU time stolen by the hypervisor while timed: %.1f %% of the machine's%s\n",
                100.0 * *steal, *steal > 0.05 ? " (the timing is not the program's alone)" : "");
  std::printf("  peak memory %.1f MB (%.0f bytes per particle)\n", rss_mb,
              rss_mb * 1048576.0 / double(sim->particle_count()));
  std::printf("  final state digest %016llx (FNV-1a of ids, positions, velocities, spins)\n",
              (unsigned long long)digest);
  std::printf("  phase       time (s)   %%step   (busy time; contact phases run concurrently)\n");
  auto row = [&](const char* n, double t) {
    std::printf("  %-10s %9.4f  %6.1f\n", n, t, 100.0 * t / wall);
  };
  row("integrate", p.integrate);
  row("neighbours", p.neighbours);
  row("  rebuild", p.rebuild);
  row("   partial", p.partial_rebuild);
  row("sand-sand", p.sand_sand);
  row("walls", p.walls);
  row("bodies", p.bodies);
  row("gather", p.gather);
  return 0;
}

}  // namespace dem::app
