#pragma once
// The settings of a simulation (domain, time step, skins, damping, threads, kernel, ordering).
#include <cstddef>
#include <cstdint>

#include "box.hpp"
#include "kernels/views.hpp"

namespace dem {

// The particle order set at a rebuild. morton: along the Z curve of the cells (the default);
// none: keep the current order. (Any other order: Simulation::rebuild_in_order.)
enum class Ordering { morton, none };

inline constexpr double kGravity = 9.8;  // m/s^2: the spec's g (the study's v0 = sqrt(2 g H))
// The largest time step allowed, as a fraction of the critical estimate (contact_table.hpp).
inline constexpr double kTimeStepSafety = 0.3;

// How the kernel writes the records of the pairs whose j is in another block (SimulationConfig::
// slot_stores).
enum class SlotStores : std::uint8_t {
  automatic,  // streamed on two threads or more, plain stores on one
  stream,     // streaming stores (AVX-512 builds; plain stores elsewhere)
  cached,     // plain stores
};

// How the pair kernel and the gather share a step (SimulationConfig::pipeline).
enum class Pipeline : std::uint8_t {
  timed,   // both ways timed, alternated (PipelineTrial: 16 passes at the start and every 4,096)
  always,  // pipelined over the blocks
  never,   // the kernel on every block, then the gather (the first pass's tail overlapped)
};
struct SimulationConfig {
  Box domain{{0, 0, 0}, {1, 1, 1}};  // the sand grid covers it; particles outside are clamped in
  Vec3d gravity{0.0, 0.0, -kGravity};
  double time_step = 1e-5;  // s
  double skin = 0.02;       // Verlet skin of the sand pair lists, m
  double inner_skin =
      0.0;  // inner (pruned) list: pairs within this gap, m; 0: skin/20; = skin: no pruning
  double body_skin = 0.1;                     // skin of the large-body candidate lists, m
  double local_damping = 0.0;                 // alpha for sand (translation and rotation)
  double time_step_safety = kTimeStepSafety;  // dt must be <= safety * critical estimate ...
  bool allow_unstable_time_step = false;      // ... unless this is set
  // Instability guard: a run stops when a contact's overlap exceeds this fraction of the grain's
  // radius (every kind: sand-sand, sand-wall, sand-body), or a grain leaves the domain through
  // its floor or sides (the top is open). 1: a grain's centre has reached its partner's surface
  // (two equal grains half into each other, a grain half through a wall or into the rock): no
  // linear contact law is meant to go there. A model whose soft contacts go deeper under load
  // says so in its case (the paper's cases set 1.5: their repeated 50 m impacts reach 1.04,
  // docs/VALIDATION.md).
  double max_overlap_fraction = 1.0;
  bool stop_outside_domain = true;  // false: grains beyond the floor or sides are allowed (clamped)
  int threads = 1;
  KernelKind kernel = KernelKind::packed;
  Ordering ordering = Ordering::morton;
  // Partial rebuilds. When the skin is used up, only the grains that moved more than
  // partial_drift x skin since they were last listed are searched again (the others keep their
  // pairs and their listed position: a pair's gap closes by at most the two drifts, each under
  // half the skin), as long as the grains searched again since the last full rebuild stay within
  // partial_share of all; otherwise the full rebuild, with its Morton re-sort. 0: always full.
  // Physics unchanged: every contact is in the lists either way (only the particle order, and
  // so the round-off, differs where a full rebuild would re-sort). A measurement knob (`dem
  // bench --partial-share`); not in checkpoints.
  double partial_drift = 0.25;
  double partial_share = 0.1;
  // Inner-list re-selections: at a prune (the inner skin used up), only the grains that drifted
  // more than inner_renewal x inner_skin from where they were last selected, and those whose
  // keep-all flag changed, are selected again, with the rows that list them; at a partial
  // rebuild, the grains relisted, those whose flag changed and those that drifted more than
  // partial_renewal x inner_skin (the crept grains nearest the prune's limit, half the inner
  // skin: renewing all above inner_renewal there selected rows in every block at every partial
  // rebuild, renewing none made three times as many prunes; 2026-12-25 in docs/PERFORMANCE.md).
  // The other rows are taken over as they are. Physics unchanged (every contact is in the inner
  // list either way), as long as partial_renewal <= 0.5: a step with a rebuild is not checked
  // for the inner skin, so a partial rebuild must renew every grain beyond half of it (the
  // setter refuses more). Measurement knobs (`dem bench --inner-renewal`, `--partial-renewal`);
  // not in checkpoints.
  double inner_renewal = 0.1;
  double partial_renewal = 0.3;
  // Fast grains keep every Verlet pair of theirs in the inner list and are not watched for the
  // inner skin (their rows need no re-selection): those that would use half the inner skin
  // within fast_grain_steps steps at their speed, while they are at most 2 % of the grains;
  // where more are (a disturbed bed, the rock ploughing in: flagging them all would grow the
  // list more than the re-selections spared), those that would within 16 steps (or
  // fast_grain_steps, if fewer). 64 over 16: the paper's creeping bed is re-selected every ~27
  // steps instead of every ~18 (11 against 17 times in 300 steps) for 0.6 % more pairs, -5 %
  // a step (docs/PERFORMANCE.md, "Fast grains by a 64-step rule"). Physics unchanged (every
  // contact is in the inner list either way). A measurement knob (`dem bench
  // --fast-grain-steps`); not in checkpoints (a restored run takes the default: the same state).
  double fast_grain_steps = 64.0;
  int materials = 1;
  // Particles per task, for every per-particle pass and the pair kernel (a block's task owns
  // its particles' force sums: the summation order, and so the results to round-off, depend on
  // it, never on the thread count).
  std::size_t particle_block = 2048;
  // The pair kernel and the gather pipelined over the particle blocks: each worker gathers its
  // blocks between its kernel blocks, block b as soon as the kernel has run on the blocks with
  // pairs into it (SandPairs::block_reach), its records still in that core's cache; or the
  // kernel on every block, then the gather (a worker with no kernel block left gathering its
  // own ready blocks, so that it does not wait for another's last). engine/parallel.hpp,
  // regions and overlapped. The same operations on the same
  // values either way (the same state bitwise). Which is faster depends on the machine and its load
  // (docs/performance/HISTORY.md: 0.85x to 1.39x), so by default both are timed at the first steps
  // and again now and then, and the faster is kept. Not in checkpoints (`dem bench --pipeline`).
  Pipeline pipeline = Pipeline::timed;
  // The kernel writes the records of the pairs whose j is in another block (one 64-byte line
  // each, scattered) to their slots by streaming stores: no read for ownership of lines that the
  // gather reads once, later. The same values (the same state bitwise). On two threads 5.6 %
  // faster at 1.2M grains and 3.9 % at 77k on the AMD EPYC; on one thread no faster (77k: 5-7 %
  // slower in one run of three rounds, within +-2 % in another; the records would still be in
  // the core's cache when its gather reads them), so `automatic` streams on two threads or more
  // only (docs/PERFORMANCE.md). Not in checkpoints (`dem bench --slot-stores`).
  SlotStores slot_stores = SlotStores::automatic;
  bool streams_slot_records() const {
    return slot_stores == SlotStores::stream ||
           (slot_stores == SlotStores::automatic && threads > 1);
  }
};

}  // namespace dem
