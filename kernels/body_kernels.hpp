#pragma once
// The sand-body contact kernel: the law on every entry of the large bodies' candidate lists (a
// grain against a rigid sphere many times its size), one by one: a rock has a few hundred.
#include <cstddef>
#include <cstdint>

#include "deepest_overlap.hpp"
#include "vec3.hpp"
#include "views.hpp"

namespace dem {

struct BodyKinematics {  // what the law needs of a large body
  Vec3d position, velocity, spin;
  double radius, inv_mass;  // inv_mass 0: kinematic (the contact mass is the grain's)
  int material;
  bool facet_stiffness;  // the deformability rule as against a wall (BallBallRule::a_on_facet)
  std::uint32_t id;
};

// One entry per sand-body candidate contact, sorted by grain: what the kernel reads (grain,
// body index, stored spring) and writes (the spring, the force and torque on the grain, the
// torque on the body, whether they touch, |Fn|, and the energy dissipated with the ledger).
struct BodyEntries {
  std::size_t count;
  const std::uint32_t* sand;
  const std::uint32_t* body;
  double *shear_x, *shear_y, *shear_z;
  double *force_x, *force_y, *force_z, *torque_x, *torque_y, *torque_z;
  double *body_torque_x, *body_torque_y, *body_torque_z;
  char* touching;
  double* normal_magnitude;
  double* dissipated;
  double *roll_x, *roll_y, *roll_z;  // rolling springs on the grain (N m; ParamTable::rolling)
};

// Every entry; returns the deepest contact (for the guard; partner: the body's id).
DeepestOverlap body_forces(const SphereArrays& s, const BodyEntries& entries,
                           const BodyKinematics* bodies, const ParamTable& t, double dt);

}  // namespace dem
