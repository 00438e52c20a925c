#include "lammps_data.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>

#include "errors.hpp"
#include "simulation.hpp"

namespace dem {

namespace {
std::string trim_comment(const std::string& line) {
  const auto hash = line.find('#');
  std::string s = hash == std::string::npos ? line : line.substr(0, hash);
  const auto b = s.find_first_not_of(" \t\r"), e = s.find_last_not_of(" \t\r");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}
}  // namespace

DataFile read_lammps_data(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open the data file");
  DataFile out;
  std::string line;
  std::size_t lineno = 0, natoms = 0;
  auto fail = [&](const std::string& what) {
    throw Error(path + ":" + std::to_string(lineno) + ": " + what);
  };
  std::getline(in, line), ++lineno;  // title
  bool have_box[3] = {false, false, false};
  std::map<std::uint64_t, std::size_t> index;
  enum class Section { header, atoms, velocities, other } section = Section::header;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string s = trim_comment(line);
    if (s.empty()) continue;
    std::istringstream ls(s);
    if (s == "Atoms" || s.rfind("Atoms ", 0) == 0) {
      section = Section::atoms;
      continue;
    }
    if (s == "Velocities") {
      section = Section::velocities;
      continue;
    }
    if (std::isalpha(static_cast<unsigned char>(s[0]))) {  // another section we do not use
      section = Section::other;
      continue;
    }
    if (section == Section::header) {
      double lo, hi;
      std::string a, b;
      if (s.find("atoms") != std::string::npos && s.find("types") == std::string::npos) {
        ls >> natoms;
        if (!ls) fail("expected '<count> atoms'");
      } else if (s.find("xlo xhi") != std::string::npos || s.find("ylo yhi") != std::string::npos ||
                 s.find("zlo zhi") != std::string::npos) {
        ls >> lo >> hi >> a >> b;
        if (!ls || !(hi > lo)) fail("expected '<lo> <hi> xlo xhi' with hi > lo");
        const int axis = a[0] - 'x';
        (axis == 0 ? out.box.lower.x : axis == 1 ? out.box.lower.y : out.box.lower.z) = lo;
        (axis == 0 ? out.box.upper.x : axis == 1 ? out.box.upper.y : out.box.upper.z) = hi;
        have_box[axis] = true;
      }
    } else if (section == Section::atoms) {
      DataSphere d;
      ls >> d.id >> d.type >> d.diameter >> d.density >> d.position.x >> d.position.y >>
          d.position.z;
      if (!ls) fail("expected an atom_style sphere line 'id type diameter density x y z'");
      if (!(d.diameter > 0)) fail("diameter must be positive");
      if (!(d.density > 0)) fail("density must be positive");
      if (index.count(d.id)) fail("atom id " + std::to_string(d.id) + " appears twice");
      index[d.id] = out.spheres.size();
      out.spheres.push_back(d);
    } else if (section == Section::velocities) {
      std::uint64_t id;
      Vec3d v, w;
      ls >> id >> v.x >> v.y >> v.z >> w.x >> w.y >> w.z;
      if (!ls) fail("expected a velocity line 'id vx vy vz wx wy wz'");
      const auto it = index.find(id);
      if (it == index.end()) fail("velocity for unknown atom id " + std::to_string(id));
      out.spheres[it->second].velocity = v;
      out.spheres[it->second].spin = w;
    }
  }
  lineno = 0;
  if (!(have_box[0] && have_box[1] && have_box[2]))
    throw Error(path + ": the header lacks the box (xlo xhi ...)");
  if (natoms != out.spheres.size())
    throw Error(path + ": header says " + std::to_string(natoms) +
                " atoms, the Atoms section has " + std::to_string(out.spheres.size()) +
                " (truncated file?)");
  return out;
}

void write_lammps_data(const std::string& path, const Simulation& sim, const std::string& title) {
  const std::string tmp = path + ".tmp";
  {
    std::FILE* f = std::fopen(tmp.c_str(), "w");
    if (!f) throw Error(path + ": cannot write the data file");
    const ParticleStore& s = sim.particles();
    const Box& b = sim.config().domain;
    const std::size_t n = s.size() + sim.bodies().size();
    std::fprintf(f, "%s\n\n%zu atoms\n%d atom types\n\n", title.c_str(), n,
                 sim.bodies().empty() ? 1 : 2);
    std::fprintf(
        f, "%.16g %.16g xlo xhi\n%.16g %.16g ylo yhi\n%.16g %.16g zlo zhi\n\nAtoms # sphere\n\n",
        b.lower.x, b.upper.x, b.lower.y, b.upper.y, b.lower.z, b.upper.z);
    // in id order, so the file does not depend on the internal (Morton) order
    std::vector<std::size_t> by_id(s.size());
    for (std::size_t i = 0; i < s.size(); ++i) by_id[s.id[i]] = i;
    for (std::size_t k = 0; k < s.size(); ++k) {
      const std::size_t i = by_id[k];
      const double m = s.mass(i), r = s.radius[i];
      std::fprintf(f, "%zu 1 %.17g %.17g %.17g %.17g %.17g\n", k + 1, 2 * r,
                   m / (4.0 / 3.0 * M_PI * r * r * r), s.x[i], s.y[i], s.z[i]);
    }
    std::size_t next = s.size() + 1;
    for (const auto& body : sim.bodies())
      if (body.is_clump())
        throw Error("write_lammps_data: large body " + std::to_string(body.id) +
                    " is a clump of pebbles, which a LAMMPS data file of spheres cannot hold");
    for (const auto& body : sim.bodies())
      std::fprintf(f, "%zu 2 %.17g %.17g %.17g %.17g %.17g\n", next++, 2 * body.radius,
                   body.mass / (4.0 / 3.0 * M_PI * std::pow(body.radius, 3)), body.position.x,
                   body.position.y, body.position.z);
    std::fprintf(f, "\nVelocities\n\n");
    for (std::size_t k = 0; k < s.size(); ++k) {
      const std::size_t i = by_id[k];
      std::fprintf(f, "%zu %.17g %.17g %.17g %.17g %.17g %.17g\n", k + 1, s.vx[i], s.vy[i], s.vz[i],
                   s.wx[i], s.wy[i], s.wz[i]);
    }
    next = s.size() + 1;
    for (const auto& body : sim.bodies())
      std::fprintf(f, "%zu %.17g %.17g %.17g %.17g %.17g %.17g\n", next++, body.velocity.x,
                   body.velocity.y, body.velocity.z, body.spin.x, body.spin.y, body.spin.z);
    if (std::fclose(f) != 0) throw Error(path + ": write failed (disk full?)");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0)
    throw Error(path + ": cannot rename the temporary file");
}

}  // namespace dem
