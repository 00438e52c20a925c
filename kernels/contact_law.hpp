#pragma once
// The linear contact law (spec section 2-3), written once and templated on the number type T
// (`double` or `xsimd::batch<double>`). Every contact type (ball-ball, ball-wall, ball-large
// body) reduces its geometry to a ContactPoint and calls linear_contact().
//
// Sign conventions: `normal` is the unit vector from the body ("self") to its partner;
// `relative_velocity` is v_partner - v_self at the contact point; the returned force acts on self.
#include "simd_ops.hpp"
#include "vec3.hpp"

namespace dem {

template <class T>
struct ContactPoint {
  Vec3<T> normal;             // unit, self -> partner
  T overlap;                  // g = r1 + r2 - d (> 0 in contact), m
  Vec3<T> relative_velocity;  // v_partner - v_self at the contact point, m/s
};

template <class T>
struct ContactCoefficients {
  T normal_stiffness;  // kn, N/m
  T shear_stiffness;   // ks, N/m
  T friction;          // mu
  T normal_damping;    // cn = 2 beta_n sqrt(m_c kn), N s/m
  T shear_damping;     // cs = 2 beta_s sqrt(m_c ks), N s/m
};

template <class T>
struct ContactForce {
  Vec3<T> force;  // total force on self, N
  Vec3<T> shear;  // its tangential part (acts at the contact point: produces the torques), N
};

// Stiffness from the pair's parameters. Deformability rule (PFC): kn = pi rbar^2 E* / L; given
// stiffness: kn = kn0. Both are one expression: the unused term is zero in the table.
template <class T>
struct StiffnessRule {
  T kn0, ks0, estar, inv_kappa;
  bool operator==(const StiffnessRule&) const = default;
};
template <class T>
inline void pair_stiffness(const StiffnessRule<T>& rule, const T& rbar, const T& length, T& kn,
                           T& ks) {
  const T deform = T(3.14159265358979323846) * rbar * rbar * rule.estar / length;  // pi rbar^2 E*/L
  kn = rule.kn0 + deform;
  ks = rule.ks0 + deform * rule.inv_kappa;
}

// Dashpot coefficient: c = 2 beta sqrt(m_c k) (critical damping ratio beta, PFC) plus
// m_c gamma (mass-proportional, LAMMPS gran/hooke's gamma in 1/s). Either term may be zero.
template <class T>
inline T dashpot_coefficient(const T& beta, const T& gamma, const T& contact_mass,
                             const T& stiffness) {
  return T(2.0) * beta * simd::sqrt(contact_mass * stiffness) + gamma * contact_mass;
}

// Rotate the stored shear force into the current tangent plane, keeping its magnitude.
template <class T>
[[gnu::always_inline]] inline Vec3<T> rotate_into_tangent_plane(const Vec3<T>& shear,
                                                                const Vec3<T>& normal) {
  const T along = dot(shear, normal);
  const Vec3<T> projected = shear - along * normal;
  const T old2 = norm2(shear);
  const T new2 = norm2(projected);
  const T scale =
      simd::select(new2 > T(0.0), simd::sqrt(old2 / simd::max(new2, T(1e-300))), T(0.0));
  return scale * projected;
}

// One contact, one step. Reads the contact point, the coefficients and the stored shear spring;
// updates the shear spring (zeroed when the contact is open); returns the force on self.
template <class T>
[[gnu::always_inline]] inline ContactForce<T> linear_contact(const ContactPoint<T>& c,
                                                             const ContactCoefficients<T>& k,
                                                             Vec3<T>& shear_spring, const T& dt) {
  using simd::select;
  const auto touching = c.overlap > T(0.0);
  const T vn = dot(c.relative_velocity, c.normal);  // > 0: separating
  const Vec3<T> vt = c.relative_velocity - vn * c.normal;

  // Normal: Fn = kn g - cn vn, never tensile (Fn >= 0).
  const T elastic_normal = k.normal_stiffness * c.overlap;
  const T normal = simd::max(elastic_normal - k.normal_damping * vn, T(0.0));

  // Shear spring: Fs <- rot(Fs) + ks * vt dt (the partner drags self along vt); Coulomb: |Fs| <= mu
  // kn g.
  Vec3<T> spring =
      rotate_into_tangent_plane(shear_spring, c.normal) + (k.shear_stiffness * dt) * vt;
  const T limit = k.friction * elastic_normal;
  const T spring2 = norm2(spring);
  const auto slipping = spring2 > limit * limit;
  const T slip_scale = select(slipping, limit / simd::sqrt(simd::max(spring2, T(1e-300))), T(1.0));
  spring *= slip_scale;
  const T keep = select(touching, T(1.0), T(0.0));
  spring *= keep;  // an open contact drops its history
  shear_spring = spring;

  // Shear dashpot (off while slipping, as PFC's default dashpot mode).
  const T dash = select(slipping, T(0.0), k.shear_damping) * keep;
  const Vec3<T> shear = spring + dash * vt;
  const T fn = normal * keep;
  return {shear - fn * c.normal, shear};
}

}  // namespace dem
