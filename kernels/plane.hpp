#pragma once
// A rigid wall's geometry: a whole plane or a disc (a loading plate), with a prescribed velocity.
#include <cmath>

#include "vec3.hpp"

namespace dem {

struct Plane {
  Vec3d point;   // any point of the plane (a disc: its centre), m
  Vec3d normal;  // unit normal pointing into the domain (a disc: towards the grains it pushes)
  int material = 0;
  double radius = 0.0;  // 0: the whole plane; > 0: a rigid disc of this radius (a loading plate)
  Vec3d velocity{};     // prescribed velocity (kinematic), m/s
  // The plane a sphere centred at c meets: the plane itself, or for a disc the tangent plane at
  // the disc's point nearest to c (its face, or its rim), with the normal towards c. `gap` is
  // the distance from c to that plane (to the disc as a set of points).
  Plane seen_from(const Vec3d& c, double& gap) const {
    if (radius == 0.0) {
      gap = dot(c - point, normal);
      return *this;
    }
    const Vec3d rel = c - point;
    const Vec3d in_plane = rel - dot(rel, normal) * normal;
    const double radial = std::sqrt(norm2(in_plane));
    const Vec3d nearest =
        radial <= radius ? point + in_plane : point + (radius / radial) * in_plane;
    const Vec3d d = c - nearest;
    gap = std::sqrt(norm2(d));
    Plane p = *this;
    p.point = nearest;
    p.normal = gap > 0.0 ? (1.0 / gap) * d : normal;
    return p;
  }
};

}  // namespace dem
