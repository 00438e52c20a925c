#include "clump_inertia.hpp"

#include <Eigen/Dense>

namespace dem {

ClumpInertia clump_inertia(const std::vector<Vec3d>& centres, const std::vector<double>& radii,
                           double mass) {
  const std::size_t n = centres.size();
  double volume = 0.0;
  for (const double r : radii) volume += r * r * r;
  ClumpInertia out;
  for (std::size_t k = 0; k < n; ++k)
    out.centre += (radii[k] * radii[k] * radii[k] / volume) * centres[k];
  // I = sum m_k (2/5 r_k^2 + |d_k|^2) 1 - m_k d_k d_k^T (parallel axes), d_k from the centre
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    const double m = mass * radii[k] * radii[k] * radii[k] / volume;
    const Vec3d d = centres[k] - out.centre;
    const Eigen::Vector3d e{d.x, d.y, d.z};
    inertia += m * (0.4 * radii[k] * radii[k] + e.squaredNorm()) * Eigen::Matrix3d::Identity() -
               m * e * e.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> principal(inertia);
  Eigen::Matrix3d axes = principal.eigenvectors();         // columns: body axes in space
  if (axes.determinant() < 0) axes.col(2) = -axes.col(2);  // a rotation, not a reflection
  const Eigen::Quaterniond q(axes);
  out.orientation = {q.w(), q.x(), q.y(), q.z()};
  out.principal = {principal.eigenvalues()(0), principal.eigenvalues()(1),
                   principal.eigenvalues()(2)};
  return out;
}

}  // namespace dem
