// The simulation's set-up API, its state at a glance and the step (engine/simulation.hpp):
// the step's phases are in simulation_integrate.cpp (kick, drift, gather), simulation_lists.cpp
// (neighbour lists), simulation_forces.cpp (the contact kernels' calls), the checks in
// simulation_guards.cpp, the state capture in simulation_state.cpp.
#include "simulation.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <exception>

#include "clump_inertia.hpp"
#include "parallel.hpp"
#include "simulation_internal.hpp"

namespace dem {

Simulation::Simulation(const SimulationConfig& config) : config_(config), table_(config.materials) {
  if (!(config_.skin > 0.0)) throw Error("simulation: skin must be positive");
  if (config_.inner_skin == 0.0) config_.inner_skin = 0.05 * config_.skin;
  if (!(config_.inner_skin > 0.0 && config_.inner_skin <= config_.skin))
    throw Error("simulation: inner_skin must be in (0, skin] (0 picks skin/20)");
  set_inner_renewal(config_.inner_renewal);
  set_fast_grain_steps(config_.fast_grain_steps);
  if (!(config_.body_skin > 0.0)) throw Error("simulation: body_skin must be positive");
  if (!(config_.time_step > 0.0)) throw Error("simulation: time step must be positive");
  if (config_.threads < 1) throw Error("simulation: threads must be at least 1");
  const Vec3d e = config_.domain.extent();
  if (!(e.x > 0 && e.y > 0 && e.z > 0)) throw Error("simulation: the domain box has no volume");
  config_.particle_block = std::max<std::size_t>(64, config_.particle_block);
  set_threads(config_.threads);
}

Simulation::~Simulation() = default;

void Simulation::set_threads(int threads) {
  if (threads < 1) throw Error("simulation: threads must be at least 1");
  config_.threads = threads;
  workers_ = std::make_unique<Workers>(threads);
}

// One step, phase by phase, each parallel over particle blocks. (The large bodies' contacts
// could run beside the sand-sand kernel, as a oneTBB flow graph of these phases did: measured,
// that paid nothing against this plain sequence, and tbb::parallel_invoke lost 19 % with the
// rock: docs/PERFORMANCE.md.)
void Simulation::advance_one_step() {
  const double dt = config_.time_step;
  kick_drift();  // v += F dt/2m, x += v dt (the sand's already done where the last gather fused it)
  neighbours();  // skin checks: list rebuilds, inner re-selections, body lists
  body_contacts(dt);  // the large bodies' contacts: sand, walls, other bodies
  // the bodies' second half kick; the pair kernel (one task per particle block) and the sums
  // per particle, gravity, damping, v += F dt/2m
  sand_forces_and_kick(true, dt, fuse_drift_);
}

void Simulation::set_contact(int a, int b, const PairParams& p) {
  table_.set(a, b, p);
  rolling_changed();
  step_checked_ = false;
  invalidate_forces();
}

void Simulation::rolling_changed() {
  const bool on = table_.rolls();
  pairs_.set_rolling(on);
  if (!on) wall_contacts_.drop_rolling(), body_contacts_.drop_rolling();
}

void Simulation::set_law(const LawPolicy& law) {
  table_.set_law(law);
  invalidate_forces();
}

void Simulation::set_energy_ledger(bool on) {
  energy_ledger_ = on;
  dissipated_ = {};
}

void Simulation::set_contact_table(const ContactTable& t) {
  table_ = t;
  rolling_changed();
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
  note_sand_material(s.material);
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

void Simulation::scale_sand_radii(double factor) {
  if (!(factor > 0.0) || !std::isfinite(factor))
    throw Error("scale_sand_radii: the factor must be a positive number");
  const double f3 = factor * factor * factor;
  for (std::size_t i = 0; i < store_.size(); ++i) {
    store_.radius[i] *= factor;
    store_.inv_mass[i] /= f3;
    store_.inv_inertia[i] /= f3 * factor * factor;
  }
  max_sand_radius_ *= factor;
  grid_.clear();  // configured again for the largest grain (ensure_ready)
  lists_valid_ = false;
  step_checked_ = false;
  invalidate_forces();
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

BodyId Simulation::add_clump(const ClumpSpec& c) {
  const std::size_t n = c.centres.size();
  if (n == 0 || c.radii.size() != n)
    throw Error("add_clump: give one radius per pebble, and at least one pebble");
  if (!(c.mass > 0.0)) throw Error("add_clump: mass must be positive");
  if (c.material < 0 || c.material >= table_.materials())
    throw Error("add_clump: unknown material index");
  for (const double r : c.radii)
    if (!(r > 0.0)) throw Error("add_clump: a pebble radius must be positive");
  const ClumpInertia inertia = clump_inertia(c.centres, c.radii, c.mass);
  const Vec3d com = inertia.centre;
  LargeBody b;
  b.id = next_body_id_++;
  b.orientation = inertia.orientation;
  b.principal_inertia = inertia.principal;
  if (!(b.principal_inertia.x > 0.0)) throw Error("add_clump: a degenerate inertia");
  b.inertia = b.principal_inertia.x;
  for (std::size_t k = 0; k < n; ++k) {
    const Vec3d offset = rotate_back(b.orientation, c.centres[k] - com);
    b.pebbles.push_back({offset, c.radii[k]});
    b.radius = std::max(b.radius, std::sqrt(norm2(offset)) + c.radii[k]);
  }
  b.position = com, b.velocity = c.velocity, b.spin = c.spin, b.mass = c.mass;
  b.material = c.material, b.kinematic = c.kinematic, b.local_damping = c.local_damping;
  b.facet_stiffness = c.facet_stiffness;
  b.listed_orientation = b.orientation;
  b.resize_wall_shear(planes_.size());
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
  for (auto& b : bodies_) b.resize_wall_shear(planes_.size());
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
  for (auto& b : bodies_) b.resize_wall_shear(planes_.size());
  lists_valid_ = false;
  invalidate_forces();
}

Vec3d Simulation::wall_force(std::size_t wall) const {
  if (wall >= wall_reaction_.size()) throw Error("wall_force: no wall " + std::to_string(wall));
  return wall_reaction_[wall];
}

void Simulation::ensure_ready() {
  if (store_.size() == 0 && bodies_.empty())
    throw Error("simulation: nothing to simulate (no particles)");
  if (!step_checked_) {
    check_time_step();
    step_checked_ = true;
  }
  if (store_.size() > 0 && max_sand_radius_ > 0.0 && grid_.cells() == 0) configure_grid();
  workers_->arena.execute([&] {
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

void Simulation::evaluate_initial_forces() {
  // Forces at the current state without advancing the shear springs (dt = 0).
  packed_.resize(kPackedStride * store_.size());
  for_blocks(store_.size(), config_.particle_block,
             [&](std::size_t, std::size_t b, std::size_t e) { pack_kinematics(b, e); });
  body_contacts(0.0);
  sand_forces_and_kick(false, 0.0, false);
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
    // The next step's kick and drift fused into this step's gather, block by block, when no one
    // looks at the state in between (no observer due, not the last step, the watcher going on):
    // the same operations on the same values, so the same state bitwise; one pass over the
    // particles fewer.
    fuse_drift_ = s + 1 < n && !observer_due(steps_ + 1);
    watch_reply_ = Watch::go_on;
    try {
      workers_->arena.execute([&] { advance_one_step(); });
    } catch (...) {  // a phase failed: the step is half done, the lists and forces are not valid
      lists_valid_ = forces_valid_ = false;
      throw;
    }
    drift_done_ = fuse_drift_;  // (the watcher may have turned it off)
    check_finite();             // (after a fused step that fails, the sand is the next drift ahead)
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
  workers_->arena.execute([&] { rebuild(ordering); });
}

void Simulation::rebuild_in_order(const std::vector<ParticleId>& ids) {
  if (ids.size() != store_.size())
    throw Error("rebuild_in_order: " + std::to_string(ids.size()) + " ids for " +
                std::to_string(store_.size()) + " particles");
  std::vector<std::uint32_t> old_of_new(ids.size());
  std::vector<char> seen(ids.size(), 0);
  for (std::size_t k = 0; k < ids.size(); ++k) {
    const std::size_t i = index_of(ids[k]);  // throws for an unknown id
    if (seen[i]) throw Error("rebuild_in_order: particle id " + std::to_string(ids[k]) + " twice");
    seen[i] = 1, old_of_new[k] = std::uint32_t(i);
  }
  ensure_ready();
  workers_->arena.execute([&] { rebuild(Ordering::morton, nullptr, &old_of_new); });
}

void Simulation::notify_observers() {
  for (auto& [every, f] : observers_)
    if (steps_ % every == 0) f(*this);
}

}  // namespace dem
