#pragma once
// Per material pair contact parameters, symmetric. Set from physical quantities:
// the deformability rule (E*, kappa) or stiffnesses given directly (kn, ks).
#include <cstdint>
#include <string>
#include <vector>

#include "errors.hpp"
#include "kernels/contact_params.hpp"

namespace dem {

class ContactTable {
 public:
  explicit ContactTable(int materials = 1)
      : n_(materials), table_(std::size_t(materials) * std::size_t(materials)) {}

  int materials() const { return n_; }
  void resize(int materials);
  void set(int a, int b, const PairParams& p);
  const PairParams& operator()(int a, int b) const {
    return table_[std::size_t(a) * std::size_t(n_) + std::size_t(b)];
  }
  const PairParams* data() const { return table_.data(); }
  bool uniform() const;  // every pair has the same parameters: kernels may broadcast
  bool rolls() const;    // some pair resists rolling (rolling_friction > 0)
  // How the law treats its edge cases, for every pair (kernels/contact_law.hpp): the spec's.
  const LawPolicy& law() const { return law_; }
  void set_law(const LawPolicy& law);  // (refused with rolling resistance but for the spec's)

 private:
  int n_;
  std::vector<PairParams> table_;
  LawPolicy law_{};
};

// Time-step estimate: the fastest single-contact oscillation, sqrt(m/k), with k the stiffest
// contact a sphere of this material and radius can have (any partner material; the deformability
// rule at its stiffest geometry, against a wall: rbar = L = r; rotation counts as 2.5 ks since
// I = 2/5 m r^2). Several contacts at once shorten it, hence the safety factors. 0: no stiffness.
double stiffest_contact(const ContactTable& t, int material, double radius);
double critical_time_step(double mass, double stiffness);  // sqrt(m / k); inf for k = 0

// The step a run takes when none is given, as a fraction of the estimate (the largest allowed
// is SimulationConfig::time_step_safety, 0.3).
inline constexpr double kDefaultTimeStepFraction = 0.25;

}  // namespace dem
