#include "simulation.hpp"

#include <oneapi/tbb/flow_graph.h>
#include <oneapi/tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <mutex>
#include <numeric>
#include <random>
#include <sstream>

#include "kernels/kinematics.hpp"
#include "kernels/pair_kernels.hpp"
#include "kernels/transpose.hpp"
#include "parallel.hpp"

namespace dem {

namespace {
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}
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
}  // namespace

struct Simulation::Histories {
  const std::vector<CarriedShear>& pairs;
  const std::vector<WallShear>& walls;
  const std::vector<BodyShear>& bodies;
};

namespace {
// Histories given in the current indices, through a re-ordering (identity for a captured state).
void map_histories(const Simulation::Histories& h, const std::vector<std::uint32_t>& new_of_old,
                   std::vector<CarriedShear>& pairs, std::vector<WallShear>& walls,
                   std::vector<BodyShear>& bodies) {
  pairs.clear();
  for (const CarriedShear& c : h.pairs) {
    const std::uint32_t a = new_of_old[c.a], b = new_of_old[c.b];
    pairs.push_back(a < b ? CarriedShear{a, b, c.sx, c.sy, c.sz}
                          : CarriedShear{b, a, -c.sx, -c.sy, -c.sz});
  }
  walls = h.walls;
  for (WallShear& w : walls) w.particle = new_of_old[w.particle];
  std::sort(walls.begin(), walls.end(), [](const WallShear& a, const WallShear& b) {
    return a.particle != b.particle ? a.particle < b.particle : a.wall < b.wall;
  });
  bodies = h.bodies;
  for (BodyShear& b : bodies) b.sand = new_of_old[b.sand];
  std::sort(bodies.begin(), bodies.end(), [](const BodyShear& a, const BodyShear& b) {
    return a.sand != b.sand ? a.sand < b.sand : a.body < b.body;
  });
}
}  // namespace

// ---------------------------------------------------------------------------------------------
// The task graph of one step.
struct Simulation::Graph {
  using Node = tbb::flow::continue_node<tbb::flow::continue_msg>;
  explicit Graph(int threads) : arena(threads) {}
  tbb::task_arena arena;
  std::unique_ptr<tbb::flow::graph> g;
  std::unique_ptr<tbb::flow::broadcast_node<tbb::flow::continue_msg>> start;
  std::vector<std::unique_ptr<Node>> nodes;
  std::mutex error_mutex;
  std::exception_ptr error;

  template <class F>
  Node& node(F&& body) {
    nodes.push_back(std::make_unique<Node>(*g, [this, body](const tbb::flow::continue_msg&) {
      try {
        body();
      } catch (...) {
        std::lock_guard lock(error_mutex);
        if (!error) error = std::current_exception();
      }
    }));
    return *nodes.back();
  }
};

Simulation::Simulation(const SimulationConfig& config) : config_(config), table_(config.materials) {
  if (!(config_.skin > 0.0)) throw Error("simulation: skin must be positive");
  if (config_.inner_skin == 0.0) config_.inner_skin = 0.05 * config_.skin;
  if (!(config_.inner_skin > 0.0 && config_.inner_skin <= config_.skin))
    throw Error("simulation: inner_skin must be in (0, skin] (0 picks skin/20)");
  set_inner_renewal(config_.inner_renewal);
  if (!(config_.body_skin > 0.0)) throw Error("simulation: body_skin must be positive");
  if (!(config_.time_step > 0.0)) throw Error("simulation: time step must be positive");
  if (config_.threads < 1) throw Error("simulation: threads must be at least 1");
  const Vec3d e = config_.domain.extent();
  if (!(e.x > 0 && e.y > 0 && e.z > 0)) throw Error("simulation: the domain box has no volume");
  config_.particle_block = std::max<std::size_t>(64, config_.particle_block);
  set_threads(config_.threads);
}

Simulation::~Simulation() = default;

// ---------------------------------------------------------------------------------------------
// State capture and restore (checkpoints)

SimulationState Simulation::capture_state() {
  ensure_ready();
  graph_->arena.execute([&] { rebuild(config_.ordering); });
  SimulationState st;
  st.config = config_;
  st.table = table_;
  st.store = store_;
  st.next_particle_id = next_id_;
  st.next_body_id = next_body_id_;
  st.planes = planes_;
  st.wall_reaction = wall_reaction_;
  st.bodies = bodies_;
  st.body_pair_shear.assign(body_pair_shear_.begin(), body_pair_shear_.end());
  pairs_.carry_history({}, st.pair_history);
  st.wall_history = wall_contacts_.carry_history({});
  st.body_history = body_contacts_.carry_history({}, bodies_);
  st.time = time_;
  st.steps = steps_;
  st.rebuilds = rebuilds_;
  st.body_list_rebuilds = body_rebuilds_;
  st.prunes = prunes_;
  st.pruning_active = pruning_active_;
  st.steps_since_selection = steps_since_selection_;
  return st;
}

void Simulation::validate_restored_state(const SimulationState& st) const {
  const ParticleStore& s = st.store;
  const std::size_t n = s.size();
  auto bad = [](const std::string& what) { throw Error("state: " + what); };
  bool sizes_ok = true;
  const_cast<ParticleStore&>(s).for_each_field([&](const auto& a) { sizes_ok &= a.size() == n; });
  if (!sizes_ok) bad("the particle arrays differ in length");
  if (st.table.materials() != st.config.materials)
    bad("the contact table does not match the number of materials");
  if (st.next_particle_id != n) bad("the next particle id does not match the particle count");
  std::vector<char> seen(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (s.id[i] >= st.next_particle_id || seen[s.id[i]])
      bad("particle " + std::to_string(i) + " has an invalid or repeated id");
    seen[s.id[i]] = 1;
    if (!(s.radius[i] > 0.0) || !(s.inv_mass[i] > 0.0) || !(s.inv_inertia[i] > 0.0))
      bad("particle id " + std::to_string(s.id[i]) + " has a non-positive radius or mass");
    if (s.material[i] >= st.config.materials)
      bad("particle id " + std::to_string(s.id[i]) + " has an unknown material");
  }
  for (const Plane& p : st.planes)
    if (p.material < 0 || p.material >= st.config.materials || !(norm2(p.normal) > 0.0))
      bad("a wall has an unknown material or a zero normal");
  if (st.wall_reaction.size() != st.planes.size()) bad("wall reactions do not match the walls");
  for (const LargeBody& b : st.bodies) {
    if (b.id >= st.next_body_id) bad("a large body has an invalid id");
    if (!(b.radius > 0.0) || !(b.mass > 0.0) || !(b.inertia > 0.0))
      bad("large body " + std::to_string(b.id) + " has a non-positive radius or mass");
    if (b.material < 0 || b.material >= st.config.materials)
      bad("large body " + std::to_string(b.id) + " has an unknown material");
    if (b.wall_shear.size() != st.planes.size())
      bad("large body " + std::to_string(b.id) + " has a wall history of the wrong size");
  }
  for (const auto& c : st.pair_history)
    if (!(c.a < c.b && c.b < n)) bad("a sand-sand history entry names a particle out of range");
  for (const auto& w : st.wall_history)
    if (!(w.particle < n && w.wall < st.planes.size()))
      bad("a sand-wall history entry is out of range");
  for (std::size_t k = 1; k < st.bodies.size(); ++k)
    if (!(st.bodies[k - 1].id < st.bodies[k].id)) bad("the large bodies are not in id order");
  for (const auto& b : st.body_history)
    if (!(b.sand < n && std::any_of(st.bodies.begin(), st.bodies.end(),
                                    [&](const LargeBody& l) { return l.id == b.body; })))
      bad("a sand-body history entry is out of range");
  if (!(st.time >= 0.0)) bad("negative time");
}

Simulation::Simulation(const SimulationState& st, int threads)
    : Simulation([&] {
        SimulationConfig c = st.config;
        if (threads > 0) c.threads = threads;
        return c;
      }()) {
  validate_restored_state(st);
  table_ = st.table;
  store_ = st.store;
  next_id_ = st.next_particle_id;
  next_body_id_ = st.next_body_id;
  index_of_id_.assign(next_id_, std::uint32_t(~0u));
  for (std::size_t i = 0; i < store_.size(); ++i) index_of_id_[store_.id[i]] = std::uint32_t(i);
  planes_ = st.planes;
  wall_reaction_ = st.wall_reaction;
  bodies_ = st.bodies;
  body_pair_shear_ = BodyPairShear(st.body_pair_shear.begin(), st.body_pair_shear.end());
  for (std::size_t i = 0; i < store_.size(); ++i)
    max_sand_radius_ = std::max(max_sand_radius_, store_.radius[i]);
  if (max_sand_radius_ > 0.0) configure_grid();
  snapshot_positions(ref_x_, ref_y_, ref_z_);
  time_ = st.time;
  steps_ = st.steps;
  pruning_active_ = st.pruning_active;
  steps_since_selection_ = st.steps_since_selection;
  check_time_step();
  step_checked_ = true;
  const Histories h{st.pair_history, st.wall_history, st.body_history};
  graph_->arena.execute([&] {
    rebuild(config_.ordering == Ordering::morton ? Ordering::morton : Ordering::none, &h);
  });
  rebuilds_ = st.rebuilds;
  body_rebuilds_ = st.body_list_rebuilds;
  prunes_ = st.prunes;
  forces_valid_ = true;  // the forces of the captured evaluation travel with the state
}

void Simulation::set_threads(int threads) {
  if (threads < 1) throw Error("simulation: threads must be at least 1");
  config_.threads = threads;
  graph_ = std::make_unique<Graph>(threads);
  Graph& G = *graph_;
  G.arena.execute([&] {
    G.g = std::make_unique<tbb::flow::graph>();
    G.start = std::make_unique<tbb::flow::broadcast_node<tbb::flow::continue_msg>>(*G.g);
    auto& kick_drift = G.node([this] { this->kick_drift(); });
    auto& neighbours = G.node([this] { this->neighbours(); });
    auto& bodies = G.node([this] { this->body_contacts(config_.time_step); });
    tbb::flow::make_edge(*G.start, kick_drift);
    tbb::flow::make_edge(kick_drift, neighbours);
    tbb::flow::make_edge(neighbours, bodies);
    auto& sand_sand = G.node([this] { this->sand_sand(config_.time_step); });
    auto& gather = G.node([this] { this->gather_kick(true, config_.time_step, fuse_drift_); });
    tbb::flow::make_edge(neighbours, sand_sand);
    tbb::flow::make_edge(sand_sand, gather);
    tbb::flow::make_edge(bodies, gather);
  });
}

// ---------------------------------------------------------------------------------------------
// Set-up

void Simulation::set_contact(int a, int b, const PairParams& p) {
  table_.set(a, b, p);
  step_checked_ = false;
  invalidate_forces();
}

void Simulation::set_contact_table(const ContactTable& t) {
  table_ = t;
  step_checked_ = false;
  invalidate_forces();
}

ParticleId Simulation::add_sphere(const SphereSpec& s) {
  if (!(s.radius > 0.0)) throw Error("add_sphere: radius must be positive");
  if (!(s.density > 0.0)) throw Error("add_sphere: density must be positive");
  if (s.material < 0 || s.material >= table_.materials())
    throw Error("add_sphere: unknown material index");
  if (!(std::isfinite(s.position.x) && std::isfinite(s.position.y) && std::isfinite(s.position.z)))
    throw Error("add_sphere: position is not finite");
  const double mass = s.density * 4.0 / 3.0 * M_PI * s.radius * s.radius * s.radius;
  const ParticleId id = next_id_++;
  store_.for_each_field([](auto& a) { a.emplace_back(); });
  const std::size_t i = store_.size() - 1;
  store_.x[i] = s.position.x, store_.y[i] = s.position.y, store_.z[i] = s.position.z;
  store_.vx[i] = s.velocity.x, store_.vy[i] = s.velocity.y, store_.vz[i] = s.velocity.z;
  store_.wx[i] = s.spin.x, store_.wy[i] = s.spin.y, store_.wz[i] = s.spin.z;
  store_.radius[i] = s.radius;
  store_.inv_mass[i] = 1.0 / mass;
  store_.inv_inertia[i] = 1.0 / (0.4 * mass * s.radius * s.radius);
  store_.material[i] = std::uint16_t(s.material);
  store_.id[i] = id;
  index_of_id_.push_back(std::uint32_t(i));
  ref_x_.push_back(s.position.x), ref_y_.push_back(s.position.y), ref_z_.push_back(s.position.z);
  if (s.radius > max_sand_radius_) {
    max_sand_radius_ = s.radius;
    grid_.clear();  // configured for the largest grain when the run starts (ensure_ready)
  }
  lists_valid_ = false;
  step_checked_ = false;
  invalidate_forces();
  return id;
}

BodyId Simulation::add_large_sphere(const LargeSphereSpec& s) {
  if (!(s.radius > 0.0)) throw Error("add_large_sphere: radius must be positive");
  if (!(s.mass > 0.0)) throw Error("add_large_sphere: mass must be positive");
  if (s.material < 0 || s.material >= table_.materials())
    throw Error("add_large_sphere: unknown material index");
  LargeBody b;
  b.id = next_body_id_++;
  b.position = s.position, b.velocity = s.velocity, b.spin = s.spin;
  b.radius = s.radius, b.mass = s.mass, b.inertia = 0.4 * s.mass * s.radius * s.radius;
  b.material = s.material, b.kinematic = s.kinematic, b.local_damping = s.local_damping;
  b.facet_stiffness = s.facet_stiffness;
  b.wall_shear.assign(planes_.size(), Vec3d{});
  bodies_.push_back(b);
  lists_valid_ = false;
  step_checked_ = false;
  invalidate_forces();
  return b.id;
}

void Simulation::remove_large_body(BodyId id) {
  const auto it =
      std::find_if(bodies_.begin(), bodies_.end(), [&](const LargeBody& b) { return b.id == id; });
  if (it == bodies_.end()) throw Error("remove_large_body: no body with id " + std::to_string(id));
  body_contacts_.remove_body(std::uint32_t(it - bodies_.begin()));  // the others' springs stay
  bodies_.erase(it);
  for (auto p = body_pair_shear_.begin(); p != body_pair_shear_.end();)
    p = (p->first.first == id || p->first.second == id) ? body_pair_shear_.erase(p) : std::next(p);
  lists_valid_ = false;
  invalidate_forces();
}

std::size_t Simulation::add_plane(const Plane& p) {
  const double len = std::sqrt(norm2(p.normal));
  if (!(len > 0.0)) throw Error("add_plane: the normal has zero length");
  if (!(p.radius >= 0.0)) throw Error("add_plane: a disc radius must not be negative");
  if (p.material < 0 || p.material >= table_.materials())
    throw Error("add_plane: unknown material index");
  Plane q = p;
  q.normal = (1.0 / len) * p.normal;
  planes_.push_back(q);
  wall_reaction_.assign(planes_.size(), Vec3d{});
  for (auto& b : bodies_) b.wall_shear.resize(planes_.size());
  lists_valid_ = false;
  step_checked_ = false;
  invalidate_forces();
  return planes_.size() - 1;
}

void Simulation::add_box_walls(const Box& box, bool open_top, int material) {
  for (const Plane& p : box_walls(box, open_top, material)) add_plane(p);
}

void Simulation::set_time_step(double dt) {
  if (!(dt > 0.0)) throw Error("set_time_step: the time step must be positive");
  config_.time_step = dt;
  step_checked_ = false;
}

void Simulation::add_observer(std::uint64_t every, Observer f) {
  if (every == 0) throw Error("add_observer: interval must be at least one step");
  observers_.emplace_back(every, std::move(f));
}

std::size_t Simulation::index_of(ParticleId id) const {
  if (id >= index_of_id_.size() || index_of_id_[id] == ~std::uint32_t(0))
    throw Error("no particle with id " + std::to_string(id));
  return index_of_id_[id];
}

void Simulation::set_velocity(ParticleId id, const Vec3d& v) {
  const std::size_t i = index_of(id);
  store_.vx[i] = v.x, store_.vy[i] = v.y, store_.vz[i] = v.z;
  invalidate_forces();
}

void Simulation::set_angular_velocity(ParticleId id, const Vec3d& w) {
  const std::size_t i = index_of(id);
  store_.wx[i] = w.x, store_.wy[i] = w.y, store_.wz[i] = w.z;
  invalidate_forces();
}

const LargeBody& Simulation::body(BodyId id) const {
  for (const auto& b : bodies_)
    if (b.id == id) return b;
  throw Error("no large body with id " + std::to_string(id));
}

void Simulation::set_body_velocity(BodyId id, const Vec3d& v) {
  for (auto& b : bodies_)
    if (b.id == id) {
      b.velocity = v;
      invalidate_forces();
      return;
    }
  throw Error("no large body with id " + std::to_string(id));
}

void Simulation::set_wall_velocity(std::size_t wall, const Vec3d& v) {
  if (wall >= planes_.size()) throw Error("set_wall_velocity: no wall " + std::to_string(wall));
  planes_[wall].velocity = v;
  invalidate_forces();
}

void Simulation::remove_last_wall() {
  if (planes_.empty()) throw Error("remove_last_wall: there are no walls");
  planes_.pop_back();
  wall_reaction_.pop_back();
  for (auto& b : bodies_) b.wall_shear.resize(planes_.size());
  lists_valid_ = false;
  invalidate_forces();
}

Vec3d Simulation::wall_force(std::size_t wall) const {
  if (wall >= wall_reaction_.size()) throw Error("wall_force: no wall " + std::to_string(wall));
  return wall_reaction_[wall];
}

// ---------------------------------------------------------------------------------------------
// Time-step estimate (contact_table.hpp): the lightest, stiffest contact of any sphere.

double Simulation::critical_time_step() const {
  double best = INFINITY;
  for (std::size_t i = 0; i < store_.size(); ++i)
    best = std::min(best, dem::critical_time_step(
                              store_.mass(i),
                              stiffest_contact(table_, store_.material[i], store_.radius[i])));
  for (const auto& b : bodies_)
    if (!b.kinematic)
      best = std::min(best, dem::critical_time_step(
                                b.mass, stiffest_contact(table_, b.material, b.radius)));
  return best;
}

void Simulation::check_time_step() const {
  const double crit = critical_time_step();
  const double allowed = config_.time_step_safety * crit;
  if (config_.time_step > allowed && !config_.allow_unstable_time_step) {
    std::ostringstream m;
    m << "time step " << config_.time_step
      << " s is above the stability limit: the critical estimate is " << crit
      << " s (sqrt(m/k) of the lightest, stiffest contact) and the safety factor "
      << config_.time_step_safety << " allows at most " << allowed
      << " s; lower the time step, soften the contacts, or force it (allow_unstable_time_step)";
    throw Error(m.str());
  }
}

// ---------------------------------------------------------------------------------------------
// Running

void Simulation::ensure_ready() {
  if (store_.size() == 0 && bodies_.empty())
    throw Error("simulation: nothing to simulate (no particles)");
  if (!step_checked_) {
    check_time_step();
    step_checked_ = true;
  }
  if (store_.size() > 0 && max_sand_radius_ > 0.0 && grid_.cells() == 0) configure_grid();
  graph_->arena.execute([&] {
    if (!lists_valid_) rebuild(config_.ordering);
    if (!forces_valid_) evaluate_initial_forces();
  });
}

void Simulation::configure_grid() {
  // At most 64 cells per grain (a settled bed has about one per 4 grains; a tall or wide empty
  // domain a few times more), and never fewer than 2^22 allowed.
  const double max_cells = std::max(4194304.0, 64.0 * double(store_.size()));
  grid_.configure(config_.domain, 2.0 * max_sand_radius_ + config_.skin, max_cells);
}

void Simulation::pack_kinematics(std::size_t begin, std::size_t end) {
  const ParticleStore& s = store_;
  for (std::size_t i = begin; i < end; ++i) {
    double* k = packed_.data() + kPackedStride * i;
    k[0] = s.x[i], k[1] = s.y[i], k[2] = s.z[i], k[3] = s.radius[i];
    k[4] = s.vx[i], k[5] = s.vy[i], k[6] = s.vz[i], k[7] = s.inv_mass[i];
    k[8] = s.wx[i], k[9] = s.wy[i], k[10] = s.wz[i], k[11] = 0.0;
  }
}

void Simulation::evaluate_initial_forces() {
  // Forces at the current state without advancing the shear springs (dt = 0).
  packed_.resize(kPackedStride * store_.size());
  for_blocks(store_.size(), config_.particle_block,
             [&](std::size_t, std::size_t b, std::size_t e) { pack_kinematics(b, e); });
  body_contacts(0.0);
  sand_sand(0.0);
  gather_kick(false, 0.0, false);
  forces_valid_ = true;
}

void Simulation::step(std::uint64_t n) {
  run_steps(n, nullptr, nullptr);
}

std::uint64_t Simulation::step(std::uint64_t n, const Watcher& watch, const Observer& look) {
  return run_steps(n, &watch, &look);
}

std::uint64_t Simulation::run_steps(std::uint64_t n, const Watcher* watch, const Observer* look) {
  ensure_ready();
  drift_done_ = false;  // the only reset needed: the last step of a call never fuses
  struct WatchScope {   // the watcher is this call's only
    const Watcher*& slot;
    ~WatchScope() { slot = nullptr; }
  } scope{watcher_ = watch};
  for (std::uint64_t s = 0; s < n; ++s) {
    Graph& G = *graph_;
    // The next step's kick and drift fused into this step's gather, block by block, when no one
    // looks at the state in between (no observer due, not the last step, the watcher going on):
    // the same operations on the same values, so the same state bitwise; one pass over the
    // particles fewer.
    fuse_drift_ = s + 1 < n && !observer_due(steps_ + 1);
    watch_reply_ = Watch::go_on;
    G.arena.execute([&] {
      G.start->try_put(tbb::flow::continue_msg());
      G.g->wait_for_all();
    });
    drift_done_ = fuse_drift_;  // (the watcher may have turned it off)
    if (G.error) {
      std::exception_ptr e = G.error;
      G.error = nullptr;
      lists_valid_ = forces_valid_ = false;
      std::rethrow_exception(e);
    }
    check_finite();  // (after a fused step that fails, the sand is the next drift ahead)
    notify_observers();
    if (watch_reply_ != Watch::go_on) {
      (*look)(*this);
      if (watch_reply_ == Watch::stop) return s + 1;
    }
  }
  return n;
}

bool Simulation::observer_due(std::uint64_t step) const {
  for (const auto& [every, f] : observers_)
    if (step % every == 0) return true;
  return false;
}

void Simulation::rebuild_now(Ordering ordering) {
  ensure_ready();
  graph_->arena.execute([&] { rebuild(ordering); });
}

void Simulation::notify_observers() {
  for (auto& [every, f] : observers_)
    if (steps_ % every == 0) f(*this);
}

void Simulation::check_finite() const {
  // The gather of every block records its first particle with a non-finite position, velocity
  // or spin; the first of the blocks (in index order) is reported.
  for (const std::size_t i : block_first_bad_) {
    if (i != kNone) {
      std::ostringstream m;
      m << "unstable: at step " << steps_ << " (t = " << time_ << " s) particle id " << store_.id[i]
        << " has a non-finite position or velocity; likely cause: the time step is too large for "
           "the "
           "contact stiffness (critical estimate "
        << critical_time_step() << " s, step " << config_.time_step
        << " s) or particles were created overlapping";
      throw Error(m.str());
    }
  }
  const auto cause = [&] {
    std::ostringstream m;
    m << "; likely cause: the time step is too large for the contact stiffness (critical estimate "
      << critical_time_step() << " s, step " << config_.time_step
      << " s), a contact too soft for the load, or particles created overlapping";
    return m.str();
  };
  for (const std::size_t i : block_first_out_) {
    if (i != kNone) {
      std::ostringstream m;
      m << "unstable: at step " << steps_ << " (t = " << time_ << " s) particle id " << store_.id[i]
        << " left the domain through its floor or sides at (" << store_.x[i] << ", " << store_.y[i]
        << ", " << store_.z[i] << ")" << cause();
      throw Error(m.str());
    }
  }
  const auto too_deep = [&](std::size_t i, double ratio, const std::string& partner) {
    std::ostringstream m;
    m << "unstable: at step " << steps_ << " (t = " << time_ << " s) particle id " << store_.id[i]
      << " overlaps " << partner << " by " << ratio << " of its radius (limit "
      << config_.max_overlap_fraction << ")" << cause()
      << "; if contacts this deep are expected, raise the guard (run.max_overlap in a case "
         "file, SimulationConfig::max_overlap_fraction)";
    throw Error(m.str());
  };
  for (const auto& [ratio, i] : block_max_overlap_)
    if (i != kNone && ratio > config_.max_overlap_fraction) too_deep(i, ratio, "a neighbour");
  for (const DeepestOverlap& d : block_deepest_wall_)
    if (d.particle != ~0u && d.ratio > config_.max_overlap_fraction)
      too_deep(d.particle, d.ratio, "wall " + std::to_string(d.partner));
  if (deepest_body_.particle != ~0u && deepest_body_.ratio > config_.max_overlap_fraction)
    too_deep(deepest_body_.particle, deepest_body_.ratio,
             "large body " + std::to_string(deepest_body_.partner));
  const auto sum = [](const Vec3d& v) { return v.x + v.y + v.z; };
  for (const auto& b : bodies_)
    if (!std::isfinite(sum(b.position) + sum(b.velocity) + sum(b.spin) + sum(b.force) +
                       sum(b.torque)))
      throw Error("unstable: at step " + std::to_string(steps_) + " large body " +
                  std::to_string(b.id) +
                  " has a non-finite position, velocity, force or torque (time step or stiffness)");
}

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
  const Batch vx = xsimd::fma(f.x, im, v.x), vy = xsimd::fma(f.y, im, v.y),
              vz = xsimd::fma(f.z, im, v.z);  // v(t+dt/2)
  const Batch wx = xsimd::fma(t.x, ii, w.x), wy = xsimd::fma(t.y, ii, w.y),
              wz = xsimd::fma(t.z, ii, w.z);
  const Batch x = xsimd::fma(vx, bdt, x0.x), y = xsimd::fma(vy, bdt, x0.y),
              z = xsimd::fma(vz, bdt, x0.z);  // x(t+dt)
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
  drift2 = larger(drift2, xsimd::fma(dz, dz, xsimd::fma(dy, dy, dx * dx)));
  const Batch ix = x - ld(inner_ref_x_), iy = y - ld(inner_ref_y_), iz = z - ld(inner_ref_z_);
  const Batch inner = xsimd::fma(iz, iz, xsimd::fma(iy, iy, ix * ix));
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
  // operations (explicit fused multiply-adds in both), so a particle's result never depends on
  // its lane. The two loops are written out: one generic body for both (tried) made this pass
  // 10-30 % slower (docs/PERFORMANCE.md).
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
    s.vx[i] = std::fma(s.fx[i], im, s.vx[i]), s.vy[i] = std::fma(s.fy[i], im, s.vy[i]),
    s.vz[i] = std::fma(s.fz[i], im, s.vz[i]);  // v(t+dt/2)
    s.wx[i] = std::fma(s.tx[i], ii, s.wx[i]), s.wy[i] = std::fma(s.ty[i], ii, s.wy[i]),
    s.wz[i] = std::fma(s.tz[i], ii, s.wz[i]);
    s.x[i] = std::fma(s.vx[i], dt, s.x[i]), s.y[i] = std::fma(s.vy[i], dt, s.y[i]),
    s.z[i] = std::fma(s.vz[i], dt, s.z[i]);  // x(t+dt)
    double* k = packed_.data() + kPackedStride * i;
    k[0] = s.x[i], k[1] = s.y[i], k[2] = s.z[i], k[4] = s.vx[i], k[5] = s.vy[i], k[6] = s.vz[i];
    k[8] = s.wx[i], k[9] = s.wy[i], k[10] = s.wz[i];
    const double dx = s.x[i] - ref_x_[i], dy = s.y[i] - ref_y_[i], dz = s.z[i] - ref_z_[i];
    drift2 = std::max(drift2, std::fma(dz, dz, std::fma(dy, dy, dx * dx)));
    const double ix = s.x[i] - inner_ref_x_[i], iy = s.y[i] - inner_ref_y_[i],
                 iz = s.z[i] - inner_ref_z_[i];
    const double inner = std::fma(iz, iz, std::fma(iy, iy, ix * ix));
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
      b.spin += (half / b.inertia) * b.torque;
    }
    b.position += dt * b.velocity;
  }
}

bool Simulation::body_lists_stale() const {
  for (const auto& b : bodies_)
    if (std::sqrt(norm2(b.position - b.listed_at)) + sand_drift_ + b.sand_drift_at_listing >=
        config_.body_skin)
      return true;
  return false;
}

void Simulation::neighbours() {
  const auto t0 = Clock::now();
  auto largest = [](const std::vector<double>& v) {
    return v.empty() ? 0.0 : *std::max_element(v.begin(), v.end());
  };
  sand_drift_ = std::sqrt(largest(block_drift2_));
  inner_drift_ = std::sqrt(largest(block_inner_drift2_));
  ++steps_since_selection_;
  double wall_drift = 0.0;  // moving walls since the last rebuild
  for (std::size_t w = 0; w < planes_.size() && w < planes_at_rebuild_.size(); ++w)
    wall_drift = std::max(wall_drift, std::sqrt(norm2(planes_[w].point - planes_at_rebuild_[w])));
  if (2.0 * sand_drift_ > config_.skin || 2.0 * wall_drift > config_.skin) {
    const auto r0 = Clock::now();
    // a moving wall needs every grain listed again against it; the sand, only the moved grains
    if (2.0 * wall_drift <= config_.skin && rebuild_partially()) {
      times_.partial_rebuild += seconds_since(r0);
    } else {
      const bool resort =
          config_.sort_every == 1 ||
          (config_.sort_every > 0 && rebuilds_ % std::uint64_t(config_.sort_every) == 0);
      rebuild(resort ? config_.ordering : Ordering::none);  // sort_every: a measurement knob
    }
    times_.rebuild += seconds_since(r0);
  } else {
    if (2.0 * inner_drift_ > config_.inner_skin) prune();
    if (body_lists_stale()) rebuild_body_lists();
  }
  times_.neighbours += seconds_since(t0);
}

void Simulation::snapshot_positions(AlignedVector<double>& x, AlignedVector<double>& y,
                                    AlignedVector<double>& z) const {
  x = store_.x, y = store_.y, z = store_.z;  // same size after the first time: no reallocation
}

void Simulation::save_inner_reference() {
  snapshot_positions(inner_ref_x_, inner_ref_y_, inner_ref_z_);
  inner_drift_ = 0.0;
}

void Simulation::flag_fast_particles() {
  const ParticleStore& s = store_;
  keep_all_before_.swap(keep_all_);
  keep_all_.assign(s.size(), 0);
  const double limit = 0.5 * config_.inner_skin / (16.0 * config_.time_step);  // speed, m/s
  for_blocks(s.size(), config_.particle_block, [&](std::size_t, std::size_t p0, std::size_t p1) {
    for (std::size_t i = p0; i < p1; ++i)
      keep_all_[i] = s.vx[i] * s.vx[i] + s.vy[i] * s.vy[i] + s.vz[i] * s.vz[i] > limit * limit;
  });
  for (const std::uint32_t p : body_contacts_.sand) keep_all_[p] = 1;
}

void Simulation::prune() {
  const bool was_active = pruning_active_;
  if (pruning_active_ && steps_since_selection_ < 4) pruning_active_ = false;
  if (!pruning_active_ && steps_since_selection_ >= 16) pruning_active_ = true;
  steps_since_selection_ = 0;
  if (!pruning_active_ && !was_active) {  // the inner list is the outer list: nothing to do
    save_inner_reference();
    return;
  }
  flag_fast_particles();
  // with pruning on before and after, only the rows of the grains that drifted (and their
  // partners') are selected again; a switch selects every row
  const bool incremental = pruning_active_ && was_active;
  if (incremental)
    renew_inner_references(nullptr);
  else
    save_inner_reference();
  pairs_.reselect(inner_selection(incremental));
  ++prunes_;
}

void Simulation::renew_inner_references(const std::uint8_t* moved) {
  const ParticleStore& s = store_;
  const std::size_t n = s.size();
  const double limit = config_.inner_renewal * config_.inner_skin;
  renewed_.resize(n);
  for_blocks(n, config_.particle_block, [&](std::size_t, std::size_t p0, std::size_t p1) {
    for (std::size_t p = p0; p < p1; ++p) {
      const double dx = s.x[p] - inner_ref_x_[p], dy = s.y[p] - inner_ref_y_[p],
                   dz = s.z[p] - inner_ref_z_[p];
      const double d2 = std::fma(dz, dz, std::fma(dy, dy, dx * dx));  // as kick_drift_block
      const bool renew = (moved != nullptr && moved[p] != 0) ||
                         keep_all_[p] != keep_all_before_[p] ||
                         (keep_all_[p] == 0 && d2 > limit * limit);
      renewed_[p] = renew;
      if (renew) inner_ref_x_[p] = s.x[p], inner_ref_y_[p] = s.y[p], inner_ref_z_[p] = s.z[p];
    }
  });
}

InnerSelection Simulation::inner_selection(bool incremental) const {
  return {{inner_ref_x_.data(), inner_ref_y_.data(), inner_ref_z_.data(), store_.radius.data()},
          store_.size(),
          pruning_active_ ? config_.inner_skin : config_.skin,
          keep_all_.data(),
          incremental ? renewed_.data() : nullptr,
          config_.particle_block};
}

void Simulation::rebuild(Ordering ordering, const Histories* given) {
  ParticleStore& s = store_;
  const std::size_t n = s.size();
  if (n > 0) {
    grid_.bin(s.x.data(), s.y.data(), s.z.data(), n);
    std::vector<std::uint32_t>& old_of_new = old_of_new_;
    std::vector<std::uint32_t>& new_of_old = new_of_old_;
    old_of_new.resize(n), new_of_old.resize(n);
    if (ordering == Ordering::morton)
      std::copy(grid_.order().begin(), grid_.order().end(), old_of_new.begin());
    else if (ordering == Ordering::reversed)
      for (std::size_t k = 0; k < n; ++k) old_of_new[k] = std::uint32_t(n - 1 - k);
    else if (ordering == Ordering::shuffled) {
      std::iota(old_of_new.begin(), old_of_new.end(), 0u);
      std::shuffle(old_of_new.begin(), old_of_new.end(),
                   std::mt19937(12345u + std::uint32_t(rebuilds_)));
    } else
      std::iota(old_of_new.begin(), old_of_new.end(), 0u);
    for (std::size_t k = 0; k < n; ++k) new_of_old[old_of_new[k]] = std::uint32_t(k);
    // Restoring a state: the order is already the one the state was captured in, and the
    // histories come from the state (in current indices).
    std::vector<WallShear> wall_history;
    std::vector<BodyShear> body_history;
    if (given) {
      map_histories(*given, new_of_old, pair_history_, wall_history, body_history);
    } else {
      pairs_.carry_history(new_of_old, pair_history_);
      wall_history = wall_contacts_.carry_history(new_of_old);
      body_history = body_contacts_.carry_history(new_of_old, bodies_);
    }
    if (ordering != Ordering::none) {
      scratch_d_.resize(n), scratch_m_.resize(n), scratch_i_.resize(n);
      auto permute = [&](auto& field, auto& scratch) {
        for_blocks(n, 8192, [&](std::size_t, std::size_t k0, std::size_t k1) {
          for (std::size_t k = k0; k < k1; ++k) scratch[k] = field[old_of_new[k]];
        });
        field.swap(scratch);
      };
      s.for_each_field([&](auto& field) {
        using V = typename std::decay_t<decltype(field)>::value_type;
        if constexpr (std::is_same_v<V, double>)
          permute(field, scratch_d_);
        else if constexpr (std::is_same_v<V, std::uint16_t>)
          permute(field, scratch_m_);
        else
          permute(field, scratch_i_);
      });
      for (std::size_t k = 0; k < n; ++k) index_of_id_[s.id[k]] = std::uint32_t(k);
      if (ordering == Ordering::morton)
        grid_.mark_sorted();
      else
        grid_.bin(s.x.data(), s.y.data(), s.z.data(), n);
    }
    packed_.resize(kPackedStride * n);
    for_blocks(n, config_.particle_block,
               [&](std::size_t, std::size_t b, std::size_t e) { pack_kinematics(b, e); });
    sand_drift_ = 0.0;
    for (auto& b : bodies_) b.listed_at = b.position, b.sand_drift_at_listing = 0.0;
    body_contacts_.build(grid_, s, max_sand_radius_, 0.0, bodies_, config_.body_skin, body_history);
    flag_fast_particles();
    save_inner_reference();
    snapshot_positions(ref_x_, ref_y_, ref_z_);  // every grain listed where it is
    pairs_.build(grid_, s, config_.skin, inner_selection(false), pair_history_);
    prefault(pair_history_, pairs_.size() + pairs_.size() / 8);  // the next full rebuild's
    searched_since_full_ = 0;
    wall_contacts_.build(listed_centres(), n, planes_, config_.skin, wall_history,
                         config_.particle_block);
    planes_at_rebuild_.clear();
    for (const Plane& p : planes_) planes_at_rebuild_.push_back(p.point);
  }
  ++rebuilds_;
  lists_valid_ = true;
}

ListedCentres Simulation::listed_centres() const {
  return {ref_x_.data(), ref_y_.data(), ref_z_.data(), store_.radius.data()};
}

// The skin is used up: the grains that moved more than partial_drift x skin since they were
// listed are listed again where they are now, and only they are searched; the others keep
// their pairs and listed centres. Valid as a full rebuild is: every grain stays within half
// the skin of its listed centre until the next one, so a pair not listed (listed distance >=
// ri + rj + skin) cannot touch. The inner list is re-selected as at a full rebuild (in the
// same order, the springs taken over row by row), the moved grains' wall entries are made
// again, and the bodies' lists are rebuilt from the grid binned at the listed centres.
bool Simulation::rebuild_partially() {
  const std::size_t n = store_.size(), block = config_.particle_block;
  if (!(config_.partial_share > 0.0) || n == 0) return false;
  const ParticleStore& s = store_;
  const std::size_t moved = flag_moved_grains();
  if (double(searched_since_full_ + moved) > config_.partial_share * double(n)) return false;
  searched_since_full_ += moved;
  grains_relisted_ += moved;
  for_blocks(n, block, [&](std::size_t, std::size_t p0, std::size_t p1) {
    for (std::size_t p = p0; p < p1; ++p)
      if (moved_[p] != 0) ref_x_[p] = s.x[p], ref_y_[p] = s.y[p], ref_z_[p] = s.z[p];
  });
  sand_drift_ = std::sqrt(*std::max_element(block_still2_.begin(), block_still2_.end()));
  const ListedCentres at = listed_centres();
  grid_.bin(at.x, at.y, at.z, n);
  list_bodies();  // before the fast flags: they include the bodies' candidates
  flag_fast_particles();
  // the inner rows: with pruning on, only those of the moved grains, of the others that
  // drifted, and of their partners (as in prune)
  if (pruning_active_)
    renew_inner_references(moved_.data());
  else
    save_inner_reference();
  pairs_.refresh(grid_, at, moved_.data(), config_.skin, inner_selection(pruning_active_));
  wall_contacts_.refresh(at, n, moved_.data(), planes_, config_.skin, block);
  ++partial_rebuilds_;
  return true;
}

// moved_[p]: grain p has moved more than partial_drift x skin since it was listed; returns how
// many have. block_still2_: per block, the largest squared drift of the others.
std::size_t Simulation::flag_moved_grains() {
  const ParticleStore& s = store_;
  const std::size_t n = s.size(), block = config_.particle_block, nb = block_count(n, block);
  const double limit = config_.partial_drift * config_.skin;
  moved_.resize(n);
  block_moved_.assign(nb, 0);
  block_still2_.assign(nb, 0.0);
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    std::size_t count = 0;
    double still2 = 0.0;
    for (std::size_t p = p0; p < p1; ++p) {
      const double dx = s.x[p] - ref_x_[p], dy = s.y[p] - ref_y_[p], dz = s.z[p] - ref_z_[p];
      const double d2 = std::fma(dz, dz, std::fma(dy, dy, dx * dx));  // as kick_drift_block
      const bool m = d2 > limit * limit;
      moved_[p] = m, count += m;
      if (!m) still2 = std::max(still2, d2);
    }
    block_moved_[b] = count, block_still2_[b] = still2;
  });
  return std::accumulate(block_moved_.begin(), block_moved_.end(), std::size_t(0));
}

void Simulation::set_inner_renewal(double share) {
  if (!(share >= 0.0 && share <= 0.5))
    throw Error("simulation: inner_renewal must be in [0, 0.5] (a share of the inner skin)");
  config_.inner_renewal = share;
}

void Simulation::set_partial_share(double share) {
  if (!(share >= 0.0 && share <= 1.0))
    throw Error("partial_share must be in [0, 1] (0: every rebuild is a full one)");
  config_.partial_share = share;
}

void Simulation::rebuild_body_lists() {
  list_bodies();
  ++body_rebuilds_;
}

void Simulation::list_bodies() {
  const auto history = body_contacts_.carry_history({}, bodies_);  // same sand order
  for (auto& b : bodies_) b.listed_at = b.position, b.sand_drift_at_listing = sand_drift_;
  // the grid is binned at the listed centres, which the grains are within sand_drift_ of
  body_contacts_.build(grid_, store_, max_sand_radius_, sand_drift_, bodies_, config_.body_skin,
                       history);
}

SphereArrays Simulation::sphere_arrays() const {
  const ParticleStore& s = store_;
  SphereArrays a{s.x.data(),  s.y.data(),      s.z.data(),        s.vx.data(),
                 s.vy.data(), s.vz.data(),     s.wx.data(),       s.wy.data(),
                 s.wz.data(), s.radius.data(), s.inv_mass.data(), s.material.data()};
  a.packed = packed_.size() == kPackedStride * s.size() ? packed_.data() : nullptr;
  return a;
}

ParamTable Simulation::param_table() const {
  return {table_.materials(), table_.data(), table_.uniform()};
}

void Simulation::sand_sand(double dt) {
  const auto t0 = Clock::now();
  const SphereArrays s = sphere_arrays();
  const PairArrays p = pairs_.arrays();
  const ParamTable t = param_table();
  const KernelKind kind = config_.kernel;
  // One task per particle block: it owns the sums of its particles (views.hpp: route).
  SandPairs& P = pairs_;
  for_blocks(store_.size(), P.block(), [&](std::size_t, std::size_t p0, std::size_t p1) {
    P.clear_sums(p0, p1);
    pair_forces(kind, s, p, t, dt, P.row_begin(p0), P.row_begin(p1));
  });
  times_.sand_sand += seconds_since(t0);
}

void Simulation::body_contacts(double dt) {
  const auto t0 = Clock::now();
  const ParamTable t = param_table();
  deepest_body_ = body_contacts_.compute(sphere_arrays(), bodies_, t, dt);
  for (auto& b : bodies_)
    b.contact_force = {}, b.contact_torque = {}, b.sand_contacts = 0, b.sand_force = {},
    b.wall_force = {}, b.body_force = {}, b.sand_normal_sum = 0.0, b.wall_contacts = 0;
  body_contacts_.add_reactions(bodies_);
  body_wall_reaction_.assign(planes_.size(), Vec3d{});
  // body-wall (a kinematic body and a wall both have their motion prescribed: no contact)
  for (auto& b : bodies_) {
    if (b.kinematic) {
      std::fill(b.wall_shear.begin(), b.wall_shear.end(), Vec3d{});
      continue;
    }
    const SphereState<double> a{b.position, b.velocity, b.spin, b.radius, b.inv_mass()};
    for (std::size_t w = 0; w < planes_.size(); ++w) {
      double gap;
      const Plane pl = planes_[w].seen_from(b.position, gap);
      const PairOutput<double> out =
          sphere_plane_contact(a, pl.point, pl.normal, params_of(table_(b.material, pl.material)),
                               b.wall_shear[w], dt, pl.velocity);
      b.wall_force += out.force;
      b.wall_contacts += out.half_overlap > 0.0;
      b.contact_torque += (b.radius - out.half_overlap) * out.moment;
      body_wall_reaction_[w] -= out.force;
    }
  }
  // body-body
  for (std::size_t i = 0; i < bodies_.size(); ++i)
    for (std::size_t j = i + 1; j < bodies_.size(); ++j) {
      LargeBody &a = bodies_[i], &b = bodies_[j];
      const double reach = a.radius + b.radius;  // (two kinematic bodies: no contact mass)
      if (norm2(b.position - a.position) >= reach * reach || (a.kinematic && b.kinematic)) {
        body_pair_shear_.erase({a.id, b.id});
        continue;
      }
      Vec3d& shear = body_pair_shear_[{a.id, b.id}];
      const PairOutput<double> out = sphere_sphere_contact(
          SphereState<double>{a.position, a.velocity, a.spin, a.radius, a.inv_mass()},
          SphereState<double>{b.position, b.velocity, b.spin, b.radius, b.inv_mass()},
          params_of(table_(a.material, b.material)), shear, dt);
      a.body_force += out.force, b.body_force -= out.force;
      a.contact_torque += (a.radius - out.half_overlap) * out.moment;
      b.contact_torque += (b.radius - out.half_overlap) * out.moment;
    }
  // The resultant, summed in the same order for every body: sand, then walls, then bodies.
  for (auto& b : bodies_) b.contact_force = b.sand_force + b.wall_force + b.body_force;
  times_.bodies += seconds_since(t0);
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
}

void Simulation::gather_block(std::size_t blk, bool kick, double dt, bool drift_next) {
  const auto tg = Clock::now();
  ParticleStore& s = store_;
  const double half = kick ? 0.5 * config_.time_step : 0.0, alpha = config_.local_damping;
  const Vec3d g = config_.gravity;
  SandPairs& P = pairs_;
  WallContacts& W = wall_contacts_;
  const BodyContacts& B = body_contacts_;
  const std::size_t walls = planes_.size();
  const Box& dom = config_.domain;
  const double margin = 2.0 * max_sand_radius_;
  const bool guard_domain = config_.stop_outside_domain;
  const std::size_t p0 = blk * config_.particle_block,
                    p1 = std::min(s.size(), p0 + config_.particle_block);

  std::size_t first_bad = kNone, first_out = kNone;
  std::pair<double, std::size_t> worst{0.0, kNone};
  const bool measure_kinetic = watcher_ != nullptr && kick;  // (for the watcher's next call)
  double kinetic2 = 0.0;
  const std::size_t we = W.first_entry_of(std::uint32_t(p0)),
                    we_end = W.first_entry_of(std::uint32_t(p1));
  {  // the sand-wall contacts of this block's particles, and their force on the walls
    const auto tw = Clock::now();
    block_deepest_wall_[blk] = W.compute(sphere_arrays(), planes_, param_table(), dt, we, we_end);
    W.subtract_reactions(we, we_end, block_wall_reaction_.data() + blk * walls);
    block_wall_seconds_[blk] = seconds_since(tw);
  }
  // Every contact of the block's particles summed into their records [f g/2 | t 0] in the pairs'
  // sums, in a fixed order: the pairs' records (row, then column: the kernel's sum, then the
  // slots), then the wall entries, then the large-body entries. Flat passes over the slots and
  // entries (a loop per particle over its few slots and entries mispredicted its exits).
  P.fold_slots(p0, p1);
  const auto add_entries = [&](const auto& E, const auto& particle, std::size_t e0,
                               std::size_t e1) {
    for (std::size_t e = e0; e < e1; ++e) {
      double* rec = P.sums.data() + kOutStride * particle[e];
      rec[0] += E.force_x[e], rec[1] += E.force_y[e], rec[2] += E.force_z[e];
      rec[4] += E.torque_x[e], rec[5] += E.torque_y[e], rec[6] += E.torque_z[e];
    }
  };
  add_entries(W, W.particle, we, we_end);
  add_entries(B, B.sand, B.first_entry_of(std::uint32_t(p0)), B.first_entry_of(std::uint32_t(p1)));
  const double* const records = P.sums.data();
  // Eight (the SIMD width) particles at a time, the block's last few one by one with the same
  // operations in the same order (no fused multiply-adds in either), so that a particle's result
  // never depends on its lane. Overlap ratios are compared as 2 g/2 / r in both.
  using simd::Batch;
  constexpr std::size_t L = Batch::size;
  const std::size_t vec_end = p0 + (p1 - p0) / L * L;
  {
    const Batch bhalf(half), balpha(alpha), zero(0.0), one(1.0);
    const Batch gx(g.x), gy(g.y), gz(g.z);
    const auto damped = [&](const Batch& f, const Batch& v) {  // locally_damped, lane by lane
      const Batch sign = xsimd::select(v > zero, one, zero) - xsimd::select(v < zero, one, zero);
      return f - balpha * xsimd::abs(f) * sign;
    };
    Batch worst_ratio(0.0), worst_at(-1.0), drift2_lanes(0.0), inner2_lanes(0.0), kinetic_lanes(0.0);
    alignas(64) double lane_index[L];
    for (std::size_t l = 0; l < L; ++l) lane_index[l] = double(l);
    const Batch lanes = Batch::load_aligned(lane_index);
    for (std::size_t i = p0; i < vec_end; i += L) {
      Batch c[8];
      simd::load_records_transposed(records + kOutStride * i, c);
      const auto ld = [&](const AlignedVector<double>& a) {
        return Batch::load_unaligned(a.data() + i);
      };
      const Batch r = ld(s.radius), inv_m = ld(s.inv_mass);
      const Batch ratio = (Batch(2.0) * c[3]) / r;
      const auto larger = ratio > worst_ratio;
      worst_ratio = xsimd::select(larger, ratio, worst_ratio);
      worst_at = xsimd::select(larger, Batch(double(i)) + lanes, worst_at);
      const Batch mass = one / inv_m;
      Batch fx = c[0] + mass * gx, fy = c[1] + mass * gy, fz = c[2] + mass * gz;
      Batch tx = c[4], ty = c[5], tz = c[6];
      const Batch vx = ld(s.vx), vy = ld(s.vy), vz = ld(s.vz);
      const Batch wx = ld(s.wx), wy = ld(s.wy), wz = ld(s.wz);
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
      const Batch all = x + y + z + v1x + v1y + v1z + w1x + w1y + w1z;
      const auto finite = xsimd::isfinite(all);
      const auto out = x < Batch(dom.lower.x - margin) || x > Batch(dom.upper.x + margin) ||
                       y < Batch(dom.lower.y - margin) || y > Batch(dom.upper.y + margin) ||
                       z < Batch(dom.lower.z - margin);
      if (!xsimd::all(finite) || (guard_domain && xsimd::any(out))) {  // rare: find the lane
        alignas(64) double bad[L], outside[L];
        xsimd::select(finite, zero, one).store_aligned(bad);
        xsimd::select(out, one, zero).store_aligned(outside);
        for (std::size_t l = 0; l < L; ++l) {
          if (bad[l] != 0.0 && first_bad == kNone) first_bad = i + l;
          if (outside[l] != 0.0 && guard_domain && first_out == kNone) first_out = i + l;
        }
      }
    }
    if (drift_next) {
      block_drift2_[blk] = simd::largest_lane(drift2_lanes);
      block_inner_drift2_[blk] = simd::largest_lane(inner2_lanes);
    }
    alignas(64) double ratios[L], at[L], kinetic[L];
    kinetic_lanes.store_aligned(kinetic);
    for (std::size_t l = 0; l < L; ++l) kinetic2 += kinetic[l];  // lane by lane, in order
    worst_ratio.store_aligned(ratios), worst_at.store_aligned(at);
    for (std::size_t l = 0; l < L; ++l) {  // the largest ratio, at its first particle
      const auto p = std::size_t(at[l]);
      if (at[l] >= 0.0 &&
          (ratios[l] > worst.first || (ratios[l] == worst.first && p < worst.second)))
        worst = {ratios[l], p};
    }
  }
  for (std::size_t p = vec_end; p < p1; ++p) {
    const double* rec = records + kOutStride * p;
    const double r = s.radius[p];
    const double ratio = (2.0 * rec[3]) / r;
    if (ratio > worst.first) worst = {ratio, p};
    Vec3d f{rec[0], rec[1], rec[2]}, t{rec[4], rec[5], rec[6]};
    f += (1.0 / s.inv_mass[p]) * g;
    const Vec3d v = s.velocity(p), w = s.angular_velocity(p);
    if (alpha > 0.0) f = locally_damped(f, v, alpha), t = locally_damped(t, w, alpha);
    s.fx[p] = f.x, s.fy[p] = f.y, s.fz[p] = f.z;
    s.tx[p] = t.x, s.ty[p] = t.y, s.tz[p] = t.z;
    const double im = s.inv_mass[p] * half, ii = s.inv_inertia[p] * half;
    s.vx[p] = v.x + f.x * im, s.vy[p] = v.y + f.y * im, s.vz[p] = v.z + f.z * im;  // v(t+dt)
    s.wx[p] = w.x + t.x * ii, s.wy[p] = w.y + t.y * ii, s.wz[p] = w.z + t.z * ii;
    if (measure_kinetic)
      kinetic2 += (1.0 / s.inv_mass[p]) * (s.vx[p] * s.vx[p] + s.vy[p] * s.vy[p] +
                                            s.vz[p] * s.vz[p]) +
                  (1.0 / s.inv_inertia[p]) *
                      (s.wx[p] * s.wx[p] + s.wy[p] * s.wy[p] + s.wz[p] * s.wz[p]);
    const double all =
        s.x[p] + s.y[p] + s.z[p] + s.vx[p] + s.vy[p] + s.vz[p] + s.wx[p] + s.wy[p] + s.wz[p];
    if (!std::isfinite(all) && first_bad == kNone) first_bad = p;
    const bool out = s.x[p] < dom.lower.x - margin || s.x[p] > dom.upper.x + margin ||
                     s.y[p] < dom.lower.y - margin || s.y[p] > dom.upper.y + margin ||
                     s.z[p] < dom.lower.z - margin;
    if (out && guard_domain && first_out == kNone) first_out = p;
  }
  block_first_bad_[blk] = first_bad;
  block_first_out_[blk] = first_out;
  block_max_overlap_[blk] = worst;
  block_kinetic_[blk] = 0.5 * kinetic2;
  block_gather_seconds_[blk] = seconds_since(tg);
  if (drift_next && vec_end < p1) {  // the tail's next kick and drift (the batches had theirs)
    const auto td = Clock::now();
    kick_drift_block(blk, vec_end, p1);
    block_drift_seconds_[blk] = seconds_since(td);
  }
}

void Simulation::end_gather() {
  const std::size_t walls = planes_.size(), blocks = block_first_bad_.size();
  gathered_kinetic_ = 0.0;  // block by block, in block order
  for (std::size_t b = 0; b < blocks; ++b) gathered_kinetic_ += block_kinetic_[b];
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

void Simulation::gather_kick(bool kick, double dt, bool drift_next) {
  begin_gather();
  // The bodies' second half kick needs only their contact forces (the bodies' node): first,
  // so that a watcher sees them at the step's end before the sand is gathered.
  integrate_bodies_second_half(kick);
  if (kick) {
    time_ += config_.time_step;
    ++steps_;
    if (watcher_) {
      watch_reply_ = (*watcher_)(*this);
      if (watch_reply_ != Watch::go_on) drift_next = fuse_drift_ = false;  // looked at after it
    }
  }
  if (drift_next) begin_drift();
  block_drift_seconds_.assign(block_first_bad_.size(), 0.0);
  for_blocks(store_.size(), config_.particle_block, [&](std::size_t blk, std::size_t, std::size_t) {
    gather_block(blk, kick, dt, drift_next);
  });
  end_gather();
  if (drift_next) {  // (the walls and bodies move in the next step's kick_drift)
    double drift_s = 0.0;
    for (const double t : block_drift_seconds_) drift_s += t;
    times_.integrate += drift_s / double(config_.threads);
  }
}

void Simulation::integrate_bodies_second_half(bool kick) {
  const double half = kick ? 0.5 * config_.time_step : 0.0;
  for (auto& b : bodies_) {
    if (b.kinematic) {
      b.force = b.contact_force, b.torque = b.contact_torque;
      continue;
    }
    Vec3d f = b.contact_force + b.mass * config_.gravity, t = b.contact_torque;
    if (b.local_damping > 0.0)
      f = locally_damped(f, b.velocity, b.local_damping),
      t = locally_damped(t, b.spin, b.local_damping);
    b.force = f, b.torque = t;
    b.velocity += (half / b.mass) * f;
    b.spin += (half / b.inertia) * t;
  }
}

// ---------------------------------------------------------------------------------------------
// Diagnostics (not on the hot path)

std::size_t Simulation::sand_contacts() const {
  return pairs_.contacts(store_);
}

double Simulation::coordination_number() const {
  return store_.size() == 0 ? 0.0 : 2.0 * double(sand_contacts()) / double(store_.size());
}

Energies Simulation::energies() const {
  Energies e;
  const ParticleStore& s = store_;
  const Vec3d g = config_.gravity;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double m = s.mass(i), I = 1.0 / s.inv_inertia[i];
    e.kinetic_sand += 0.5 * m * norm2(s.velocity(i)) + 0.5 * I * norm2(s.angular_velocity(i));
    e.gravitational -= m * dot(g, s.position(i));
  }
  for (const auto& b : bodies_) {
    e.kinetic_bodies += 0.5 * b.mass * norm2(b.velocity) + 0.5 * b.inertia * norm2(b.spin);
    if (!b.kinematic) e.gravitational -= b.mass * dot(g, b.position);
  }
  auto spring_energy = [](double kn, double ks, double overlap, const Vec3d& shear) {
    if (overlap <= 0.0) return 0.0;
    return 0.5 * kn * overlap * overlap + (ks > 0.0 ? 0.5 * norm2(shear) / ks : 0.0);
  };
  for (std::size_t k = 0; k < pairs_.size(); ++k) {
    const std::size_t i = pairs_.i[k], j = pairs_.j[k];
    const double ri = s.radius[i], rj = s.radius[j];
    const double g_ = ri + rj - std::sqrt(norm2(s.position(j) - s.position(i)));
    double kn, ks;
    pair_stiffness(table_(s.material[i], s.material[j]).stiffness, std::min(ri, rj), ri + rj, kn,
                   ks);
    e.elastic +=
        spring_energy(kn, ks, g_, {pairs_.shear_x[k], pairs_.shear_y[k], pairs_.shear_z[k]});
  }
  for (std::size_t w = 0; w < wall_contacts_.size(); ++w) {
    const std::size_t i = wall_contacts_.particle[w];
    const Plane& pl = planes_[wall_contacts_.wall[w]];
    double gap;
    pl.seen_from(s.position(i), gap);
    const double r = s.radius[i], g_ = r - gap;
    double kn, ks;
    pair_stiffness(table_(s.material[i], pl.material).stiffness, r, r, kn, ks);
    e.elastic += spring_energy(
        kn, ks, g_,
        {wall_contacts_.shear_x[w], wall_contacts_.shear_y[w], wall_contacts_.shear_z[w]});
  }
  for (std::size_t q = 0; q < body_contacts_.size(); ++q) {
    const std::size_t i = body_contacts_.sand[q];
    const LargeBody& b = bodies_[body_contacts_.body[q]];
    const double r = s.radius[i], g_ = r + b.radius - std::sqrt(norm2(b.position - s.position(i)));
    double kn, ks;
    pair_stiffness(table_(s.material[i], b.material).stiffness, std::min(r, b.radius), r + b.radius,
                   kn, ks);
    e.elastic += spring_energy(
        kn, ks, g_,
        {body_contacts_.shear_x[q], body_contacts_.shear_y[q], body_contacts_.shear_z[q]});
  }
  return e;
}

double Simulation::sand_kinetic_energy() const {
  const ParticleStore& s = store_;
  double e = 0.0;
  for (std::size_t i = 0; i < s.size(); ++i)
    e += 0.5 *
         (norm2(s.velocity(i)) / s.inv_mass[i] + norm2(s.angular_velocity(i)) / s.inv_inertia[i]);
  return e;
}

double Simulation::unbalanced_force_ratio() const {
  // |sum of the contact forces + m g| per grain, over m |g| per grain, both averaged: the
  // grains' contact sums of the last force evaluation (sand, walls and bodies in them).
  const ParticleStore& s = store_;
  if (s.size() == 0 || pairs_.sums.size() < kOutStride * s.size()) return 0.0;
  const Vec3d g = config_.gravity;
  double unbalanced = 0.0, weight = 0.0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double* rec = pairs_.sum_record(i);
    const double m = 1.0 / s.inv_mass[i];
    unbalanced += std::sqrt(norm2(Vec3d{rec[0], rec[1], rec[2]} + m * g));
    weight += m * std::sqrt(norm2(g));
  }
  return weight > 0.0 ? unbalanced / weight : 0.0;
}

OverlapDepths Simulation::overlap_depths() const {
  OverlapDepths d;
  for (const auto& [ratio, i] : block_max_overlap_)
    if (i != kNone) d.sand_sand = std::max(d.sand_sand, ratio);
  for (const DeepestOverlap& w : block_deepest_wall_) d.sand_wall = std::max(d.sand_wall, w.ratio);
  d.sand_body = deepest_body_.ratio;
  return d;
}

OverlapSet Simulation::overlaps() const {
  OverlapSet o;
  const ParticleStore& s = store_;
  for (std::size_t k = 0; k < pairs_.size(); ++k) {
    const std::size_t i = pairs_.i[k], j = pairs_.j[k];
    const double reach = s.radius[i] + s.radius[j];
    if (norm2(s.position(j) - s.position(i)) < reach * reach)
      o.sand_sand.emplace_back(std::min(s.id[i], s.id[j]), std::max(s.id[i], s.id[j]));
  }
  for (std::size_t q = 0; q < body_contacts_.size(); ++q) {
    const std::size_t i = body_contacts_.sand[q];
    const LargeBody& b = bodies_[body_contacts_.body[q]];
    const double reach = s.radius[i] + b.radius;
    if (norm2(b.position - s.position(i)) < reach * reach) o.sand_body.emplace_back(s.id[i], b.id);
  }
  std::sort(o.sand_sand.begin(), o.sand_sand.end());
  std::sort(o.sand_body.begin(), o.sand_body.end());
  return o;
}

}  // namespace dem
