#pragma once
// Builders shared by the tests: small beds and simulations with a known contact model.
#include <cstdint>
#include <vector>

#include "engine/simulation.hpp"

namespace dem::test {

// Spheres on a jittered cubic lattice inside `box` (no overlaps), radii uniform in [rmin, rmax].
std::vector<SphereSpec> lattice_spheres(std::size_t n, const Box& box, double rmin, double rmax,
                                        std::uint32_t seed, double density = 2600.0);

// The particles' memory order turned round (Simulation::rebuild_in_order): every pair of the
// lists then has its two particles the other way round.
void rebuild_reversed(Simulation& sim);

// The small pile of the history tests: a 0.3 x 0.3 x 0.6 m domain, two materials (grains 0,
// bodies 1), 128-grain blocks (pairs routed across them), the overlap guard at 4 r (a soft body
// dropped into the pile engulfs grains).
SimulationConfig pile_config(int threads);
// Walls of the domain (open top), 600 lattice grains r 0.01-0.02 m poured in and damped
// (alpha 0.3) for 5,000 steps.
void pour_pile(Simulation& sim);

// Every quantity of the state of every particle, by id: for bitwise comparisons.
std::vector<double> state_by_id(const Simulation& sim);

}  // namespace dem::test
