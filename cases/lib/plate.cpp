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
  if (!(spec.diameter > 0.0)) throw Error("plate test: the plate diameter must be positive");
  const auto w0 = std::chrono::steady_clock::now();
  Simulation sim(bed, threads);
  sim.set_contact_table(contact_table(model));
  sim.set_local_damping(spec.damping);
  sim.set_time_step(sim.default_time_step());
  const double R = 0.5 * spec.diameter, area = M_PI * R * R;
  const Box& dom = bed.config.domain;
  if (x - R < dom.lower.x || x + R > dom.upper.x || y - R < dom.lower.y || y + R > dom.upper.y)
    throw Error("plate test: a " + std::to_string(spec.diameter) +
                " m plate does not fit on the bed");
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
  // Down to the surface at the servo's largest speed: the settlements count from first contact.
  sim.set_wall_velocity(w, {0, 0, -spec.max_speed});
  while (!(sim.wall_force(w).z > 0.0)) {
    if (sim.walls()[w].point.z < top - 2.0 * spec.diameter)
      throw Error("plate test: the plate met no resistance (sank a diameter into the bed)");
    sim.step(1);
  }
  const double z_contact = sim.walls()[w].point.z;
  res.contact_s = sim.time() - bed.time;
  for (std::size_t k = 0; k < spec.loads_kN_m2.size(); ++k) {
    const double target = spec.loads_kN_m2[k] * 1e3 * area;  // N
    const double t0 = sim.time();
    bool held = false;
    // The servo steers by the force averaged over its interval (a few grains under a plate make
    // the instantaneous force jump by tens of per cent at every contact change); the load is
    // held when the mean force over hold_time is within the tolerance of the target.
    double f = sim.wall_force(w).z;  // the force of the sand on the plate: up
    double window_sum = 0.0, window_t = 0.0;
    while (sim.time() - t0 < spec.max_step_time) {
      const double err = (target - f) / target;
      const double v = spec.max_speed * std::clamp(err / 0.2, -1.0, 1.0);  // proportional servo
      sim.set_wall_velocity(w, {0, 0, -v});
      double sum = 0.0;
      for (int n = 0; n < 10; ++n) sim.step(1), sum += sim.wall_force(w).z;
      f = sum / 10.0;
      window_sum += sum * sim.config().time_step, window_t += 10.0 * sim.config().time_step;
      if (window_t >= spec.hold_time - 1e-12) {
        if (std::abs(window_sum / window_t - target) < spec.tolerance * target) {
          held = true;
          break;
        }
        window_sum = window_t = 0.0;
      }
    }
    res.converged &= held;
    res.held.push_back(held);
    sim.set_wall_velocity(w, {});
    const double z = sim.walls()[w].point.z;
    res.curve.push_back({spec.loads_kN_m2[k], z_contact - z});
    if (progress) {
      char line[160];
      std::snprintf(line, sizeof line, "plate test: %.0f kN/m^2 %s, settlement %.2f mm",
                    spec.loads_kN_m2[k], held ? "held" : "NOT held (time limit)",
                    1e3 * (z_contact - z));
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
