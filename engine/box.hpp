#pragma once
#include "kernels/vec3.hpp"

namespace dem {

// An axis-aligned box. The simulated domain is one: it could later be one subdomain of a
// decomposition, with ghost particles in a halo at its faces (the cell grid clamps, so
// particles slightly outside are still found).
struct Box {
  Vec3d lower, upper;
  Vec3d extent() const { return upper - lower; }
  bool contains(const Vec3d& p) const {
    return p.x >= lower.x && p.x <= upper.x && p.y >= lower.y && p.y <= upper.y && p.z >= lower.z &&
           p.z <= upper.z;
  }
};

}  // namespace dem
