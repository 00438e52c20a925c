// Neighbour-list management of a step: the skin checks, full and partial rebuilds (with the
// Morton re-sort and the carried shear histories), the inner-list re-selections (pruning) and
// the large bodies' candidate lists.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <random>

#include "flags.hpp"
#include "parallel.hpp"
#include "simulation.hpp"
#include "simulation_internal.hpp"

namespace dem {

namespace {
// Histories given in the current indices, through a re-ordering (identity for a captured state).
void map_histories(const Simulation::Histories& h, const std::vector<std::uint32_t>& new_of_old,
                   std::vector<CarriedShear>& pairs, std::vector<WallShear>& walls,
                   std::vector<BodyShear>& bodies) {
  pairs.clear();
  for (const CarriedShear& c : h.pairs) {
    const std::uint32_t a = new_of_old[c.a], b = new_of_old[c.b];
    pairs.push_back(a < b ? CarriedShear{a, b, c.sx, c.sy, c.sz, c.rx, c.ry, c.rz}
                          : CarriedShear{b, a, -c.sx, -c.sy, -c.sz, -c.rx, -c.ry, -c.rz});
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

bool Simulation::body_lists_stale() const {
  for (const auto& b : bodies_)
    if (b.drift_since_listing() + sand_drift_ + b.sand_drift_at_listing >= config_.body_skin)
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
          sort_every_ == 1 || (sort_every_ > 0 && rebuilds_ % std::uint64_t(sort_every_) == 0);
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
  const std::size_t n = s.size(), block = config_.particle_block;
  keep_all_before_.swap(keep_all_);
  keep_all_.resize(n);
  // the speed that uses half the inner skin within `steps` steps
  auto speed = [&](double steps) { return 0.5 * config_.inner_skin / (steps * config_.time_step); };
  auto speed2 = [&](std::size_t i) {
    return s.vx[i] * s.vx[i] + s.vy[i] * s.vy[i] + s.vz[i] * s.vz[i];
  };
  auto flag_above = [&](double limit) {  // keep_all_ = above the limit; per block, how many
    block_fast_.assign(block_count(n, block), 0);
    for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
      std::size_t count = 0;
      for (std::size_t i = p0; i < p1; ++i) {
        const bool fast = speed2(i) > limit * limit;
        keep_all_[i] = fast, count += fast;
      }
      block_fast_[b] = count;
    });
    return std::accumulate(block_fast_.begin(), block_fast_.end(), std::size_t(0));
  };
  const double horizon = speed(config_.fast_grain_steps);
  // (see the config; a horizon under 16 steps is its own fallback)
  const double fallback = std::max(horizon, speed(16.0));
  if (flag_above(horizon) > n / 50 && fallback > horizon) flag_above(fallback);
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
    renew_inner_references(config_.inner_renewal, nullptr);
  else
    save_inner_reference();
  pairs_.reselect(inner_selection(incremental));
  ++prunes_;
}

void Simulation::renew_inner_references(double share, const std::uint8_t* moved) {
  const ParticleStore& s = store_;
  const std::size_t n = s.size(), block = config_.particle_block;
  const double limit = share * config_.inner_skin;
  renewed_.resize(n);
  // block_inner_drift2_: each block's largest squared drift of the grains not flagged during the
  // step (computed as below); a grain flagged now and then is not renewed, any other whose flag
  // changed is: a block under the limit with no flag changed and none moved renews none
  const bool bounded = block_inner_drift2_.size() == block_count(n, block) &&
                       (moved == nullptr || block_moved_.size() == block_inner_drift2_.size());
  const std::uint8_t *flag = keep_all_.data(), *before = keep_all_before_.data();
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    if (bounded && (moved == nullptr || block_moved_[b] == 0) &&
        !(block_inner_drift2_[b] > limit * limit) &&
        std::memcmp(flag + p0, before + p0, p1 - p0) == 0) {
      std::fill(renewed_.begin() + std::ptrdiff_t(p0), renewed_.begin() + std::ptrdiff_t(p1), 0);
      return;  // (a block away from the disturbance)
    }
    for (std::size_t p = p0; p < p1; ++p) {
      const double dx = s.x[p] - inner_ref_x_[p], dy = s.y[p] - inner_ref_y_[p],
                   dz = s.z[p] - inner_ref_z_[p];
      const double d2 = dx * dx + dy * dy + dz * dz;  // as kick_drift_block
      const bool renew = (moved != nullptr && moved[p] != 0) || flag[p] != before[p] ||
                         (flag[p] == 0 && d2 > limit * limit);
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

void Simulation::rebuild(Ordering ordering, const Histories* given,
                         const std::vector<std::uint32_t>* old_of_new_given) {
  ParticleStore& s = store_;
  const std::size_t n = s.size();
  if (n > 0) {
    grid_.bin(s.x.data(), s.y.data(), s.z.data(), n);
    std::vector<std::uint32_t>& old_of_new = old_of_new_;
    std::vector<std::uint32_t>& new_of_old = new_of_old_;
    old_of_new.resize(n), new_of_old.resize(n);
    if (old_of_new_given)
      old_of_new = *old_of_new_given;
    else if (ordering == Ordering::morton)
      std::copy(grid_.order().begin(), grid_.order().end(), old_of_new.begin());
    else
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
    if (ordering != Ordering::none || old_of_new_given) {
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
      if (ordering == Ordering::morton && !old_of_new_given)
        grid_.mark_sorted();
      else
        grid_.bin(s.x.data(), s.y.data(), s.z.data(), n);
    }
    packed_.resize(kPackedStride * n);
    for_blocks(n, config_.particle_block,
               [&](std::size_t, std::size_t b, std::size_t e) { pack_kinematics(b, e); });
    sand_drift_ = 0.0;
    for (auto& b : bodies_)
      b.listed_at = b.position, b.listed_orientation = b.orientation, b.sand_drift_at_listing = 0.0;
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
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    if (block_moved_[b] == 0) return;
    for (std::size_t p = p0; p < p1; ++p)
      if (moved_[p] != 0) ref_x_[p] = s.x[p], ref_y_[p] = s.y[p], ref_z_[p] = s.z[p];
  });
  sand_drift_ = std::sqrt(*std::max_element(block_still2_.begin(), block_still2_.end()));
  const ListedCentres at = listed_centres();
  list_flagged(moved_.data(), n, moved_list_);  // (the others are where the grid has them)
  grid_.rebin(at.x, at.y, at.z, n, moved_list_.data(), moved_list_.size());
  list_bodies();  // before the fast flags: they include the bodies' candidates
  flag_fast_particles();
  // the inner rows: with pruning on, only those of the moved grains, of the grains whose
  // keep_all flag changed, of the crept ones beyond partial_renewal x inner_skin, and of their
  // partners (see the config)
  if (pruning_active_)
    renew_inner_references(config_.partial_renewal, moved_.data());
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
  // block_drift2_: each block's largest squared drift, computed as below (kick_drift_block)
  const bool bounded = block_drift2_.size() == nb;
  for_blocks(n, block, [&](std::size_t b, std::size_t p0, std::size_t p1) {
    if (bounded && !(block_drift2_[b] > limit * limit)) {  // none moved: the scan's result
      std::fill(moved_.begin() + std::ptrdiff_t(p0), moved_.begin() + std::ptrdiff_t(p1), 0);
      block_still2_[b] = block_drift2_[b];
      return;
    }
    std::size_t count = 0;
    double still2 = 0.0;
    for (std::size_t p = p0; p < p1; ++p) {
      const double dx = s.x[p] - ref_x_[p], dy = s.y[p] - ref_y_[p], dz = s.z[p] - ref_z_[p];
      const double d2 = dx * dx + dy * dy + dz * dz;  // as kick_drift_block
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

void Simulation::set_partial_renewal(double share) {
  if (!(share >= 0.0 && share <= 0.5))
    throw Error("simulation: partial_renewal must be in [0, 0.5] (a share of the inner skin)");
  config_.partial_renewal = share;
}

void Simulation::set_fast_grain_steps(double steps) {
  if (!(steps >= 1.0 && steps <= 1e6))
    throw Error("simulation: fast_grain_steps must be in [1, 1e6] (steps)");
  config_.fast_grain_steps = steps;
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
  for (auto& b : bodies_)
    b.listed_at = b.position, b.listed_orientation = b.orientation,
    b.sand_drift_at_listing = sand_drift_;
  // the grid is binned at the listed centres, which the grains are within sand_drift_ of
  body_contacts_.build(grid_, store_, max_sand_radius_, sand_drift_, bodies_, config_.body_skin,
                       history);
}

}  // namespace dem
