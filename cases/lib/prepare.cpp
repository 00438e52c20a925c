#include "prepare.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "engine/checkpoint.hpp"
#include "engine/errors.hpp"
#include "engine/files.hpp"
#include "engine/lammps_data.hpp"
#include "toml_reader.hpp"

namespace dem::cases {

double top_surface(const Simulation& sim, const Box& box, double rmax) {
  const ParticleStore& s = sim.particles();
  const Vec3d e = box.extent();
  const double w = 2.0 * rmax;
  const int nx = std::max(1, int(e.x / w)), ny = std::max(1, int(e.y / w));
  const double wx = e.x / nx, wy = e.y / ny;
  std::vector<double> top(std::size_t(nx) * ny, -INFINITY);
  for (std::size_t i = 0; i < s.size(); ++i) {
    const int cx = int((s.x[i] - box.lower.x) / wx), cy = int((s.y[i] - box.lower.y) / wy);
    if (cx < 0 || cy < 0 || cx >= nx || cy >= ny) continue;
    double& t = top[std::size_t(cy) * nx + cx];
    t = std::max(t, s.z[i] + s.radius[i]);
  }
  double sum = 0;
  int n = 0;
  for (int cy = 0; cy < ny; ++cy)
    for (int cx = 0; cx < nx; ++cx) {
      const double x0 = cx * wx, x1 = x0 + wx, y0 = cy * wy, y1 = y0 + wy;
      if (x0 < w || y0 < w || x1 > e.x - w || y1 > e.y - w) continue;
      const double t = top[std::size_t(cy) * nx + cx];
      if (std::isfinite(t)) sum += t, ++n;
    }
  if (n == 0) throw Error("top surface: the bed is too small for one interior column");
  return sum / n - box.lower.z;
}

double interior_porosity(const Simulation& sim, const Box& box, double rmax, double surface) {
  const ParticleStore& s = sim.particles();
  const double m = 3.0 * rmax;
  const Vec3d lo = box.lower + Vec3d{m, m, m};
  const Vec3d hi{box.upper.x - m, box.upper.y - m, box.lower.z + surface - m};
  if (!(hi.x > lo.x && hi.y > lo.y && hi.z > lo.z)) return NAN;  // no interior: too small
  double solid = 0;
  for (std::size_t i = 0; i < s.size(); ++i)
    if (s.x[i] > lo.x && s.x[i] < hi.x && s.y[i] > lo.y && s.y[i] < hi.y && s.z[i] > lo.z &&
        s.z[i] < hi.z)
      solid += 4.0 / 3.0 * M_PI * std::pow(s.radius[i], 3);
  const Vec3d e = hi - lo;
  return 1.0 - solid / (e.x * e.y * e.z);
}

BedReport measure_bed(const Simulation& sim, const Box& box, double rmax) {
  BedReport r;
  r.particles = sim.particle_count();
  r.surface_m = top_surface(sim, box, rmax);
  r.porosity = interior_porosity(sim, box, rmax, r.surface_m);
  r.coordination = sim.coordination_number();
  r.kinetic_energy = sim.energies().kinetic_sand;
  return r;
}

ContactTable contact_table(const ContactModel& m) {
  ContactTable t(kMaterials);
  const double beta = m.damping == "viscous" ? m.viscous_ratio : 0.0;
  auto law = [&](double kn) {
    return m.stiffness == "given"
               ? PairParams::given(kn, kn / m.kappa, m.friction, beta, beta)
               : PairParams::deformability(m.estar, m.kappa, m.friction, beta, beta);
  };
  t.set(kSand, kSand, law(m.kn_sand).with_rolling_friction(m.rolling_friction));
  t.set(kSand, kWall, law(m.kn_wall).with_rolling_friction(m.rolling_friction));
  PairParams sand_rock = law(m.kn_rock).with_rolling_friction(m.sand_rock_rolling());
  if (m.rock_stiffness == "estar") sand_rock.stiffness.estar = m.rock_estar;
  t.set(kSand, kRock, sand_rock);  // "facet": the rock's own flag (LargeBody::facet_stiffness)
  t.set(kWall, kRock, law(m.kn_wall));
  t.set(kRock, kRock, law(m.kn_rock));
  t.set(kWall, kWall, law(m.kn_wall));
  t.set_law(m.law);
  return t;
}

std::string bed_checkpoint_path(const std::string& cache_dir, const BedCase& bed) {
  char hash[17];
  std::snprintf(hash, sizeof hash, "%016llx", (unsigned long long)fnv1a64(bed.key()));
  return cache_dir + "/" + bed.name + "-" + hash + ".ckpt";
}

std::string bed_report_toml(const BedReport& r, const std::string& key) {
  std::ostringstream m;
  m.precision(17);
  m << "kind = \"prepared bed\"\nkey = " << toml::value<std::string>(key) << "\n"
    << "particles = " << r.particles << "\nsurface_m = " << r.surface_m << "\nporosity = ";
  if (std::isnan(r.porosity))
    m << "nan";
  else
    m << r.porosity;
  m << "\ncoordination = " << r.coordination << "\nkinetic_energy_J = " << r.kinetic_energy
    << "\nsimulated_s = " << r.simulated_s << "\nwall_s = " << r.wall_s << "\n";
  return m.str();
}

BedReport bed_report_from_toml(const std::string& text, const std::string& source,
                               std::string* key) {
  TomlDocument doc = parse_toml_text(text, source + " (metadata)");
  TableReader t(doc, doc.root, "");
  if (t.text("kind", "") != "prepared bed")
    throw Error(source + ": not a prepared bed checkpoint (an impact-state checkpoint?)");
  BedReport r;
  if (key)
    *key = t.text("key", "");
  else
    t.text("key", "");
  r.particles = std::size_t(t.integer("particles", 0, 0, 1ll << 40));
  r.surface_m = t.number("surface_m", 0, -1e9, 1e9, "m");
  if (const toml::node* n = doc.root.get("porosity");
      n && n->is_floating_point() && std::isnan(*n->value<double>())) {
    t.touch("porosity");
    r.porosity = NAN;
  } else {
    r.porosity = t.number("porosity", 0, -1, 2, "");
  }
  r.coordination = t.number("coordination", 0, 0, 1e3, "");
  r.kinetic_energy = t.number("kinetic_energy_J", 0, 0, 1e300, "J");
  r.simulated_s = t.number("simulated_s", 0, 0, 1e300, "s");
  r.wall_s = t.number("wall_s", 0, 0, 1e300, "s");
  t.finish();
  return r;
}

namespace {

using Clock = std::chrono::steady_clock;

double auto_time_step(Simulation& sim, double given) {
  if (given > 0.0) return given;
  return sim.default_time_step();
}

// Settles in chunks until the mean kinetic energy per grain is below the target.
void settle_until(Simulation& sim, double max_time, double ke_per_particle, double damping,
                  const char* stage, const ProgressFn& progress) {
  sim.set_local_damping(damping);
  const double t0 = sim.time();
  const auto w0 = Clock::now();
  const std::uint64_t steps0 = sim.steps();
  const std::uint64_t chunk =
      std::max<std::uint64_t>(50, std::uint64_t(0.01 / sim.config().time_step));
  double next_report = 0;
  while (sim.time() - t0 < max_time) {
    sim.step(chunk);
    const double ke = sim.energies().kinetic_sand / double(sim.particle_count());
    const double wall = std::chrono::duration<double>(Clock::now() - w0).count();
    if (progress && wall >= next_report) {
      char line[200];
      std::snprintf(line, sizeof line,
                    "%s: t = %.3f s, kinetic energy %.2e J per grain, %.0f steps/s", stage,
                    sim.time() - t0, ke, double(sim.steps() - steps0) / std::max(wall, 1e-9));
      progress(line);
      next_report = wall + 2.0;
    }
    if (ke < ke_per_particle) break;
  }
}

// PFC's radius expansion (BedCase::method = "expansion"): the settled bed and its report.
PreparedBed expanded_bed(const BedCase& bed, int threads, const ProgressFn& progress) {
  const BedSpec& spec = bed.spec;
  const double area = (spec.box.upper.x - spec.box.lower.x) * (spec.box.upper.y - spec.box.lower.y);
  double solid = 0.0;  // of the radii drawn (not their expectation: a small bed differs)
  for (const double r : seeded_radii(spec)) solid += 4.0 / 3.0 * M_PI * r * r * r;
  const double height = solid / ((1.0 - bed.target_porosity) * area);  // the lid's
  const std::vector<SphereSpec> grains = random_loose_bed(spec, height, bed.initial_scale);
  SimulationConfig c;
  c.domain = {spec.box.lower,
              {spec.box.upper.x, spec.box.upper.y, spec.box.lower.z + height + 0.01}};
  c.skin = 0.4 * spec.rmax;
  c.body_skin = 2.0 * spec.rmax;
  c.threads = threads;
  c.materials = kMaterials;
  c.time_step = 1.0;  // set below from the estimate, at every stage
  c.gravity = {0.0, 0.0, 0.0};
  Simulation sim(c);
  ContactModel expansion = bed.contact;  // (no rolling resistance either while it expands)
  expansion.friction = bed.expansion_friction;
  expansion.rolling_friction = expansion.rock_rolling_friction = 0.0;
  sim.set_contact_table(contact_table(expansion));
  sim.add_box_walls(
      {spec.box.lower, {spec.box.upper.x, spec.box.upper.y, spec.box.lower.z + height}}, false,
      kWall);  // closed: the lid is the last wall
  for (SphereSpec s : grains) {
    s.material = kSand;
    sim.add_sphere(s);
  }
  if (progress)
    progress("preparing bed '" + bed.name +
             "' by radius expansion: " + std::to_string(sim.particle_count()) + " grains at " +
             std::to_string(bed.initial_scale) + " of their radii in a box closed at " +
             std::to_string(height) + " m");
  double scale = bed.initial_scale;
  for (int k = 1; k <= bed.expansion_stages; ++k) {
    const double next =
        bed.initial_scale + (1.0 - bed.initial_scale) * double(k) / bed.expansion_stages;
    sim.scale_sand_radii(next / scale);
    scale = next;
    sim.set_time_step(auto_time_step(sim, bed.time_step));
    char stage[80];
    std::snprintf(stage, sizeof stage, "expansion %d/%d (radii x %.3f)", k, bed.expansion_stages,
                  scale);
    settle_until(sim, bed.expansion_time / bed.expansion_stages, 0.0, bed.settle_damping, stage,
                 progress);
  }
  settle_until(sim, bed.compaction_time, bed.ke_per_particle, bed.settle_damping,
               "equilibrium in the closed box", progress);
  sim.remove_last_wall();  // the lid
  sim.set_gravity(SimulationConfig{}.gravity);
  sim.set_contact_table(contact_table(bed.contact));
  settle_until(sim, bed.settle_time, bed.ke_per_particle, bed.settle_damping,
               "settling under gravity (friction)", progress);
  sim.set_local_damping(0.0);
  PreparedBed out;
  out.report = measure_bed(sim, bed.spec.box, bed.spec.rmax);
  out.report.simulated_s = sim.time();
  out.state = sim.capture_state();
  return out;
}

}  // namespace

namespace {
// The cache directory must exist (made if need be) before the preparation (minutes) is spent, not
// after it. (A directory that exists but cannot be written still fails at the end.)
void require_cache_dir(const std::filesystem::path& dir) {
  if (dir.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    throw Error("cache directory '" + dir.string() + "': cannot hold the prepared bed (" +
                (ec ? ec.message() : std::string("not a directory")) +
                "); nothing was prepared: give another one (--cache or $DEM_CACHE)");
}
}  // namespace

PreparedBed prepare_bed(const BedCase& bed, int threads, const std::string& checkpoint_path,
                        const ProgressFn& progress) {
  require_cache_dir(std::filesystem::path(checkpoint_path).parent_path());
  const auto w0 = Clock::now();
  PreparedBed out;
  if (bed.source == "data") {
    out = load_bed_file(bed.data_file, bed, threads);
  } else if (bed.method == "expansion") {
    out = expanded_bed(bed, threads, progress);
  } else {
    const std::vector<SphereSpec> lattice = lattice_bed(bed.spec);
    double top = bed.spec.box.upper.z;
    for (const auto& s : lattice) top = std::max(top, s.position.z + s.radius);
    SimulationConfig c;
    c.domain = {bed.spec.box.lower, {bed.spec.box.upper.x, bed.spec.box.upper.y, top + 0.01}};
    c.skin = 0.4 * bed.spec.rmax;
    c.body_skin = 2.0 * bed.spec.rmax;
    c.threads = threads;
    c.materials = kMaterials;
    c.time_step = 1.0;  // set below from the estimate
    Simulation sim(c);
    ContactModel compaction = bed.contact;  // (no rolling resistance either while compacting)
    compaction.friction = bed.compaction_friction;
    compaction.rolling_friction = compaction.rock_rolling_friction = 0.0;
    sim.set_contact_table(contact_table(compaction));
    sim.add_box_walls(bed.spec.box, true, kWall);
    for (SphereSpec s : lattice) {
      s.material = kSand;
      sim.add_sphere(s);
    }
    sim.set_time_step(auto_time_step(sim, bed.time_step));
    if (progress)
      progress("preparing bed '" + bed.name + "': " + std::to_string(sim.particle_count()) +
               " grains, dt = " + std::to_string(sim.config().time_step) + " s");
    settle_until(sim, bed.compaction_time, bed.ke_per_particle, bed.settle_damping,
                 "compaction (no friction)", progress);
    sim.set_contact_table(contact_table(bed.contact));
    settle_until(sim, bed.settle_time, bed.ke_per_particle, bed.settle_damping,
                 "settling (friction)", progress);
    sim.set_local_damping(0.0);
    out.report = measure_bed(sim, bed.spec.box, bed.spec.rmax);
    out.report.simulated_s = sim.time();
    out.state = sim.capture_state();
  }
  out.report.wall_s = std::chrono::duration<double>(Clock::now() - w0).count();
  if (bed.porosity_tolerance < 1.0 &&
      !(std::abs(out.report.porosity - bed.target_porosity) <= bed.porosity_tolerance)) {
    const std::string rejected = checkpoint_path + ".rejected";
    std::filesystem::create_directories(std::filesystem::path(checkpoint_path).parent_path());
    write_checkpoint(rejected, out.state, bed_report_toml(out.report, bed.key()));
    char m[400];
    std::snprintf(m, sizeof m,
                  "bed '%s' (%s): interior porosity %.4f is outside the target %.3f +- %.3f; the "
                  "state is kept for inspection in %s",
                  bed.name.c_str(), bed.file.c_str(), out.report.porosity, bed.target_porosity,
                  bed.porosity_tolerance, rejected.c_str());
    throw Error(m);
  }
  const auto parent = std::filesystem::path(checkpoint_path).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  write_checkpoint(checkpoint_path, out.state, bed_report_toml(out.report, bed.key()));
  out.checkpoint = checkpoint_path;
  return out;
}

PreparedBed load_or_prepare_bed(const BedCase& bed, int threads, const std::string& cache_dir,
                                const ProgressFn& progress) {
  require_cache_dir(cache_dir);
  const std::string path = bed_checkpoint_path(cache_dir, bed);
  remove_stale_temporaries(cache_dir);  // left by a preparation that was killed while saving
  if (file_exists(path)) {
    Checkpoint cp = read_checkpoint(path);
    std::string key;
    PreparedBed out;
    out.report = bed_report_from_toml(cp.metadata, path, &key);
    if (key != bed.key())
      throw Error(path +
                  ": this checkpoint was prepared from another bed specification; delete "
                  "it or use another cache directory");
    out.state = std::move(cp.state);
    out.checkpoint = path;
    out.reused = true;
    return out;
  }
  return prepare_bed(bed, threads, path, progress);
}

PreparedBed load_bed_file(const std::string& path, const BedCase& bed, int threads) {
  PreparedBed out;
  out.checkpoint = path;
  if (looks_like_checkpoint(path)) {
    Checkpoint cp = read_checkpoint(path);
    out.report = bed_report_from_toml(cp.metadata, path);
    out.state = std::move(cp.state);
    out.reused = true;
    return out;
  }
  const DataFile data = read_lammps_data(path);
  double rmax = 0, top = data.box.upper.z;
  for (const auto& d : data.spheres)
    if (d.type == 1) rmax = std::max(rmax, 0.5 * d.diameter), top = std::max(top, d.position.z);
  if (rmax == 0) throw Error(path + ": no type-1 (sand) spheres");
  SimulationConfig c;
  c.domain = {data.box.lower,
              {data.box.upper.x, data.box.upper.y, std::max(top, data.box.upper.z) + 0.01}};
  c.skin = 0.4 * rmax;
  c.body_skin = 2.0 * rmax;
  c.threads = threads;
  c.materials = kMaterials;
  c.time_step = 1.0;
  c.allow_unstable_time_step = true;  // the impact stage sets its own
  Simulation sim(c);
  sim.set_contact_table(contact_table(bed.contact));
  sim.add_box_walls(data.box, true, kWall);
  add_sand_from_data(sim, data, kSand);
  sim.set_time_step(sim.default_time_step());
  out.report = measure_bed(sim, data.box, rmax);
  out.state = sim.capture_state();
  return out;
}

}  // namespace dem::cases
