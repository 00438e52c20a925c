// LAMMPS data files: what the engine writes, it (and LAMMPS) reads back; bad files are refused
// with the file, the line and what was expected.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "engine/lammps_data.hpp"
#include "engine/simulation.hpp"
#include "support.hpp"

namespace dem {
namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("dem_test_" + name)).string();
}

TEST(DataFile, RoundTripKeepsEverySphereExactly) {
  SimulationConfig c;
  c.domain = {{0, 0, 0}, {0.4, 0.4, 0.8}};
  c.time_step = 5e-5;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2e4, 2e3, 0.5));
  for (auto s : test::lattice_spheres(300, c.domain, 0.01, 0.02, 3)) {
    s.velocity = {0.1, -0.2, 0.3};
    sim.add_sphere(s);
  }
  sim.step(50);  // re-ordered: the file must come out in id order all the same
  const std::string path = temp_path("roundtrip.data");
  write_lammps_data(path, sim, "round trip");
  const DataFile d = read_lammps_data(path);
  ASSERT_EQ(d.spheres.size(), sim.particle_count());
  EXPECT_EQ(d.box.upper.z, 0.8);
  for (const DataSphere& s : d.spheres) {
    const ParticleId id = ParticleId(s.id - 1);
    const std::size_t i = sim.index_of(id);
    EXPECT_EQ(s.position.x, sim.particles().x[i]);
    EXPECT_EQ(s.position.z, sim.particles().z[i]);
    EXPECT_EQ(s.velocity.y, sim.particles().vy[i]);
    EXPECT_DOUBLE_EQ(0.5 * s.diameter, sim.particles().radius[i]);
    EXPECT_NEAR(s.density, 2600.0, 1e-9);
  }
  std::filesystem::remove(path);
}

void expect_refused(const std::string& text, const std::string& fragment) {
  const std::string path = temp_path("bad.data");
  std::ofstream(path) << text;
  try {
    read_lammps_data(path);
    ADD_FAILURE() << "accepted a bad file; expected: " << fragment;
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(path), std::string::npos) << m;
    EXPECT_NE(m.find(fragment), std::string::npos) << m;
  }
  std::filesystem::remove(path);
}

TEST(DataFile, BadFilesAreRefusedWithFileLineAndReason) {
  const std::string head =
      "title\n\n2 atoms\n1 atom types\n\n0 1 xlo xhi\n0 1 ylo yhi\n0 1 zlo zhi\n\nAtoms\n\n";
  expect_refused(head + "1 1 0.02 2600 0.5 0.5 0.5\n", "header says 2 atoms");  // truncated
  expect_refused(head + "1 1 0.02 2600 0.5 0.5\n2 1 0.02 2600 0.5 0.5 0.5\n",
                 ":12: expected an atom_style sphere line");
  expect_refused(head + "1 1 -0.02 2600 0.5 0.5 0.5\n2 1 0.02 2600 0.5 0.5 0.5\n",
                 ":12: diameter must be positive");
  expect_refused(head + "1 1 0.02 2600 0.5 0.5 0.5\n1 1 0.02 2600 0.5 0.5 0.5\n", "appears twice");
  expect_refused("title\n\n1 atoms\n\n0 1 xlo xhi\n\nAtoms\n\n1 1 0.02 2600 0.5 0.5 0.5\n",
                 "lacks the box");
  expect_refused(
      head +
          "1 1 0.02 2600 0.5 0.5 0.5\n2 1 0.02 2600 0.5 0.5 0.5\n\nVelocities\n\n7 0 0 0 0 0 0\n",
      "velocity for unknown atom id 7");
  EXPECT_THROW(read_lammps_data(temp_path("does_not_exist.data")), Error);
}

}  // namespace
}  // namespace dem
