#pragma once
// Parameters of the linear law for one pair of materials (SI units).
#include "contact_law.hpp"

namespace dem {

struct PairParams {
  StiffnessRule<double> stiffness{0.0, 0.0, 0.0, 0.0};
  double friction = 0.5;      // Coulomb coefficient mu
  double normal_beta = 0.0;   // critical damping ratio of the normal dashpot
  double shear_beta = 0.0;    // critical damping ratio of the shear dashpot
  double normal_gamma = 0.0;  // mass-proportional normal damping (LAMMPS gamma_n), 1/s
  double shear_gamma = 0.0;   // mass-proportional shear damping (LAMMPS gamma_t), 1/s
  // PFC's rolling resistance (rrlinear): kr = ks rbar^2, |Mr| <= mu_r rbar kn g (0: off)
  double rolling_friction = 0.0;

  // PFC deformability rule: kn = pi rbar^2 E*/L, ks = kn/kappa.
  static PairParams deformability(double estar, double kappa, double mu, double beta_n = 0.0,
                                  double beta_s = 0.0) {
    return {{0.0, 0.0, estar, 1.0 / kappa}, mu, beta_n, beta_s, 0.0, 0.0, 0.0};
  }
  // Stiffnesses given directly (the peers' scripts: kn = 2e6, ks = 2e5 N/m).
  static PairParams given(double kn, double ks, double mu, double beta_n = 0.0,
                          double beta_s = 0.0) {
    return {{kn, ks, 0.0, 0.0}, mu, beta_n, beta_s, 0.0, 0.0, 0.0};
  }
  // Dashpots as LAMMPS gran/hooke: c = m_c * gamma.
  PairParams with_mass_damping(double gamma_n, double gamma_t) const {
    PairParams p = *this;
    p.normal_gamma = gamma_n, p.shear_gamma = gamma_t;
    return p;
  }
  PairParams with_rolling_friction(double mu_r) const {
    PairParams p = *this;
    p.rolling_friction = mu_r;
    return p;
  }
  bool operator==(const PairParams&) const = default;
};

}  // namespace dem
