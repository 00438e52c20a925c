#include "body_kernels.hpp"

#include <algorithm>
#include <cmath>

#include "kinematics.hpp"

namespace dem {

DeepestOverlap body_forces(const SphereArrays& s, const BodyEntries& en,
                           const BodyKinematics* bodies, const ParamTable& t, double dt) {
  DeepestOverlap deepest;
  with_law(t, [&]<LawTerms terms, LawPolicy law>() {
    for (std::size_t e = 0; e < en.count; ++e) {
      const std::uint32_t p = en.sand[e];
      const BodyKinematics& lb = bodies[en.body[e]];
      const SphereState<double> a = sphere_at(s, p);
      const SphereState<double> b{lb.position, lb.velocity, lb.spin, lb.radius, lb.inv_mass};
      const ParamsOf<double> q = params_of(t.pairs[s.material[p] * t.materials + lb.material]);
      Vec3d shear{en.shear_x[e], en.shear_y[e], en.shear_z[e]}, roll{};
      if constexpr (terms.rolling) roll = {en.roll_x[e], en.roll_y[e], en.roll_z[e]};
      const PairOutput<double> out = sphere_sphere_contact<double, terms, law>(
          a, b, q, shear, dt, lb.facet_stiffness ? BallBallRule::a_on_facet : BallBallRule::ball,
          &roll);
      if constexpr (terms.rolling)
        en.roll_x[e] = roll.x, en.roll_y[e] = roll.y, en.roll_z[e] = roll.z;
      if constexpr (terms.energy_ledger) en.dissipated[e] = out.dissipated;
      en.shear_x[e] = shear.x, en.shear_y[e] = shear.y, en.shear_z[e] = shear.z;
      en.force_x[e] = out.force.x, en.force_y[e] = out.force.y, en.force_z[e] = out.force.z;
      const double arm_sand = s.radius[p] - out.half_overlap,
                   arm_body = lb.radius - out.half_overlap;
      en.torque_x[e] = arm_sand * out.moment.x, en.torque_y[e] = arm_sand * out.moment.y;
      en.torque_z[e] = arm_sand * out.moment.z;
      en.body_torque_x[e] = arm_body * out.moment.x, en.body_torque_y[e] = arm_body * out.moment.y;
      en.body_torque_z[e] = arm_body * out.moment.z;
      if constexpr (terms.rolling) {  // +Mr on the grain, -Mr on the body
        en.torque_x[e] += out.rolling.x, en.torque_y[e] += out.rolling.y;
        en.torque_z[e] += out.rolling.z;
        en.body_torque_x[e] -= out.rolling.x, en.body_torque_y[e] -= out.rolling.y;
        en.body_torque_z[e] -= out.rolling.z;
      }
      en.touching[e] = out.half_overlap > 0.0;
      // |Fn|: the force on the grain along the centre line (the normal pushes it off the body)
      const Vec3d branch = lb.position - Vec3d{s.x[p], s.y[p], s.z[p]};
      en.normal_magnitude[e] =
          en.touching[e] ? std::max(0.0, -dot(out.force, branch) / std::sqrt(norm2(branch))) : 0.0;
      deepest.take((2.0 * out.half_overlap) / s.radius[p], p, lb.id);
    }
  });
  return deepest;
}

}  // namespace dem
