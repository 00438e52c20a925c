#include "bench_bed.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>

#include "bed.hpp"
#include "engine/checkpoint.hpp"
#include "engine/errors.hpp"
#include "prepare.hpp"

namespace dem::cases {

DataFile tiled_bed(const DataFile& bed, int n, double crop) {
  DataFile out;
  const Vec3d e = bed.box.extent();
  out.box = {bed.box.lower,
             {bed.box.lower.x + n * e.x, bed.box.lower.y + n * e.y, bed.box.upper.z}};
  std::uint64_t id = 1;
  for (int tx = 0; tx < n; ++tx)
    for (int ty = 0; ty < n; ++ty)
      for (DataSphere s : bed.spheres) {
        s.position.x += tx * e.x, s.position.y += ty * e.y;
        const double r = 0.5 * s.diameter;  // whole spheres only: none may cut the new walls
        if (crop > 0 && (s.position.x + r - bed.box.lower.x > crop ||
                         s.position.y + r - bed.box.lower.y > crop))
          continue;
        s.id = id++;
        out.spheres.push_back(s);
      }
  if (crop > 0) out.box.upper.x = bed.box.lower.x + crop, out.box.upper.y = bed.box.lower.y + crop;
  return out;
}

PairParams peer_timing_model() {
  return PairParams::given(2.0e6, 2.0e5, 0.5).with_mass_damping(190.0, 95.0);
}

namespace {

Box bed_domain(const DataFile& d) {
  return d.box;
}

DataFile build_and_cache(const std::string& path) {
  std::fprintf(stderr, "building the benchmark bed (settling 76,801 spheres; cached in %s)\n",
               path.c_str());
  BedSpec spec;
  spec.box = {{0, 0, 0}, {5, 5, 6}};
  spec.distribution = RadiusDistribution::uniform;  // as the peers' gen_lattice.py
  SimulationConfig c;
  c.domain = spec.box;
  c.time_step = 1e-4;
  c.skin = 0.02;
  c.threads = 2;
  Simulation sim(c);
  sim.set_contact(0, 0, PairParams::given(2.0e6, 2.0e5, 0.0).with_mass_damping(1900.0, 950.0));
  sim.add_box_walls(spec.box, true);
  for (const auto& s : lattice_bed(spec)) sim.add_sphere(s);
  settle(sim, 3.0, 1.3e-5, 0.3);  // frictionless: dense
  sim.set_contact(0, 0, PairParams::given(2.0e6, 2.0e5, 0.5).with_mass_damping(1900.0, 950.0));
  settle(sim, 0.5, 1.3e-5, 0.3);
  write_lammps_data(path, sim, "dem benchmark bed: 76801 spheres r U[0.03,0.06], settled");
  return read_lammps_data(path);
}

}  // namespace

const DataFile& large_bed() {
  static const DataFile bed = [] {
    if (const char* p = std::getenv("DEM_BED")) return read_lammps_data(p);
    const char* c = std::getenv("DEM_BED_CACHE");
    const std::string cache = c ? c : "dem_bench_bed.data";
    if (std::filesystem::exists(cache)) return read_lammps_data(cache);
    return build_and_cache(cache);
  }();
  return bed;
}

const char* to_string(BenchModel m) {
  switch (m) {
    case BenchModel::peers:
      return "peers";
    case BenchModel::paper:
      return "paper";
    case BenchModel::lammps_validation:
      return "lammps-validation";
  }
  return "?";
}

std::optional<BenchModel> bench_model_from_string(const std::string& name) {
  for (const BenchModel m : {BenchModel::peers, BenchModel::paper, BenchModel::lammps_validation})
    if (name == to_string(m)) return m;
  return std::nullopt;
}

namespace {
// The contact models of the paper's literal cases and of the LAMMPS cross-check's case.
ContactModel bench_contact(BenchModel m) {
  ContactModel c;  // the defaults are the paper's literal model
  if (m == BenchModel::lammps_validation) {
    c.stiffness = "given";
    c.kn_sand = 2.120575e6, c.kn_wall = 4.241150e6, c.kn_rock = 3.501867e5;
    c.damping = "viscous", c.viscous_ratio = 0.01;
  }
  return c;
}
}  // namespace

std::unique_ptr<Simulation> bed_simulation(const DataFile& bed, int threads, KernelKind kernel,
                                           Ordering ordering, double inner_skin, BenchModel model) {
  SimulationConfig c;
  c.domain = bed_domain(bed);
  c.time_step = 2e-5;
  c.skin = 0.02;
  c.body_skin = 0.1;
  c.threads = threads;
  c.kernel = kernel;
  c.ordering = ordering;
  c.inner_skin = inner_skin;
  // The peers' timing model is soft (kn = 2e6 N/m) and `--rock` drives a rock at 31 m/s into it:
  // grains under the rock are squeezed past half their radius within ~150 steps, as in the
  // peers' runs (which have no such guard). The guard stays on, at the full radius.
  c.max_overlap_fraction = 1.0;
  if (model != BenchModel::peers) {
    c.materials = kMaterials;
    // the soft ball-ball sand-rock contact of both lets the rock engulf grains (2.5 r at 50 m in
    // the LAMMPS comparison, docs/VALIDATION.md): the guard of those cases
    c.max_overlap_fraction = 4.0;
  }
  auto sim = std::make_unique<Simulation>(c);
  if (model == BenchModel::peers) {
    sim->set_contact(0, 0, peer_timing_model());
    sim->add_box_walls({{bed.box.lower}, {bed.box.upper}}, true);
    add_sand_from_data(*sim, bed);
    return sim;
  }
  const ContactModel m = bench_contact(model);
  sim->set_contact_table(contact_table(m));
  sim->add_box_walls({{bed.box.lower}, {bed.box.upper}}, true, kWall);
  add_sand_from_data(*sim, bed, kSand);
  sim->set_local_damping(m.damping == "local" ? m.local_damping : 0.0);
  if (model == BenchModel::paper) sim->set_time_step(sim->default_time_step());
  return sim;
}

DataFile bed_from_checkpoint(const std::string& path) {
  const Checkpoint cp = read_checkpoint(path);
  const ParticleStore& st = cp.state.store;
  if (st.size() == 0) throw Error(path + ": the checkpoint holds no sand to benchmark");
  DataFile d;
  d.box = cp.state.config.domain;
  d.spheres.reserve(st.size());
  for (std::size_t i = 0; i < st.size(); ++i) {
    DataSphere s;
    s.id = st.id[i] + 1;
    const double r = st.radius[i];
    s.diameter = 2.0 * r;
    s.density = st.mass(i) / (4.0 / 3.0 * M_PI * r * r * r);  // m = rho 4/3 pi r^3
    s.position = {st.x[i], st.y[i], st.z[i]};
    s.velocity = {st.vx[i], st.vy[i], st.vz[i]};
    s.spin = {st.wx[i], st.wy[i], st.wz[i]};
    d.spheres.push_back(s);
  }
  return d;
}

DataFile read_bed(const std::string& path) {
  return looks_like_checkpoint(path) ? bed_from_checkpoint(path) : read_lammps_data(path);
}

BodyId push_rock(Simulation& sim, double speed, double radius, int material) {
  const Box& box = sim.config().domain;
  const double R = radius, xc = 0.5 * (box.lower.x + box.upper.x),
               yc = 0.5 * (box.lower.y + box.upper.y);
  const ParticleStore& s = sim.particles();
  double zc = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {  // lowest contact-free centre height (as mkdata.py)
    const double d = std::hypot(s.x[i] - xc, s.y[i] - yc), reach = R + s.radius[i];
    if (d < reach) zc = std::max(zc, s.z[i] + std::sqrt(reach * reach - d * d));
  }
  LargeSphereSpec rock;
  rock.position = {xc, yc, zc + 0.005};
  rock.velocity = {0, 0, -speed};
  rock.radius = R;
  rock.mass = 1144.0 * std::pow(R / 0.5, 3);  // the peers' rock: 1144 kg at 0.5 m
  rock.kinematic = true;
  rock.material = material;
  return sim.add_large_sphere(rock);
}

void shuffle_order(Simulation& sim, std::uint32_t seed) {
  const auto& id = sim.particles().id;
  std::vector<ParticleId> order(id.begin(), id.end());
  std::shuffle(order.begin(), order.end(), std::mt19937(seed));
  sim.rebuild_in_order(order);
}

}  // namespace dem::cases
