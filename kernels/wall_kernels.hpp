#pragma once
// The sand-wall contact kernels: the law on every entry of a sand-wall contact list, W entries
// at a time through the batched law where every wall is a whole plane, one by one (a disc's rim
// needs its own geometry) otherwise.
#include <cstddef>
#include <cstdint>

#include "deepest_overlap.hpp"
#include "plane.hpp"
#include "views.hpp"

namespace dem {

// One entry per sand-wall candidate contact, sorted by particle then wall: what the kernel reads
// (particle, wall, the stored spring) and writes (the spring, the force and torque on the grain,
// the energy it dissipated, with the energy ledger).
struct WallEntries {
  std::size_t count;
  const std::uint32_t* particle;
  const std::uint16_t* wall;
  double *shear_x, *shear_y, *shear_z;
  double *force_x, *force_y, *force_z, *torque_x, *torque_y, *torque_z;
  double* dissipated;
  double *roll_x, *roll_y, *roll_z;  // rolling springs on the grain (N m; ParamTable::rolling)
};

struct PlaneList {  // the walls, indexed by WallEntries::wall
  const Plane* data;
  std::size_t size;
  const Plane& operator[](std::size_t w) const { return data[w]; }
  const Plane* begin() const { return data; }
  const Plane* end() const { return data + size; }
};

// Entries [begin, end); returns the deepest of their contacts (for the guard; partner: the wall).
DeepestOverlap wall_forces(const SphereArrays& s, const WallEntries& entries,
                           const PlaneList& planes, const ParamTable& t, double dt,
                           std::size_t begin, std::size_t end);
// The same one by one (the reference; any wall).
DeepestOverlap wall_forces_scalar(const SphereArrays& s, const WallEntries& entries,
                                  const PlaneList& planes, const ParamTable& t, double dt,
                                  std::size_t begin, std::size_t end);

}  // namespace dem
