#pragma once
// The linear contact law (spec section 2-3), written once and templated on the number type T
// (`double` or `xsimd::batch<double>`). Every contact type (ball-ball, ball-wall, ball-large
// body) reduces its geometry to a ContactPoint and calls linear_contact().
//
// Sign conventions: `normal` is the unit vector from the body ("self") to its partner;
// `relative_velocity` is v_partner - v_self at the contact point; the returned force acts on self.
#include <cstdint>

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
  Vec3<T> force;   // total force on self, N
  Vec3<T> shear;   // its tangential part (acts at the contact point: produces the torques), N
  Vec3<T> moment;  // n x shear: a body's torque is its lever arm (r - g/2) times this, N
  T dissipated = T(0.0);  // the energy the contact dissipated over the step (the ledger's), J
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

// The stored shear spring turned into the current tangent plane, keeping its magnitude:
// rot(s) = scale (s - (s.n) n), scale = |s| / |s - (s.n) n|.
template <class T>
struct SpringTurn {
  T along;  // s . n
  T scale;  // |s| / |s - (s.n) n| (0 where s has no tangential part)
};
// The turn from any vector `axis` along n (the branch vector, or n itself), its squared length
// and its inverse length: |axis|^2 |s - (s.n) n|^2 = |s|^2 |axis|^2 - (s.axis)^2, so the scale
// needs neither the square root of |axis|^2 nor n (the ball-ball kernel has it early in the
// chain of dependent operations that bounds its speed).
template <class T>
[[gnu::always_inline]] inline SpringTurn<T> spring_turn(const Vec3<T>& spring, const Vec3<T>& axis,
                                                        const T& axis2, const T& inv_axis) {
  const T full = norm2(spring) * axis2;    // |s|^2 |axis|^2
  const T projection = dot(spring, axis);  // |axis| (s . n)
  const T tangential = full - projection * projection;
  const T scale = simd::select(tangential > T(0.0),
                               simd::sqrt(full / simd::max(tangential, T(1e-300))), T(0.0));
  return {projection * inv_axis, scale};
}
template <class T>
[[gnu::always_inline]] inline Vec3<T> rotate_into_tangent_plane(const Vec3<T>& spring,
                                                                const Vec3<T>& normal) {
  const SpringTurn<T> turn = spring_turn(spring, normal, T(1.0), T(1.0));
  return turn.scale * (spring - turn.along * normal);
}

// Where codes differ on the linear law, each a compile-time choice of the kernels (with_law_policy
// below). The spec's (PFC's) is the default; the other value of each is LAMMPS's (pair granular:
// hooke, linear_history, without limit_damping). docs/VALIDATION.md measures what each changes.
enum class NormalForce : std::uint8_t {
  compressive,  // Fn = max(kn g - cn vn, 0): never tensile (the spec)
  tensile,      // Fn = kn g - cn vn: the dashpot pulls while the grains separate (LAMMPS)
};
enum class FrictionCap : std::uint8_t {
  elastic_spring,  // |Fs| <= mu kn g on the spring alone, no shear dashpot while slipping (the
                   // spec)
  damped_total,    // |Fs + Fd| <= mu |Fn|: spring and dashpot together, the damped normal (LAMMPS)
};
enum class SpringFrame : std::uint8_t {
  every_step,       // the spring turned into the tangent plane at every step (the spec)
  above_round_off,  // only where |s . n| > 1e-10 x the Coulomb limit (LAMMPS's EPSILON)
};
struct LawPolicy {
  NormalForce normal = NormalForce::compressive;
  FrictionCap friction = FrictionCap::elastic_spring;
  SpringFrame frame = SpringFrame::every_step;
  bool operator==(const LawPolicy&) const = default;
};
inline constexpr LawPolicy kSpecLaw{};
inline constexpr LawPolicy kLammpsLaw{NormalForce::tensile, FrictionCap::damped_total,
                                      SpringFrame::above_round_off};

// Calls f.template operator()<law>() with the policy p as a compile-time constant.
template <class F>
void with_law_policy(const LawPolicy& p, F&& f) {
  auto frame = [&]<NormalForce n, FrictionCap c>() {
    if (p.frame == SpringFrame::every_step)
      f.template operator()<LawPolicy{n, c, SpringFrame::every_step}>();
    else
      f.template operator()<LawPolicy{n, c, SpringFrame::above_round_off}>();
  };
  auto friction = [&]<NormalForce n>() {
    if (p.friction == FrictionCap::elastic_spring)
      frame.template operator()<n, FrictionCap::elastic_spring>();
    else
      frame.template operator()<n, FrictionCap::damped_total>();
  };
  if (p.normal == NormalForce::compressive)
    friction.template operator()<NormalForce::compressive>();
  else
    friction.template operator()<NormalForce::tensile>();
}

// Componentwise choice of two vectors.
template <class T>
[[gnu::always_inline]] inline Vec3<T> select3(const simd::Mask<T>& m, const Vec3<T>& a,
                                              const Vec3<T>& b) {
  return {simd::select(m, a.x, b.x), simd::select(m, a.y, b.y), simd::select(m, a.z, b.z)};
}

// The energy a contact dissipates over a step of dt (J), for the energy ledger: the normal
// dashpot's work, or the elastic energy a clipped normal force lets go, (kn g - Fn) vn dt; the
// shear dashpot's, (Fd . vt) dt; and what the spring took from the relative motion, (Fs0 + Fs)/2
// . vt dt, less what it stores of it, (|Fs|^2 - |Fs0|^2) / 2 ks: zero while it sticks, the
// Coulomb cap's share while it slips (Fs0 the stored spring, turned; Fs the new one). An opening
// contact loses its stored |Fs0|^2 / 2 ks.
template <class T>
[[gnu::always_inline]] inline T contact_dissipation(const T& keep, const T& elastic_normal,
                                                    const T& normal, const T& vn,
                                                    const Vec3<T>& damping, const Vec3<T>& vt,
                                                    const Vec3<T>& stored, const Vec3<T>& kept,
                                                    const T& ks, const T& dt) {
  const T inv_2ks = simd::select(ks > T(0.0), T(0.5) / simd::max(ks, T(1e-300)), T(0.0));
  const T stored2 = norm2(stored);
  const T spring = simd::select(
      keep > T(0.0), T(0.5) * dot(stored + kept, vt) * dt - (norm2(kept) - stored2) * inv_2ks,
      stored2 * inv_2ks);
  return (keep * (elastic_normal - normal) * vn + dot(damping, vt)) * dt + spring;
}

// One contact, one step. Reads the contact point, the coefficients and the stored shear spring;
// updates the shear spring (zeroed when the contact is open); returns the force on self. The
// caller gives the normal relative velocity vn = relative_velocity . normal and the spring's
// turn from what it has first (the ball-ball geometry has both before n). With `ledger`, also
// the energy it dissipates (contact_dissipation).
template <LawPolicy law = kSpecLaw, bool ledger = false, class T>
[[gnu::always_inline]] inline ContactForce<T> linear_contact(const ContactPoint<T>& c, const T& vn,
                                                             const SpringTurn<T>& turn,
                                                             const ContactCoefficients<T>& k,
                                                             Vec3<T>& shear_spring, const T& dt) {
  using simd::select;
  const auto touching = c.overlap > T(0.0);
  const Vec3<T> vt = c.relative_velocity - vn * c.normal;  // vn > 0: separating
  const T keep = select(touching, T(1.0), T(0.0));         // an open contact drops its history

  // Normal: Fn = kn g - cn vn; the spec's is never tensile (Fn >= 0).
  const T elastic_normal = k.normal_stiffness * c.overlap;
  T normal = elastic_normal - k.normal_damping * vn;
  if constexpr (law.normal == NormalForce::compressive) normal = simd::max(normal, T(0.0));
  const T fn = normal * keep;
  // Coulomb: mu kn g (the spec) or mu |Fn| (LAMMPS).
  const T limit = law.friction == FrictionCap::elastic_spring ? k.friction * elastic_normal
                                                              : k.friction * simd::abs(normal);

  // Shear spring: Fs <- rot(Fs) + ks * vt dt (the partner drags self along vt). LAMMPS turns it
  // only where its normal part is above round-off.
  SpringTurn<T> frame = turn;
  if constexpr (law.frame == SpringFrame::above_round_off) {
    const auto turns = simd::abs(turn.along) > T(1e-10) * limit;
    frame = {select(turns, turn.along, T(0.0)), select(turns, turn.scale, T(1.0))};
  }
  const Vec3<T> spring =
      frame.scale * (shear_spring - frame.along * c.normal) + (k.shear_stiffness * dt) * vt;

  if constexpr (law.friction == FrictionCap::elastic_spring) {
    const T spring2 = norm2(spring);
    const auto slipping = spring2 > limit * limit;
    // Shear dashpot (off while slipping, as PFC's default dashpot mode).
    const Vec3<T> damping = (select(slipping, T(0.0), k.shear_damping) * keep) * vt;
    // The spring's final factor (the Coulomb rescaling, mu kn g / |Fs|, and keep) comes last in
    // the chain of dependent operations; the force and moment are linear in it, so their other
    // parts are made while it is computed.
    const Vec3<T> rest_of_force = damping - fn * c.normal;
    const Vec3<T> spring_moment = cross(c.normal, spring),
                  damping_moment = cross(c.normal, damping);
    const T factor =
        select(slipping, limit / simd::sqrt(simd::max(spring2, T(1e-300))), T(1.0)) * keep;
    ContactForce<T> out{factor * spring + rest_of_force, factor * spring + damping,
                        factor * spring_moment + damping_moment};
    if constexpr (ledger)
      out.dissipated = contact_dissipation(keep, elastic_normal, normal, vn, damping, vt,
                                           frame.scale * (shear_spring - frame.along * c.normal),
                                           factor * spring, k.shear_stiffness, dt);
    shear_spring = factor * spring;
    return out;
  } else {
    // LAMMPS: Ft = Fs + cs vt capped at mu |Fn| as a whole; a slipping spring is set back to
    // what the capped force leaves after the dashpot (Fs = Ft - cs vt).
    const Vec3<T> damping = (k.shear_damping * keep) * vt;
    const Vec3<T> total = spring + damping;
    const T total2 = norm2(total);
    const auto slipping = total2 > limit * limit;
    const T factor =
        select(slipping, limit / simd::sqrt(simd::max(total2, T(1e-300))), T(1.0)) * keep;
    const Vec3<T> shear = factor * total;
    const Vec3<T> kept = keep * select3(slipping, shear - damping, spring);
    ContactForce<T> out{shear - fn * c.normal, shear, cross(c.normal, shear)};
    if constexpr (ledger)
      out.dissipated = contact_dissipation(keep, elastic_normal, normal, vn, damping, vt,
                                           frame.scale * (shear_spring - frame.along * c.normal),
                                           kept, k.shear_stiffness, dt);
    shear_spring = kept;
    return out;
  }
}
// PFC's rolling resistance (rrlinear), one contact, one step: a rolling spring on the relative
// bend rotation, kept in the tangent plane as the shear spring is,
//   Mr <- rot(Mr) + kr w_b dt,  w_b = w_rel - (w_rel . n) n,  kr = ks rbar^2,
// capped at |Mr| <= mu_r rbar kn g (the elastic normal force, as the spec's Coulomb cap);
// w_rel = w_partner - w_self. Returns the moment on self (the partner takes -Mr); zeroed with
// the contact open (keep = 0). With `ledger`, `dissipated` gets what the cap took of the work,
// and an opening contact's stored |Mr|^2 / 2 kr.
template <class T>
struct RollingContact {
  T stiffness;  // kr = ks rbar^2, N m/rad
  T limit;      // mu_r rbar kn g, N m
  T keep;       // 1 in contact, 0 open
};
template <bool ledger = false, class T>
[[gnu::always_inline]] inline Vec3<T> rolling_resistance(const Vec3<T>& normal,
                                                         const Vec3<T>& relative_spin,
                                                         const RollingContact<T>& c,
                                                         Vec3<T>& rolling_spring, const T& dt,
                                                         T* dissipated = nullptr) {
  const Vec3<T> stored = rotate_into_tangent_plane(rolling_spring, normal);
  const Vec3<T> bend = relative_spin - dot(relative_spin, normal) * normal;  // w_b
  const Vec3<T> spring = stored + (c.stiffness * dt) * bend;
  const T spring2 = norm2(spring);
  const T factor = simd::select(spring2 > c.limit * c.limit,
                                c.limit / simd::sqrt(simd::max(spring2, T(1e-300))), T(1.0)) *
                   c.keep;
  rolling_spring = factor * spring;
  if constexpr (ledger) {
    const T inv_2kr =
        simd::select(c.stiffness > T(0.0), T(0.5) / simd::max(c.stiffness, T(1e-300)), T(0.0));
    const T stored2 = norm2(stored);
    *dissipated = simd::select(c.keep > T(0.0),
                               T(0.5) * dot(stored + rolling_spring, bend) * dt -
                                   (norm2(rolling_spring) - stored2) * inv_2kr,
                               stored2 * inv_2kr);
  }
  return rolling_spring;
}

// The same where the caller has only the contact point (a wall, a test).
template <LawPolicy law = kSpecLaw, bool ledger = false, class T>
[[gnu::always_inline]] inline ContactForce<T> linear_contact(const ContactPoint<T>& c,
                                                             const ContactCoefficients<T>& k,
                                                             Vec3<T>& shear_spring, const T& dt) {
  return linear_contact<law, ledger>(c, dot(c.relative_velocity, c.normal),
                                     spring_turn(shear_spring, c.normal, T(1.0), T(1.0)), k,
                                     shear_spring, dt);
}

}  // namespace dem
