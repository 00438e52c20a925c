#pragma once
// The engine's public API: add spheres, walls and large bodies, step, read forces, observe.
//
// One time step (velocity Verlet, kick-drift-kick), its phases in order (advance_one_step):
//
//   kick_drift ──> neighbours ──> bodies ──> sand_forces_and_kick
//   (v += F dt/2m,  (skin check,   (their     (the bodies' second half kick; then per particle
//    x += v dt)      rebuild)       contacts)  block the sand-sand kernel and the gather: the
//                                              block's sand-wall contacts, the sum per particle
//                                              in a fixed order, gravity, local damping,
//                                              v += F dt/2m; a block gathered as soon as the
//                                              kernel has run on the blocks up to it)
//
// Contact forces use x(t+dt) and v(t+dt/2): the shear increment ks*vt*dt is the exact relative
// tangential displacement of the step. Every sum has a fixed order (the pair list's, per
// particle block: sand_pairs.hpp), so the state is bitwise the same for any thread count.
// Within step(n), each gather block also does the next step's kick_drift for its particles
// while they are in cache (when no observer is due in between): the same state bitwise.
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "box.hpp"
#include "cell_grid.hpp"
#include "contact_table.hpp"
#include "kernels/simd_ops.hpp"
#include "large_bodies.hpp"
#include "particle_store.hpp"
#include "pipeline_trial.hpp"
#include "sand_pairs.hpp"
#include "simulation_config.hpp"
#include "state.hpp"
#include "walls.hpp"

namespace dem {

struct SphereSpec {
  Vec3d position, velocity{}, spin{};
  double radius = 0.0, density = 0.0;
  int material = 0;
};

struct LargeSphereSpec {
  Vec3d position, velocity{}, spin{};
  double radius = 0.0, mass = 0.0;
  int material = 0;
  bool kinematic = false;
  double local_damping = 0.0;
  bool facet_stiffness = false;  // LargeBody::facet_stiffness
};

// A rigid clump of pebbles (PFC's clump). Its mass is given; its centre of mass and inertia are
// the pebbles', each a solid sphere carrying its share of the mass by volume (where pebbles
// overlap, the overlap counts in each: PFC's sum over the pebbles). The body turns about its
// principal axes.
struct ClumpSpec {
  std::vector<Vec3d> centres;  // the pebbles' centres in space, m
  std::vector<double> radii;   // m
  Vec3d velocity{}, spin{};
  double mass = 0.0;
  int material = 0;
  bool kinematic = false;
  double local_damping = 0.0;
  bool facet_stiffness = false;  // LargeBody::facet_stiffness
};

struct PhaseTimes {  // seconds of busy time per phase, summed over steps
  double integrate = 0, neighbours = 0, sand_sand = 0, walls = 0, bodies = 0, gather = 0;
  double rebuild = 0;          // the part of `neighbours` spent rebuilding the lists
  double partial_rebuild = 0;  // the part of `rebuild` spent in partial rebuilds
  // f(name, a's phase, b's phase) for each phase, in the order `dem bench` reports them (its
  // JSON keys): the one list of the phases
  template <class A, class B, class F>
  static void each_pair(A& a, B& b, F&& f) {
    f("integrate", a.integrate, b.integrate), f("neighbours", a.neighbours, b.neighbours);
    f("rebuild", a.rebuild, b.rebuild), f("partial_rebuild", a.partial_rebuild, b.partial_rebuild);
    f("sand_sand", a.sand_sand, b.sand_sand), f("walls", a.walls, b.walls);
    f("bodies", a.bodies, b.bodies), f("gather", a.gather, b.gather);
  }
  template <class Self, class F>
  static void each(Self& t, F&& f) {  // f(name, value)
    each_pair(t, t, [&](const char* name, auto& v, auto&) { f(name, v); });
  }
  PhaseTimes since(const PhaseTimes& before) const {  // the times spent after `before`
    PhaseTimes d = *this;
    each_pair(d, before, [](const char*, double& v, const double& b) { v -= b; });
    return d;
  }
};

struct Energies {  // J
  double kinetic_sand = 0, kinetic_bodies = 0, gravitational = 0, elastic = 0;
  double total() const { return kinetic_sand + kinetic_bodies + gravitational + elastic; }
};

// The energy ledger's account (J, since it was switched on): what the contacts dissipated (their
// dashpots, the spring energy lost to the Coulomb cap and to openings, the elastic energy a clipped
// normal force lets go: contact_dissipation in kernels/contact_law.hpp) and what local damping
// took, sand and bodies. With Energies::total() it makes the energy balance.
struct DissipatedEnergy {
  double contacts = 0, local_damping = 0;
  double total() const { return contacts + local_damping; }
};

struct OverlapDepths {  // the deepest contact of each kind, overlap g over the grain's radius
  double sand_sand = 0, sand_wall = 0, sand_body = 0;
  double deepest() const { return std::max({sand_sand, sand_wall, sand_body}); }
};

struct OverlapSet {  // for checks against brute force: ids, first < second
  std::vector<std::pair<ParticleId, ParticleId>> sand_sand;
  std::vector<std::pair<ParticleId, BodyId>> sand_body;
};

class Simulation {
 public:
  struct Histories;  // contact histories handed to a rebuild (restoring a state)
  explicit Simulation(const SimulationConfig& config);
  // Continues a captured state exactly (threads > 0 overrides the saved thread count, which the
  // results do not depend on). Throws dem::Error if the state is inconsistent.
  explicit Simulation(const SimulationState& state, int threads = 0);
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  // --- set-up
  void set_contact(int material_a, int material_b, const PairParams& p);
  void set_law(const LawPolicy& law);  // the law's edge cases, every pair (the spec's by default)
  ParticleId add_sphere(const SphereSpec& s);
  // Every sand grain's radius times `factor` at its density (mass x factor^3, inertia x
  // factor^5), where it is: PFC's radius expansion. The lists are rebuilt before the next step;
  // the contacts keep their springs; a time step too large for the new sizes is refused then.
  void scale_sand_radii(double factor);
  BodyId add_large_sphere(const LargeSphereSpec& s);
  BodyId add_clump(const ClumpSpec& c);
  void remove_large_body(BodyId id);
  std::size_t add_plane(const Plane& p);  // returns the wall index (a disc: Plane::radius > 0)
  void set_wall_velocity(std::size_t wall, const Vec3d& v);  // a kinematic wall or plate
  void remove_last_wall();
  void add_box_walls(const Box& box, bool open_top, int material = 0);
  void set_threads(int threads);
  void set_kernel(KernelKind k) { config_.kernel = k; }
  void set_time_step(double dt);
  void set_local_damping(double alpha) { config_.local_damping = alpha; }
  void set_max_overlap_fraction(double f) { config_.max_overlap_fraction = f; }
  // Morton re-sorting at the rebuilds the skin triggers: every n-th (1: every one, the default;
  // 0: none after the first). A measurement knob of the benchmark, not part of the configuration
  // (not in checkpoints).
  void set_sort_every(int n) { sort_every_ = n; }
  void set_partial_share(double share);                    // see SimulationConfig::partial_share
  void set_inner_renewal(double share);                    // see SimulationConfig::inner_renewal
  void set_partial_renewal(double share);                  // see SimulationConfig::partial_renewal
  void set_fast_grain_steps(double steps);                 // see SimulationConfig::fast_grain_steps
  void set_pipeline(Pipeline p) { config_.pipeline = p; }  // see SimulationConfig::pipeline
  void set_slot_stores(SlotStores s) { config_.slot_stores = s; }  // (likewise)
  void set_allow_unstable_time_step(bool allow) {
    config_.allow_unstable_time_step = allow;
    step_checked_ = false;
  }
  void set_gravity(const Vec3d& g) {
    config_.gravity = g;
    invalidate_forces();
  }
  void set_contact_table(const ContactTable& t);
  // The energy ledger: off by default (the kernels then compute no energies); on, every step adds
  // what it dissipated to dissipated_energy(), from zero. The forces and the trajectory are the
  // same bitwise either way. Not in checkpoints.
  void set_energy_ledger(bool on);
  const DissipatedEnergy& dissipated_energy() const { return dissipated_; }

  // --- running
  void step(std::uint64_t n = 1);
  void rebuild_now(Ordering ordering);  // forced neighbour rebuild (with this ordering)
  // A forced rebuild into the given memory order: the ids of every particle, each once (tests
  // turn a pair list round; the benchmark measures a random order against the Morton one).
  void rebuild_in_order(const std::vector<ParticleId>& ids);
  using Observer = std::function<void(const Simulation&)>;
  void add_observer(std::uint64_t every, Observer f);
  // Watched steps (an impact's loop). The watcher is called in every step as soon as the large
  // bodies' forces are known, before the sand-sand kernel: the large bodies are then at the
  // step's end (position, velocity, their contact forces by source), as are time() and steps();
  // the sand is not (its forces and second half kick are still to come) and must not be read. Its
  // answer: go on; look (after this step, `look` sees the whole state at its end); stop (the same,
  // then step() returns). The steps it lets go on keep step(n)'s fused kick and drift; the state is
  // bitwise that of step(1) each time. Returns the number of steps taken. The watcher must not
  // change the simulation.
  enum class Watch { go_on, look, stop };
  using Watcher = std::function<Watch(const Simulation&)>;
  std::uint64_t step(std::uint64_t n, const Watcher& watch, const Observer& look);

  // The whole state, for a checkpoint, as it is: taking it changes nothing of this run. A
  // simulation restored from it starts with a full neighbour rebuild (Morton order), so it
  // continues bitwise as this one does after rebuild_now(Ordering::morton); without that, the
  // two differ in round-off only (the summation order of the pair lists). The case layer always
  // continues from the restored state, so a resumed run and an uninterrupted one are the same.
  SimulationState capture_state();

  // --- reading
  const SimulationConfig& config() const { return config_; }
  double time() const { return time_; }
  std::uint64_t steps() const { return steps_; }
  std::uint64_t rebuilds() const { return rebuilds_; }  // full rebuilds (grid search of all)
  std::uint64_t partial_rebuilds() const { return partial_rebuilds_; }  // the moved grains only
  std::uint64_t grains_relisted() const { return grains_relisted_; }    // by partial rebuilds
  std::uint64_t body_list_rebuilds() const { return body_rebuilds_; }
  std::uint64_t prunes() const { return prunes_; }  // inner-list re-selections (no grid search)
  // force passes that ran the pair kernel and the gather pipelined (SimulationConfig::pipeline)
  std::uint64_t pipelined_passes() const { return pipelined_passes_; }
  std::size_t candidate_count() const { return pairs_.candidate_count(); }  // outer list
  std::size_t particle_count() const { return store_.size(); }
  const ParticleStore& particles() const { return store_; }  // indices valid until the next step
  std::size_t index_of(ParticleId id) const;
  Vec3d position(ParticleId id) const { return store_.position(index_of(id)); }
  Vec3d velocity(ParticleId id) const { return store_.velocity(index_of(id)); }
  Vec3d angular_velocity(ParticleId id) const { return store_.angular_velocity(index_of(id)); }
  Vec3d force(ParticleId id) const { return store_.force(index_of(id)); }
  void set_velocity(ParticleId id, const Vec3d& v);
  void set_angular_velocity(ParticleId id, const Vec3d& w);
  const std::vector<LargeBody>& bodies() const { return bodies_; }
  const LargeBody& body(BodyId id) const;
  void set_body_velocity(BodyId id, const Vec3d& v);
  const std::vector<Plane>& walls() const { return planes_; }
  Vec3d wall_force(std::size_t wall) const;  // force of the sand on the wall, last evaluation
  double critical_time_step() const;         // estimate without the safety factor
  double default_time_step() const {         // the step a run takes when none is given
    return kDefaultTimeStepFraction * critical_time_step();
  }
  std::size_t pair_count() const { return pairs_.size(); }
  const SandPairs& pairs() const { return pairs_; }                   // for kernel benchmarks
  const double* packed_kinematics() const { return packed_.data(); }  // for kernel benchmarks
  double cell_size() const { return grid_.cell_size(); }
  std::size_t sand_contacts() const;   // touching sand-sand pairs
  double coordination_number() const;  // mean sand-sand contacts per particle
  Energies energies() const;
  double sand_kinetic_energy() const;  // translation + rotation of the sand only (cheap)
  // The same at the end of the last step, summed in its gather (block by block: the same for
  // any thread count; the last digits differ from sand_kinetic_energy's serial sum): measured in
  // watched steps only (step(n, watch, look)), where a watcher reads the previous step's.
  double gathered_sand_kinetic_energy() const { return gathered_kinetic_; }
  // Mean unbalanced force of the grains (contacts + gravity, undamped) over their mean weight,
  // last force evaluation: the equilibrium measure of a settling bed (PFC's `solve ratio` uses
  // the mean contact force as the scale; the weight is the same for every packing).
  double unbalanced_force_ratio() const;
  OverlapSet overlaps() const;           // touching pairs from the candidate lists
  OverlapDepths overlap_depths() const;  // last force evaluation (what the guard compares)
  const PhaseTimes& phase_times() const { return times_; }
  void reset_phase_times() { times_ = {}; }

 private:
  struct Workers;  // the task arena of the configured number of threads
  void advance_one_step();
  void invalidate_forces() { forces_valid_ = false; }
  void ensure_ready();
  void configure_grid();  // cells for the largest grain, sized against the number of grains
  void check_time_step() const;
  void evaluate_initial_forces();
  void kick_drift();  // the step's first half kick and drift, unless the last gather did them
  void begin_drift();
  void kick_drift_block(std::size_t b, std::size_t p0, std::size_t p1);
  // One batch of it, for the particles from i: force f, torque t, velocity v, spin w (at the
  // whole step) and position x given; the squared drifts since listing into the lane maxima.
  using Batch3 = Vec3<simd::Batch>;
  void drift_batch(std::size_t i, const Batch3& f, const Batch3& t, const Batch3& v,
                   const Batch3& w, const Batch3& x, simd::Batch& drift2, simd::Batch& inner2);
  void store_velocities(std::size_t i, const Batch3& v, const Batch3& w);
  void advance_walls_and_bodies();  // moving walls and large bodies: first half kick, drift
  bool observer_due(std::uint64_t step) const;
  std::uint64_t run_steps(std::uint64_t n, const Watcher* watch, const Observer* look);
  void neighbours();
  void rebuild(Ordering ordering, const Histories* given = nullptr,
               const std::vector<std::uint32_t>* old_of_new_given = nullptr);
  bool rebuild_partially();  // false: too many grains moved (a full rebuild is due)
  std::size_t flag_moved_grains();
  ListedCentres listed_centres() const;
  void validate_restored_state(const SimulationState& st) const;
  void prune();  // re-select the inner pair list from the outer one
  void save_inner_reference();
  // The grains whose inner rows are selected again (renewed_), their reference centres moved to
  // where they are: those whose keep_all flag changed, the others that drifted more than share x
  // inner_skin from theirs (inner_renewal at a prune, partial_renewal at a partial rebuild), and
  // those relisted in the outer list (moved, null at a prune).
  void renew_inner_references(double share, const std::uint8_t* moved);
  InnerSelection inner_selection(bool incremental) const;
  void snapshot_positions(AlignedVector<double>& x, AlignedVector<double>& y,
                          AlignedVector<double>& z) const;
  void rebuild_body_lists();  // the large bodies' candidate lists only (counted)
  void list_bodies();         // ... not counted (within a partial rebuild)
  bool body_lists_stale() const;
  // The pair kernel on one particle block's pairs (the state and list as they were when made).
  struct SandKernel {
    SphereArrays spheres;
    PairArrays list;
    ParamTable table;
    KernelKind kind;
    double dt;
    SandPairs* pairs;
    void operator()(std::size_t p0, std::size_t p1) const;
  };
  SandKernel sand_kernel(double dt);
  void body_contacts(double dt);
  // The bodies' second half kick (and, kicking, the step counted and the watcher asked), then
  // the sand-sand kernel and the gather, pipelined over the blocks or the kernel's pass first
  // (config_.pipeline); drift_next: each block then does the next step's kick and drift
  // (step() fuses them when nothing looks at the state in between).
  void sand_forces_and_kick(bool kick, double dt, bool drift_next);
  [[nodiscard]] bool finish_bodies(bool kick, bool drift_next);  // drift_next, as the watcher
                                                                 // leaves it
  void begin_gather();
  void gather_block(std::size_t blk, bool kick, double dt, bool drift_next);
  void reduce_block(std::size_t blk, std::size_t p0, std::size_t p1, double dt);
  std::size_t integrate_block(std::size_t blk, std::size_t p0, std::size_t p1, bool kick,
                              bool drift_next);
  void end_gather();
  void integrate_bodies_second_half(bool kick);
  SphereArrays sphere_arrays() const;
  ParamTable param_table() const;
  static void kick_spin(LargeBody& b, double half);  // a body's spin kicked by its torque
  // The rolling springs follow the table: the pairs carry them where it resists rolling; where
  // it stops, every contact's are dropped.
  void rolling_changed();
  void notify_observers();
  void check_finite() const;
  void pack_kinematics(std::size_t begin, std::size_t end);  // refresh packed_ for [begin, end)

  SimulationConfig config_;
  ContactTable table_;
  ParticleStore store_;
  std::vector<std::uint32_t> index_of_id_;
  ParticleId next_id_ = 0;
  BodyId next_body_id_ = 0;
  CellGrid grid_;
  SandPairs pairs_;
  WallContacts wall_contacts_;
  BodyContacts body_contacts_;
  BodyPairShear body_pair_shear_;
  std::vector<Plane> planes_;
  std::vector<Vec3d> wall_reaction_;
  std::vector<Vec3d> planes_at_rebuild_;  // wall positions at the last rebuild (moving walls)
  std::vector<LargeBody> bodies_;
  AlignedVector<double> packed_;  // per particle [x y z r | v 1/m | w 0] for the packed kernel
  AlignedVector<double> ref_x_, ref_y_, ref_z_;  // where each grain was last listed
  std::vector<double> block_drift2_;             // max squared drift per particle block
  static constexpr std::size_t kNone = ~std::size_t(0);
  std::vector<Vec3d> body_wall_reaction_;     // force of the large bodies on each wall
  std::vector<Vec3d> block_wall_reaction_;    // per gather block x wall: force of its sand
  std::vector<double> block_wall_seconds_;    // per gather block: time in the sand-wall law
  std::vector<double> block_gather_seconds_;  // per gather block: its time, walls included
  std::vector<double> block_drift_seconds_;   // per gather block: the fused kick and drift
  std::vector<double> block_kernel_seconds_;  // per block: the pair kernel's
  bool fuse_drift_ = false;  // this step's gather does the next step's kick and drift ...
  bool drift_done_ = false;  // ... and so the next step's kick_drift has only the bodies to do
  const Watcher* watcher_ = nullptr;  // step(n, watch, look): called in each step (finish_bodies)
  Watch watch_reply_ = Watch::go_on;  // its answer in this step
  std::vector<std::size_t> block_first_bad_;  // per block: first non-finite particle, or kNone
  std::vector<std::size_t> block_first_out_;  // ... first grain out of the domain, or kNone
  std::vector<std::pair<double, std::size_t>> block_max_overlap_;  // largest overlap / radius
  std::vector<DeepestOverlap> block_deepest_wall_;  // ... of the block's sand-wall contacts
  DeepestOverlap deepest_body_;                     // ... of the sand-body contacts
  std::vector<double> block_kinetic_;  // per gather block: the sand's kinetic energy (watched)
  double gathered_kinetic_ = 0.0;
  bool energy_ledger_ = false;
  DissipatedEnergy dissipated_;
  double bodies_dissipated_ = 0.0;  // the body-wall and body-body contacts', last evaluation
  std::vector<double> block_contact_dissipated_, block_damping_dissipated_;
  std::vector<double> block_inner_drift2_;  // ... since the last inner-list selection
  AlignedVector<double> inner_ref_x_, inner_ref_y_, inner_ref_z_;
  double inner_drift_ = 0.0;
  // Pruning pays while re-selections are rare. The interval between the re-selections that the
  // inner skin asks for (counted also while pruning is off) switches it: off below 4 steps,
  // back on at 16 or more. Depends on the state only, so on no thread count.
  bool pruning_active_ = true;
  // Particles that keep all their Verlet pairs in the inner list: fast ones
  // (SimulationConfig::fast_grain_steps) and those in a large body's candidate list. Pairs of two
  // others are pruned and only those others are watched for the inner skin: exact, and pruning
  // stays useful while a few grains fly.
  AlignedVector<std::uint8_t> keep_all_, keep_all_before_;  // now; at the last selection
  AlignedVector<std::uint8_t> renewed_;
  void flag_fast_particles();            // keep_all_ anew (the old flags into keep_all_before_)
  std::vector<std::size_t> block_fast_;  // flag_fast_particles: per block, grains above the limit
  std::uint64_t steps_since_selection_ = 0;
  // rebuild scratch, kept across rebuilds: fresh pages cost ~14 us each on the target VMs
  std::vector<std::uint32_t> new_of_old_, old_of_new_;
  std::vector<CarriedShear> pair_history_;
  AlignedVector<double> scratch_d_;
  AlignedVector<std::uint16_t> scratch_m_;
  AlignedVector<ParticleId> scratch_i_;
  double sand_drift_ = 0.0;  // max drift since the last rebuild, m
  // partial rebuilds: which grains moved more than partial_drift x skin (per grain), the
  // count per block and the largest drift of the others; grains searched again since the
  // last full rebuild
  AlignedVector<std::uint8_t> moved_;
  std::vector<std::uint32_t> moved_list_;  // the moved grains, ascending (the grid's rebin)
  std::vector<std::size_t> block_moved_;
  std::vector<double> block_still2_;
  std::size_t searched_since_full_ = 0;
  double max_sand_radius_ = 0.0;
  // The one material every grain has (the pair kernel's one entry of the table), or none:
  static constexpr int kNoGrains = -1, kMixedGrains = -2;
  int sand_material_ = kNoGrains;
  void note_sand_material(int material) {
    sand_material_ =
        sand_material_ == kNoGrains || sand_material_ == material ? material : kMixedGrains;
  }
  bool lists_valid_ = false, forces_valid_ = false, step_checked_ = false;
  int sort_every_ = 1;  // set_sort_every
  double time_ = 0.0;
  std::uint64_t steps_ = 0, rebuilds_ = 0, partial_rebuilds_ = 0, body_rebuilds_ = 0, prunes_ = 0;
  std::uint64_t pipelined_passes_ = 0;  // (a diagnostic: not in the captured state)
  PipelineTrial pipeline_trial_;        // Pipeline::timed: the two ways' times, the choice
  std::uint64_t grains_relisted_ = 0;
  PhaseTimes times_;
  std::vector<std::pair<std::uint64_t, Observer>> observers_;
  std::unique_ptr<Workers> workers_;
};

}  // namespace dem
