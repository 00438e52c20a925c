#pragma once
// Geometry and relative motion of the three contact types, templated on the number type.
// Each returns the ContactPoint the law needs plus the lever arms for the torques.
#include <cstdint>

#include "contact_law.hpp"
#include "contact_params.hpp"
#include "transpose.hpp"
#include "views.hpp"

namespace dem {

template <class T>
struct SphereState {
  Vec3<T> position, velocity, spin;
  T radius, inv_mass;
};

// Particle p's state from the store's arrays (the scalar contact loops).
inline SphereState<double> sphere_at(const SphereArrays& s, std::uint32_t p) {
  return {{s.x[p], s.y[p], s.z[p]},
          {s.vx[p], s.vy[p], s.vz[p]},
          {s.wx[p], s.wy[p], s.wz[p]},
          s.radius[p],
          s.inv_mass[p]};
}

#if XSIMD_WITH_AVX512F
// Eight particles' states from their packed rows (packed + kPackedStride * idx[l], three
// 4-double chunks [x y z r | v 1/m | w 0]), transposed in registers: no gathers.
[[gnu::always_inline]] inline SphereState<simd::Batch> load_packed_sphere(
    const double* packed, const std::uint32_t* idx) {
  using simd::Batch;
  Batch a[4], b[4], c[4];
  auto row = [&](int l) { return packed + kPackedStride * idx[l]; };
  simd::load_transposed([&](int l) { return row(l); }, a);
  simd::load_transposed([&](int l) { return row(l) + 4; }, b);
  simd::load_transposed([&](int l) { return row(l) + 8; }, c);
  return {{a[0], a[1], a[2]}, {b[0], b[1], b[2]}, {c[0], c[1], c[2]}, a[3], b[3]};
}
#endif

template <class T>
struct ParamsOf {  // PairParams with every member broadcast/gathered to T
  StiffnessRule<T> stiffness;
  T friction, normal_beta, shear_beta, normal_gamma, shear_gamma;
  T rolling_friction;  // mu_r (read only by the kernels with LawTerms::rolling)
};
inline ParamsOf<double> params_of(const PairParams& p) {
  return {p.stiffness,    p.friction,    p.normal_beta,     p.shear_beta,
          p.normal_gamma, p.shear_gamma, p.rolling_friction};
}
// For a batch: one table entry in every lane, or each lane's own entry (lane[l]).
inline ParamsOf<simd::Batch> broadcast_params(const PairParams& q) {
  using simd::Batch;
  return {{Batch(q.stiffness.kn0), Batch(q.stiffness.ks0), Batch(q.stiffness.estar),
           Batch(q.stiffness.inv_kappa)},
          Batch(q.friction),
          Batch(q.normal_beta),
          Batch(q.shear_beta),
          Batch(q.normal_gamma),
          Batch(q.shear_gamma),
          Batch(q.rolling_friction)};
}
inline ParamsOf<simd::Batch> lane_params(const PairParams* const* lane) {
  using simd::Batch;
  alignas(64) double v[10][Batch::size];
  for (std::size_t l = 0; l < Batch::size; ++l) {
    const PairParams& q = *lane[l];
    v[0][l] = q.stiffness.kn0, v[1][l] = q.stiffness.ks0, v[2][l] = q.stiffness.estar;
    v[3][l] = q.stiffness.inv_kappa, v[4][l] = q.friction, v[5][l] = q.normal_beta,
    v[6][l] = q.shear_beta, v[7][l] = q.normal_gamma, v[8][l] = q.shear_gamma;
    v[9][l] = q.rolling_friction;
  }
  auto b = [&](int k) { return Batch::load_aligned(v[k]); };
  return {{b(0), b(1), b(2), b(3)}, b(4), b(5), b(6), b(7), b(8), b(9)};
}

// What a pair kernel stores per contact: the force on the first body, the moment direction
// n x Fs (torque on either body = its arm * moment) and half the overlap (arm = r - g/2).
template <class T>
struct PairOutput {
  Vec3<T> force;
  Vec3<T> moment;
  T half_overlap;
  T dissipated = T(0.0);  // J over the step, with the energy ledger (LawTerms); else 0
  // With LawTerms::rolling: the rolling resistance moment on the first body (the partner
  // takes -rolling), N m, added to its torque as it is (no lever arm); else zero.
  Vec3<T> rolling{T(0.0), T(0.0), T(0.0)};
};

// The law's optional terms a kernel evaluates. One specialised for a table that does not use a
// term gives the same numbers bitwise: an unused term adds exactly zero (kn0 + 0; 0 + m_c gamma).
// The energy ledger is an output only: the forces are the same with it or without.
struct LawTerms {
  bool deformability = true;     // kn = kn0 + pi rbar^2 E*/L, ks likewise (else kn0, ks0)
  bool critical_damping = true;  // c = 2 beta sqrt(m_c k) + m_c gamma (else m_c gamma)
  bool energy_ledger = false;    // also each contact's dissipated energy (PairOutput::dissipated)
  bool rolling = false;          // PFC's rolling resistance (rolling_resistance(); a history)
};
inline LawTerms terms_used(const PairParams& p) {
  return {p.stiffness.estar != 0.0, p.normal_beta != 0.0 || p.shear_beta != 0.0};
}
// Whether any pair of a table resists rolling (its kernels then carry the rolling springs).
inline bool table_rolls(const ParamTable& t) {
  for (int k = 0; k < t.materials * t.materials; ++k)
    if (t.pairs[k].rolling_friction != 0.0) return true;
  return false;
}

// Calls f.template operator()<terms, law>() with what a table's kernels evaluate as compile-time
// constants: its law policy (t.law), the energy ledger where t asks for it, and the terms its
// parameters use: for a uniform table of the peers' model under the spec's law (given stiffness,
// no critical damping) a specialised path, for any other all the terms; a table with rolling
// resistance (t.rolling) all the terms and the rolling springs. The specialised terms are only
// ever chosen for a uniform table.
template <class F>
void with_law(const ParamTable& t, F&& f) {
  const auto ledger = [&]<LawTerms terms, LawPolicy law>() {
    if (t.energy_ledger)
      f.template
      operator()<LawTerms{terms.deformability, terms.critical_damping, true, terms.rolling}, law>();
    else
      f.template operator()<terms, law>();
  };
  constexpr LawTerms kAll{}, kGivenStiffnessNoCriticalDamping{false, false},
      kRolling{true, true, false, true};
  if (t.rolling)  // (only under the spec's law: the simulation refuses another)
    ledger.template operator()<kRolling, kSpecLaw>();
  else if (t.law != kSpecLaw)
    with_law_policy(t.law, [&]<LawPolicy law>() { ledger.template operator()<kAll, law>(); });
  else if (const LawTerms used = terms_used(t.pairs[0]);
           t.uniform && !used.deformability && !used.critical_damping)
    ledger.template operator()<kGivenStiffnessNoCriticalDamping, kSpecLaw>();
  else
    ledger.template operator()<kAll, kSpecLaw>();
}

// The law's coefficients for a contact of rbar, length L (the deformability rule's) and contact
// mass m_c, with only the terms `terms` evaluated.
template <class T, LawTerms terms>
[[gnu::always_inline]] inline ContactCoefficients<T> contact_coefficients(const ParamsOf<T>& p,
                                                                          const T& rbar,
                                                                          const T& length,
                                                                          const T& contact_mass) {
  T kn = p.stiffness.kn0, ks = p.stiffness.ks0;
  if constexpr (terms.deformability) pair_stiffness(p.stiffness, rbar, length, kn, ks);
  auto dashpot = [&](const T& beta, const T& gamma, const T& stiffness) {
    if constexpr (terms.critical_damping)
      return dashpot_coefficient(beta, gamma, contact_mass, stiffness);
    else
      return gamma * contact_mass;
  };
  return {kn, ks, p.friction, dashpot(p.normal_beta, p.normal_gamma, kn),
          dashpot(p.shear_beta, p.shear_gamma, ks)};
}

// The rolling resistance of a contact of rolling radius rbar (rolling_resistance()) added to its
// output: kr = ks rbar^2, the cap mu_r rbar kn g.
template <LawTerms terms, class T>
[[gnu::always_inline]] inline void add_rolling(const ParamsOf<T>& p,
                                               const ContactCoefficients<T>& k, const T& rbar,
                                               const T& overlap, const Vec3<T>& n,
                                               const Vec3<T>& relative_spin,
                                               Vec3<T>& rolling_spring, const T& dt,
                                               PairOutput<T>& out) {
  const auto touching = overlap > T(0.0);
  const RollingContact<T> c{
      k.shear_stiffness * rbar * rbar,
      p.rolling_friction * rbar * k.normal_stiffness * simd::max(overlap, T(0.0)),
      simd::select(touching, T(1.0), T(0.0))};
  T dissipated(0.0);
  out.rolling =
      rolling_resistance<terms.energy_ledger>(n, relative_spin, c, rolling_spring, dt, &dissipated);
  if constexpr (terms.energy_ledger) out.dissipated = out.dissipated + dissipated;
}

// Ball-ball. Contact point in the middle of the overlap: arm_a = ra - g/2 along n (a -> b).
// Always inlined (with the law): called out of line, its 8-lane states and outputs went through
// the stack; inlined, the pair kernel was 6 % faster (docs/PERFORMANCE.md).
// The deformability rule's geometry for a ball-ball contact: PFC's ball-ball (rbar = min r,
// L = r1 + r2), or a as against a facet (rbar = L = r_a: a grain on a large body read as a wall).
enum class BallBallRule : std::uint8_t { ball, a_on_facet };
template <class T, LawTerms terms = LawTerms{}, LawPolicy law = kSpecLaw>
[[gnu::always_inline]] inline PairOutput<T> sphere_sphere_contact(
    const SphereState<T>& a, const SphereState<T>& b, const ParamsOf<T>& p, Vec3<T>& shear_spring,
    const T& dt, BallBallRule rule = BallBallRule::ball, Vec3<T>* rolling_spring = nullptr) {
  const Vec3<T> branch = b.position - a.position;
  const T d2 = norm2(branch);
  const T distance = simd::max(simd::sqrt(d2), T(1e-300));
  const T inv_d = T(1.0) / distance;
  const Vec3<T> n = inv_d * branch;
  const T overlap = a.radius + b.radius - distance;  // g = r1 + r2 - d
  const T half = T(0.5) * overlap;
  const T arm_a = a.radius - half, arm_b = b.radius - half;
  // v_c = v + w x (contact point - centre), so vb_c - va_c = dv - (arm_a wa + arm_b wb) x n, and
  // its normal part is dv . n (the spins' terms are tangential). Both, and the spring's turn,
  // are made from the branch vector d n: they need not wait for n (the kernel's speed is bound
  // by its chain of dependent operations; docs/PERFORMANCE.md).
  const Vec3<T> dv = b.velocity - a.velocity;
  const Vec3<T> relative = dv - inv_d * cross(arm_a * a.spin + arm_b * b.spin, branch);
  const T vn = inv_d * dot(dv, branch);
  const SpringTurn<T> turn = spring_turn(shear_spring, branch, d2, inv_d);
  const T contact_mass = T(1.0) / (a.inv_mass + b.inv_mass);  // m_c = m1 m2/(m1+m2)
  const bool facet = rule == BallBallRule::a_on_facet;
  const ContactCoefficients<T> k =
      contact_coefficients<T, terms>(p, facet ? a.radius : simd::min(a.radius, b.radius),
                                     facet ? a.radius : a.radius + b.radius, contact_mass);
  const ContactForce<T> f = linear_contact<law, terms.energy_ledger>(
      ContactPoint<T>{n, overlap, relative}, vn, turn, k, shear_spring, dt);
  PairOutput<T> out{f.force, f.moment, half, f.dissipated};
  if constexpr (terms.rolling) {  // rrlinear's rbar = r1 r2 / (r1 + r2); against a facet r_a
    const T rbar = facet ? a.radius : a.radius * b.radius / (a.radius + b.radius);
    add_rolling<terms>(p, k, rbar, overlap, n, b.spin - a.spin, *rolling_spring, dt, out);
  }
  return out;
}

// Ball-plane. The plane (point, unit normal into the domain) is fixed; rbar = r, L = r.
template <class T, LawTerms terms = LawTerms{}, LawPolicy law = kSpecLaw>
[[gnu::always_inline]] inline PairOutput<T> sphere_plane_contact(
    const SphereState<T>& a, const Vec3<T>& plane_point, const Vec3<T>& plane_normal,
    const ParamsOf<T>& p, Vec3<T>& shear_spring, const T& dt, const Vec3<T>& plane_velocity = {},
    Vec3<T>* rolling_spring = nullptr) {
  const T distance = dot(a.position - plane_point, plane_normal);
  const T overlap = a.radius - distance;  // g = r - signed distance
  const T half = T(0.5) * overlap;
  const Vec3<T> n = -plane_normal;  // self -> wall
  const T arm = a.radius - half;
  const Vec3<T> va = a.velocity + cross(a.spin, arm * n);
  const T contact_mass = T(1.0) / a.inv_mass;  // m_c = m against a wall
  const ContactCoefficients<T> k =
      contact_coefficients<T, terms>(p, a.radius, a.radius, contact_mass);
  const ContactForce<T> f = linear_contact<law, terms.energy_ledger>(
      ContactPoint<T>{n, overlap, plane_velocity - va}, k, shear_spring, dt);
  PairOutput<T> out{f.force, f.moment, half, f.dissipated};
  if constexpr (terms.rolling)  // rbar = r; the wall does not spin
    add_rolling<terms>(p, k, a.radius, overlap, n, -a.spin, *rolling_spring, dt, out);
  return out;
}

}  // namespace dem
