// The contact forces of a step: the sand-sand kernel over the pair list (one task per particle
// block) and the large bodies' contacts (sand, walls, other bodies); the packed kinematics the
// kernels read.
#include "kernels/kinematics.hpp"
#include "kernels/pair_kernels.hpp"
#include "parallel.hpp"
#include "simulation.hpp"
#include "simulation_internal.hpp"

namespace dem {

void Simulation::pack_kinematics(std::size_t begin, std::size_t end) {
  const ParticleStore& s = store_;
  for (std::size_t i = begin; i < end; ++i) {
    double* k = packed_.data() + kPackedStride * i;
    k[0] = s.x[i], k[1] = s.y[i], k[2] = s.z[i], k[3] = s.radius[i];
    k[4] = s.vx[i], k[5] = s.vy[i], k[6] = s.vz[i], k[7] = s.inv_mass[i];
    k[8] = s.wx[i], k[9] = s.wy[i], k[10] = s.wz[i], k[11] = 0.0;
  }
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
  ParamTable t{table_.materials(), table_.data(),  table_.uniform(),
               table_.law(),       energy_ledger_, table_.rolls()};
  if (sand_material_ >= 0) t.sand_pair = &table_(sand_material_, sand_material_);
  return t;
}

Simulation::SandKernel Simulation::sand_kernel(double dt) {
  PairArrays pairs = pairs_.arrays();
  pairs.stream_out = config_.streams_slot_records();
  return {sphere_arrays(), pairs, param_table(), config_.kernel, dt, &pairs_};
}

// One task per particle block: it owns the sums of its particles (views.hpp: route).
void Simulation::SandKernel::operator()(std::size_t p0, std::size_t p1) const {
  pairs->clear_sums(p0, p1);
  const std::size_t b = p0 / pairs->block();
  pair_forces(kind, spheres, list, table, dt, pairs->block_begin(b), pairs->block_end(b));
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
  bodies_dissipated_ = 0.0;  // the body-wall and body-body contacts' (energy ledger)
  with_law(t, [&]<LawTerms all_terms, LawPolicy law>() {
    // (no rolling resistance between a body and a wall or another body: a few contacts of the
    // rock, kept without a rolling history)
    constexpr LawTerms terms{all_terms.deformability, all_terms.critical_damping,
                             all_terms.energy_ledger, false};
    // body-wall (a kinematic body and a wall both have their motion prescribed: no contact)
    for (auto& b : bodies_) {
      if (b.kinematic) {
        std::fill(b.wall_shear.begin(), b.wall_shear.end(), Vec3d{});
        continue;
      }
      for (std::size_t k = 0; k < b.sphere_count(); ++k) {  // a clump: each pebble
        const BodySphere sphere = b.sphere(k);
        const SphereState<double> a{sphere.position, sphere.velocity, b.spin, sphere.radius,
                                    b.inv_mass()};
        for (std::size_t w = 0; w < planes_.size(); ++w) {
          double gap;
          const Plane pl = planes_[w].seen_from(sphere.position, gap);
          const PairOutput<double> out = sphere_plane_contact<double, terms, law>(
              a, pl.point, pl.normal, params_of(table_(b.material, pl.material)),
              b.wall_shear[k * planes_.size() + w], dt, pl.velocity);
          b.wall_force += out.force;
          b.wall_contacts += out.half_overlap > 0.0;
          b.contact_torque += (sphere.radius - out.half_overlap) * out.moment;
          if (b.is_clump()) b.contact_torque += cross(sphere.position - b.position, out.force);
          body_wall_reaction_[w] -= out.force;
          bodies_dissipated_ += out.dissipated;
        }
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
        if (a.is_clump() || b.is_clump()) {  // their bounding spheres touch: do their spheres?
          for (std::size_t p = 0; p < a.sphere_count(); ++p)
            for (std::size_t q = 0; q < b.sphere_count(); ++q) {
              const BodySphere sa = a.sphere(p), sb = b.sphere(q);
              const double touch = sa.radius + sb.radius;
              if (norm2(sb.position - sa.position) < touch * touch)
                throw Error("large bodies " + std::to_string(a.id) + " and " +
                            std::to_string(b.id) +
                            " meet: contacts between a clump and another large body are not "
                            "modelled");
            }
          continue;
        }
        Vec3d& shear = body_pair_shear_[{a.id, b.id}];
        const PairOutput<double> out = sphere_sphere_contact<double, terms, law>(
            SphereState<double>{a.position, a.velocity, a.spin, a.radius, a.inv_mass()},
            SphereState<double>{b.position, b.velocity, b.spin, b.radius, b.inv_mass()},
            params_of(table_(a.material, b.material)), shear, dt);
        a.body_force += out.force, b.body_force -= out.force;
        a.contact_torque += (a.radius - out.half_overlap) * out.moment;
        b.contact_torque += (b.radius - out.half_overlap) * out.moment;
        bodies_dissipated_ += out.dissipated;
      }
  });
  // The resultant, summed in the same order for every body: sand, then walls, then bodies.
  for (auto& b : bodies_) b.contact_force = b.sand_force + b.wall_force + b.body_force;
  times_.bodies += seconds_since(t0);
}

}  // namespace dem
