#pragma once
// Orientation of a rigid body (a clump) as a unit quaternion, and the rotation steps of its
// integrator. Value types; no state beyond the numbers.
#include <algorithm>
#include <cmath>

#include "kernels/vec3.hpp"

namespace dem {

struct Quaternion {  // w + x i + y j + z k, unit: a rotation body frame -> space
  double w = 1.0, x = 0.0, y = 0.0, z = 0.0;
  bool operator==(const Quaternion&) const = default;
};

inline Quaternion operator*(const Quaternion& a, const Quaternion& b) {
  return {
      a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
      a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

// v rotated by q (body -> space): v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z).
inline Vec3d rotate(const Quaternion& q, const Vec3d& v) {
  const Vec3d u{q.x, q.y, q.z};
  const Vec3d t = 2.0 * cross(u, v);
  return v + q.w * t + cross(u, t);
}
inline Vec3d rotate_back(const Quaternion& q, const Vec3d& v) {  // space -> body
  return rotate({q.w, -q.x, -q.y, -q.z}, v);
}

// q after a rotation at angular velocity w (space frame) for dt: exp(w dt / 2) q, normalised.
inline Quaternion rotated_by(const Quaternion& q, const Vec3d& w, double dt) {
  const double rate = std::sqrt(norm2(w)), angle = rate * dt;
  if (angle == 0.0) return q;
  const double s = std::sin(0.5 * angle) / rate;
  Quaternion r = Quaternion{std::cos(0.5 * angle), s * w.x, s * w.y, s * w.z} * q;
  const double n = std::sqrt(r.w * r.w + r.x * r.x + r.y * r.y + r.z * r.z);
  return {r.w / n, r.x / n, r.y / n, r.z / n};
}

// The angle (rad) of the rotation that takes a to b.
inline double angle_between(const Quaternion& a, const Quaternion& b) {
  const double c = std::abs(a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z);
  return 2.0 * std::acos(std::min(1.0, c));
}

// Angular momentum and velocity of a body of principal moments I (body frame) at orientation q:
// L = R I R^T w and back.
inline Vec3d angular_momentum(const Quaternion& q, const Vec3d& principal, const Vec3d& w) {
  const Vec3d b = rotate_back(q, w);
  return rotate(q, {principal.x * b.x, principal.y * b.y, principal.z * b.z});
}
inline Vec3d angular_velocity(const Quaternion& q, const Vec3d& principal, const Vec3d& L) {
  const Vec3d b = rotate_back(q, L);
  return rotate(q, {b.x / principal.x, b.y / principal.y, b.z / principal.z});
}

}  // namespace dem
