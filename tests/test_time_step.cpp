// The critical time-step estimate and the refusal of a step above it.
#include <gtest/gtest.h>

#include <cmath>

#include "engine/simulation.hpp"

namespace dem {
namespace {

TEST(TimeStep, EstimateIsSqrtMassOverStiffness) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {1, 1, 1}};
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
  sim.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  sim.add_sphere({{0.2, 0.5, 0.5}, {}, {}, 0.06, 2600, 0});
  const double m = 2600 * 4.0 / 3.0 * M_PI * std::pow(0.03, 3);
  EXPECT_NEAR(sim.critical_time_step(), std::sqrt(m / 2e6), 1e-12);
}

TEST(TimeStep, StepAboveTheEstimateIsRefusedWithAReason) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {1, 1, 1}};
  c.time_step = 1e-3;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
  sim.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  try {
    sim.step();
    FAIL() << "a step 2.6x the critical estimate was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("above the stability limit"), std::string::npos)
        << e.what();
  }
  SimulationConfig forced = c;
  forced.allow_unstable_time_step = true;
  Simulation sim2(forced);
  sim2.set_contact(0, 0, PairParams::given(2e6, 2e5, 0.5));
  sim2.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  EXPECT_NO_THROW(sim2.step());
}

TEST(TimeStep, DeformabilityEstimateUsesTheWallStiffness) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {1, 1, 1}};
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::deformability(30e6, 10, 0.5));
  sim.add_sphere({{0.5, 0.5, 0.5}, {}, {}, 0.03, 2600, 0});
  const double m = 2600 * 4.0 / 3.0 * M_PI * std::pow(0.03, 3);
  EXPECT_NEAR(sim.critical_time_step(), std::sqrt(m / (M_PI * 0.03 * 30e6)),
              1e-12);  // kn = pi r E*
}

}  // namespace
}  // namespace dem
