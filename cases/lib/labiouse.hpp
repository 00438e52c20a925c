#pragma once
// The engineering formula of spec section 7 and its multi-impact coefficient.
#include <vector>

namespace dem::cases {

// Labiouse et al. (1996): P_max = 1.765 M_E^(2/5) R^(1/5) (W H)^(3/5), in kN
// (M_E kN/m^2, R m, W kN, H m).
double labiouse_peak_force_kN(double me_kN_m2, double radius_m, double weight_kN, double height_m);

struct AlphaFit {
  double a = 0, b = 0, c = 0;     // alpha(t) = a - b c^t
  std::vector<double> residuals;  // alpha(t_i) - ratio_i, in input order
  double rms = 0, largest = 0;    // of the residuals
  int iterations = 0;
  double alpha(double t) const;
};

// Non-linear least squares (Levenberg-Marquardt, Eigen) of alpha(t) = a - b c^t to the
// points (t_i, ratio_i), with 0 < c < 1 (a coefficient that settles with the impact number;
// fitted through c = 1 / (1 + exp(-u))). Refuses (dem::Error) fewer than 3 points, fewer than 3 distinct t,
// non-finite values, or a fit that does not converge.
AlphaFit fit_alpha(const std::vector<double>& t, const std::vector<double>& ratio);

}  // namespace dem::cases
