#include "plate.hpp"

#include <chrono>
#include <cmath>

#include "engine/errors.hpp"
#include "engine/simulation.hpp"
#include "prepare.hpp"

namespace dem::cases {

PlateTestResult plate_bearing_test(const SimulationState& bed, const ContactModel& model, double x,
                                   double y, const PlateTestSpec& spec, int threads,
                                   const std::function<void(const std::string&)>& progress) {
  if (spec.loads_kN_m2.size() < 2) throw Error("plate test: needs at least two load steps");
  const auto w0 = std::chrono::steady_clock::now();
  Simulation sim(bed, threads);
  sim.set_contact_table(contact_table(model));
  sim.set_local_damping(spec.damping);
  sim.set_time_step(sim.default_time_step());
  const double R = 0.5 * spec.diameter, area = M_PI * R * R;
  // The plate's face starts 1 mm above the highest grain under it.
  const ParticleStore& s = sim.particles();
  double top = -INFINITY;
  for (std::size_t i = 0; i < s.size(); ++i)
    if (std::hypot(s.x[i] - x, s.y[i] - y) < R) top = std::max(top, s.z[i] + s.radius[i]);
  if (!std::isfinite(top)) throw Error("plate test: no grain under the plate");
  Plane plate;
  plate.point = {x, y, top + 0.001};
  plate.normal = {0, 0, -1};
  plate.radius = R;
  plate.material = kWall;
  const std::size_t w = sim.add_plane(plate);
  PlateTestResult res;
  double z_seat = NAN;  // plate height when the seating load is held: settlement zero
  for (std::size_t k = 0; k < spec.loads_kN_m2.size(); ++k) {
    const double target = spec.loads_kN_m2[k] * 1e3 * area;  // N
    const double t0 = sim.time();
    double held_since = -1;
    bool held = false;
    while (sim.time() - t0 < spec.max_step_time) {
      const double f = sim.wall_force(w).z;  // the force of the sand on the plate: up
      const double err = (target - f) / target;
      const double v = spec.max_speed * std::clamp(err / 0.2, -1.0, 1.0);  // proportional servo
      sim.set_wall_velocity(w, {0, 0, -v});
      sim.step(10);
      if (std::abs(err) < spec.tolerance) {
        if (held_since < 0) held_since = sim.time();
        if (sim.time() - held_since >= spec.hold_time) {
          held = true;
          break;
        }
      } else {
        held_since = -1;
      }
    }
    res.converged &= held;
    res.held.push_back(held);
    sim.set_wall_velocity(w, {});
    const double z = sim.walls()[w].point.z;
    if (k == 0) z_seat = z;
    res.curve.push_back({spec.loads_kN_m2[k], z_seat - z});
    if (progress) {
      char line[160];
      std::snprintf(line, sizeof line, "plate test: %.0f kN/m^2 %s, settlement %.2f mm",
                    spec.loads_kN_m2[k], held ? "held" : "NOT held (time limit)",
                    1e3 * (z_seat - z));
      progress(line);
    }
  }
  auto step_of = [&](double p) {
    for (std::size_t k = 0; k < res.curve.size(); ++k)
      if (res.curve[k][0] == p) return k;
    throw Error("plate test: M_E interval load " + std::to_string(p) +
                " kN/m^2 is not a load step");
  };
  std::size_t lo = step_of(spec.me_from), hi = step_of(spec.me_to);
  if (!res.held[lo] || !res.held[hi]) {  // the highest two held steps above the seating
    lo = hi = 0;
    for (std::size_t k = 2; k < res.curve.size(); ++k)
      if (res.held[k] && res.held[k - 1]) lo = k - 1, hi = k;
    if (hi == 0) throw Error("plate test: no two consecutive load steps above the seating held");
  }
  res.me_from = res.curve[lo][0], res.me_to = res.curve[hi][0];
  const double ds = res.curve[hi][1] - res.curve[lo][1];
  if (!(ds > 0)) throw Error("plate test: no settlement over the M_E interval");
  res.me_kN_m2 = spec.diameter * (res.me_to - res.me_from) / ds;
  res.simulated_s = sim.time() - bed.time;
  res.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  return res;
}

}  // namespace dem::cases
