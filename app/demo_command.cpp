// `dem` / `dem demo`: the default job. Prepares a small sand bed (settled from a lattice) and
// drops a rock on it, printing the impact force and penetration as it goes. A real run of the
// engine end to end, small enough for a first look (a few seconds on 2 cores).
#include <chrono>
#include <cmath>
#include <cstdio>

#include "cases/lib/bed.hpp"
#include "commands.hpp"

namespace dem::app {

void add_demo_options(CLI::App& cmd, DemoOptions& o) {
  cmd.add_option("--threads", o.threads, "worker threads")->check(CLI::PositiveNumber);
  cmd.add_flag("--quiet", o.quiet, "no progress lines");
}

int run_demo(const DemoOptions& o) {
  using Clock = std::chrono::steady_clock;
  const auto t_start = Clock::now();
  cases::BedSpec spec;
  spec.box = {{0, 0, 0}, {0.8, 0.8, 1.2}};
  spec.count = 4000;
  spec.rmin = 0.01, spec.rmax = 0.02;
  SimulationConfig c;
  c.domain = spec.box;
  c.time_step = 2e-5;
  c.skin = 0.005;
  c.body_skin = 0.02;
  c.threads = o.threads;
  Simulation sim(c);
  const PairParams sand = PairParams::deformability(30e6, 10, 0.5);
  sim.set_contact(0, 0, PairParams::deformability(30e6, 10, 0.0));  // frictionless settle: dense
  sim.add_box_walls(spec.box, true);
  for (const auto& s : cases::lattice_bed(spec)) sim.add_sphere(s);
  std::printf(
      "demo: %zu grains, radii %.3f-%.3f m (truncated Gaussian), E* = 30 MPa, kappa = 10, dt = %g "
      "s\n",
      sim.particle_count(), spec.rmin, spec.rmax, c.time_step);
  cases::settle(sim, 0.6, 1e-7, 0.7);
  sim.set_contact(0, 0, sand);
  cases::settle(sim, 0.3, 1e-8, 0.7);
  double surface = 0;
  for (std::size_t i = 0; i < sim.particle_count(); ++i)
    surface = std::max(surface, sim.particles().z[i] + sim.particles().radius[i]);
  std::printf("bed settled in %.2f s simulated: top %.3f m, coordination %.2f\n", sim.time(),
              surface, sim.coordination_number());

  // The rock: radius 0.1 m, 2187 kg/m^3, from H = 2 m (v0 = sqrt(2 g H)), local damping 0.01 on the
  // sand.
  const double R = 0.1, H = 2.0, v0 = std::sqrt(2 * kGravity * H);
  const double mass = 2187.0 * 4.0 / 3.0 * M_PI * R * R * R;
  sim.set_local_damping(0.01);
  const BodyId rock = sim.add_large_sphere(
      {{0.4, 0.4, surface + R + 0.003}, {0, 0, -v0}, {}, R, mass, 0, false, 0.0});
  double peak = 0, peak_t = 0, deepest = 0;
  const double t0 = sim.time();
  const auto wall0 = Clock::now();
  std::uint64_t steps = 0;
  while (sim.time() - t0 < 0.08) {
    sim.step(250);
    steps += 250;
    const LargeBody& b = sim.body(rock);
    const double fz = b.contact_force.z, depth = surface - (b.position.z - R);
    if (fz > peak) peak = fz, peak_t = sim.time() - t0;
    deepest = std::max(deepest, depth);
    if (!o.quiet) {
      const double rate =
          double(steps) / std::chrono::duration<double>(Clock::now() - wall0).count();
      std::printf(
          "  t = %6.4f s  force %8.2f kN  penetration %7.4f m  rock vz %7.3f m/s  (%.0f steps/s)\n",
          sim.time() - t0, fz / 1e3, depth, b.velocity.z, rate);
    }
  }
  std::printf(
      "impact from H = %.1f m (v0 = %.2f m/s, rock %.1f kg): sampled peak force %.2f kN at %.4f s, "
      "max penetration %.4f m\n",
      H, v0, mass, peak / 1e3, peak_t, deepest);
  std::printf("done in %.1f s wall, %llu steps, %llu neighbour rebuilds\n",
              std::chrono::duration<double>(Clock::now() - t_start).count(),
              (unsigned long long)sim.steps(), (unsigned long long)sim.rebuilds());
  return 0;
}

}  // namespace dem::app
