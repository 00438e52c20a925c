#include "labiouse.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <set>
#include <unsupported/Eigen/NonLinearOptimization>

#include "engine/errors.hpp"

namespace dem::cases {

double labiouse_peak_force_kN(double me, double radius, double weight, double height) {
  if (!(me > 0 && radius > 0 && weight > 0 && height > 0))
    throw Error("Labiouse formula: M_E, R, W and H must be positive");
  return 1.765 * std::pow(me, 0.4) * std::pow(radius, 0.2) * std::pow(weight * height, 0.6);
}

double AlphaFit::alpha(double t) const {
  return a - b * std::pow(c, t);
}

namespace {

// Parameters (a, b, u) with c = 1 / (1 + exp(-u)) in (0, 1): a coefficient that settles with the
// impact number, as the formula intends (alpha(t) -> a).
double c_of(double u) { return 1.0 / (1.0 + std::exp(-u)); }

struct Residuals {
  using Scalar = double;
  using InputType = Eigen::VectorXd;
  using ValueType = Eigen::VectorXd;
  using JacobianType = Eigen::MatrixXd;
  enum { InputsAtCompileTime = Eigen::Dynamic, ValuesAtCompileTime = Eigen::Dynamic };
  const std::vector<double>& t;
  const std::vector<double>& y;
  int inputs() const { return 3; }
  int values() const { return int(t.size()); }
  int operator()(const Eigen::VectorXd& p, Eigen::VectorXd& r) const {
    const double c = c_of(p[2]);
    for (std::size_t i = 0; i < t.size(); ++i)
      r[Eigen::Index(i)] = p[0] - p[1] * std::pow(c, t[i]) - y[i];
    return 0;
  }
  int df(const Eigen::VectorXd& p, Eigen::MatrixXd& J) const {
    const double c = c_of(p[2]), dc = c * (1.0 - c);
    for (std::size_t i = 0; i < t.size(); ++i) {
      const auto k = Eigen::Index(i);
      J(k, 0) = 1.0;
      J(k, 1) = -std::pow(c, t[i]);
      J(k, 2) = -p[1] * t[i] * std::pow(c, t[i] - 1.0) * dc;
    }
    return 0;
  }
};

// For a fixed c the model is linear in (a, b): the least-squares a, b and the residual norm.
double linear_part(const std::vector<double>& t, const std::vector<double>& y, double c, double& a,
                   double& b) {
  Eigen::MatrixXd A(t.size(), 2);
  Eigen::VectorXd Y(t.size());
  for (std::size_t i = 0; i < t.size(); ++i)
    A(Eigen::Index(i), 0) = 1.0, A(Eigen::Index(i), 1) = -std::pow(c, t[i]),
                       Y[Eigen::Index(i)] = y[i];
  const Eigen::Vector2d x = A.colPivHouseholderQr().solve(Y);
  a = x[0], b = x[1];
  return (A * x - Y).squaredNorm();
}

}  // namespace

AlphaFit fit_alpha(const std::vector<double>& t, const std::vector<double>& ratio) {
  if (t.size() != ratio.size()) throw Error("alpha fit: t and ratio differ in length");
  if (t.size() < 3)
    throw Error("alpha fit: needs at least 3 points (got " + std::to_string(t.size()) + ")");
  std::set<double> distinct;
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i]) || !std::isfinite(ratio[i]))
      throw Error("alpha fit: a point is not finite (index " + std::to_string(i) + ")");
    distinct.insert(t[i]);
  }
  if (distinct.size() < 3)
    throw Error(
        "alpha fit: needs at least 3 distinct impact numbers to determine a, b and c (got " +
        std::to_string(distinct.size()) + ")");
  // Start: the best c on a grid with (a, b) solved exactly, then Levenberg-Marquardt on all three.
  double best = INFINITY, c0 = 0.5, a0 = 1, b0 = 0;
  for (int k = 1; k < 100; ++k) {
    const double c = 0.01 * k;
    double a, b;
    const double r = linear_part(t, ratio, c, a, b);
    if (r < best) best = r, c0 = c, a0 = a, b0 = b;
  }
  Residuals f{t, ratio};
  Eigen::VectorXd p(3);
  p << a0, b0, std::log(c0 / (1.0 - c0));
  Eigen::LevenbergMarquardt<Residuals> lm(f);
  lm.parameters.xtol = 1e-14;
  lm.parameters.ftol = 1e-14;
  lm.parameters.maxfev = 2000;
  const auto status = lm.minimize(p);
  if (status == Eigen::LevenbergMarquardtSpace::ImproperInputParameters ||
      !std::isfinite(p[0] + p[1] + p[2]))
    throw Error("alpha fit: the least-squares fit did not converge");
  AlphaFit fit;
  fit.a = p[0], fit.b = p[1], fit.c = c_of(p[2]);
  fit.iterations = int(lm.iter);
  double s2 = 0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double r = fit.alpha(t[i]) - ratio[i];
    fit.residuals.push_back(r);
    s2 += r * r;
    fit.largest = std::max(fit.largest, std::abs(r));
  }
  fit.rms = std::sqrt(s2 / double(t.size()));
  return fit;
}

}  // namespace dem::cases
