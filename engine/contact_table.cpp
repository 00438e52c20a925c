#include "contact_table.hpp"

#include <algorithm>
#include <cmath>

namespace dem {

void ContactTable::resize(int materials) {
  if (materials < 1) throw Error("contact table: at least one material");
  ContactTable t(materials);
  for (int a = 0; a < std::min(n_, materials); ++a)
    for (int b = 0; b < std::min(n_, materials); ++b)
      t.table_[std::size_t(a) * std::size_t(materials) + std::size_t(b)] = (*this)(a, b);
  *this = t;
}

void ContactTable::set(int a, int b, const PairParams& p) {
  if (a < 0 || b < 0 || a >= n_ || b >= n_)
    throw Error("contact table: material pair (" + std::to_string(a) + ", " + std::to_string(b) +
                ") outside the " + std::to_string(n_) + " materials");
  for (double v :
       {p.stiffness.kn0, p.stiffness.ks0, p.stiffness.estar, p.stiffness.inv_kappa, p.friction,
        p.normal_beta, p.shear_beta, p.normal_gamma, p.shear_gamma, p.rolling_friction})
    if (!std::isfinite(v)) throw Error("contact table: a parameter is not a finite number");
  if (p.stiffness.kn0 < 0 || p.stiffness.ks0 < 0 || p.stiffness.estar < 0 ||
      p.stiffness.inv_kappa < 0)
    throw Error("contact table: stiffness parameters must not be negative");
  if (p.stiffness.kn0 == 0 && p.stiffness.estar == 0)
    throw Error("contact table: normal stiffness is zero (give kn or E*)");
  if (p.friction < 0) throw Error("contact table: friction must not be negative");
  if (p.normal_beta < 0 || p.normal_beta >= 1 || p.shear_beta < 0 || p.shear_beta >= 1)
    throw Error("contact table: damping ratios must be in [0, 1)");
  if (p.normal_gamma < 0 || p.shear_gamma < 0)
    throw Error("contact table: damping rates must not be negative");
  if (p.rolling_friction < 0) throw Error("contact table: rolling friction must not be negative");
  if (p.rolling_friction > 0 && law_ != kSpecLaw)
    throw Error("contact table: rolling resistance is implemented under the spec's law only");
  table_[std::size_t(a) * std::size_t(n_) + std::size_t(b)] = p;
  table_[std::size_t(b) * std::size_t(n_) + std::size_t(a)] = p;
}

bool ContactTable::rolls() const {
  return std::any_of(table_.begin(), table_.end(),
                     [](const PairParams& p) { return p.rolling_friction != 0.0; });
}

void ContactTable::set_law(const LawPolicy& law) {
  if (law != kSpecLaw && rolls())
    throw Error("contact table: rolling resistance is implemented under the spec's law only");
  law_ = law;
}

bool ContactTable::uniform() const {
  for (const auto& p : table_)
    if (!(p == table_[0])) return false;
  return true;
}

double stiffest_contact(const ContactTable& t, int material, double r) {
  double k = 0.0;
  for (int q = 0; q < t.materials(); ++q) {
    const PairParams& p = t(material, q);
    const double deform_ball = M_PI * r * p.stiffness.estar / 2.0;  // rbar = r, L = 2r
    const double deform_wall = M_PI * r * p.stiffness.estar;        // rbar = r, L = r
    const double kn = p.stiffness.kn0 + std::max(deform_ball, deform_wall);
    const double ks = p.stiffness.ks0 + std::max(deform_ball, deform_wall) * p.stiffness.inv_kappa;
    k = std::max({k, kn, 2.5 * ks});
  }
  return k;
}

double critical_time_step(double mass, double stiffness) {
  return stiffness > 0.0 ? std::sqrt(mass / stiffness) : INFINITY;
}

}  // namespace dem
