#pragma once
// Structure-of-arrays store of the sand spheres: one contiguous, cache-line aligned array per
// field. The order of the particles changes at every neighbour rebuild (Morton order); the
// stable `id` travels with each particle, and nothing outside the engine keeps an index.
#include <cstdint>

#include "aligned.hpp"
#include "kernels/vec3.hpp"

namespace dem {

using ParticleId = std::uint32_t;

struct ParticleStore {
  AlignedVector<double> x, y, z;          // position, m
  AlignedVector<double> vx, vy, vz;       // velocity, m/s
  AlignedVector<double> wx, wy, wz;       // angular velocity, rad/s
  AlignedVector<double> fx, fy, fz;       // force of the last evaluation (damped), N
  AlignedVector<double> tx, ty, tz;       // torque of the last evaluation (damped), N m
  AlignedVector<double> radius;           // m
  AlignedVector<double> inv_mass;         // 1/kg
  AlignedVector<double> inv_inertia;      // 1/(kg m^2), solid sphere: I = 2/5 m r^2
  AlignedVector<std::uint16_t> material;  // index into the contact table
  AlignedVector<ParticleId> id;           // stable id, survives re-ordering

  // Calls f(array) for every field, so resizing and permuting never forget one.
  template <class F>
  void for_each_field(F&& f) {
    for (auto* a : {&x, &y, &z, &vx, &vy, &vz, &wx, &wy, &wz, &fx, &fy, &fz, &tx, &ty, &tz, &radius,
                    &inv_mass, &inv_inertia})
      f(*a);
    f(material);
    f(id);
  }

  std::size_t size() const { return x.size(); }
  Vec3d position(std::size_t i) const { return {x[i], y[i], z[i]}; }
  Vec3d velocity(std::size_t i) const { return {vx[i], vy[i], vz[i]}; }
  Vec3d angular_velocity(std::size_t i) const { return {wx[i], wy[i], wz[i]}; }
  Vec3d force(std::size_t i) const { return {fx[i], fy[i], fz[i]}; }
  double mass(std::size_t i) const { return 1.0 / inv_mass[i]; }
};

// Where the neighbour lists saw each particle (its position when it was last listed, which a
// partial rebuild keeps for the particles it does not search again), with the radii.
struct ListedCentres {
  const double *x, *y, *z, *radius;
  Vec3d position(std::size_t i) const { return {x[i], y[i], z[i]}; }
};

}  // namespace dem
