#pragma once
// Mass properties of a rigid clump of pebbles: each pebble a solid sphere carrying its share of
// the clump's mass by volume (overlaps count in each: PFC's sum over the pebbles).
#include <vector>

#include "kernels/vec3.hpp"
#include "rotation.hpp"

namespace dem {

struct ClumpInertia {
  Vec3d centre;            // centre of mass, m
  Quaternion orientation;  // the principal axes (body frame) -> space
  Vec3d principal;         // principal moments about them, ascending, kg m^2
};

// centres and radii of the pebbles (the same count, radii > 0), the clump's mass.
ClumpInertia clump_inertia(const std::vector<Vec3d>& centres, const std::vector<double>& radii,
                           double mass);

}  // namespace dem
