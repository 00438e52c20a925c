#include "case_file.hpp"

#include <cmath>
#include <filesystem>
#include <functional>
#include <sstream>

#include "engine/contact_table.hpp"
#include "engine/errors.hpp"
#include "prepare.hpp"
#include "toml_reader.hpp"

namespace dem::cases {

namespace {

constexpr double kBig = 1e30;

std::string relative_to(const std::string& file, const std::string& path) {
  if (path.empty() || path[0] == '/') return path;
  return (std::filesystem::path(file).parent_path() / path).lexically_normal().string();
}

LawPolicy read_law(TableReader& t, LawPolicy law) {
  const std::string preset = t.has("law") ? t.choice("law", "spec", {"spec", "lammps"}) : "";
  if (preset == "spec") law = kSpecLaw;
  if (preset == "lammps") law = kLammpsLaw;
  const auto pick = [&]<class E>(const char* key, E current) {
    const char* names[] = {to_string(E(0)), to_string(E(1))};
    return t.choice(key, to_string(current), {names[0], names[1]}) == names[0] ? E(0) : E(1);
  };
  law.normal = pick("normal_force", law.normal);
  law.friction = pick("friction_cap", law.friction);
  law.frame = pick("spring_frame", law.frame);
  return law;
}

ContactModel read_contact(TableReader& t, const ContactModel& defaults) {
  ContactModel c = defaults;
  c.stiffness = t.choice("stiffness", c.stiffness, {"deformability", "given"});
  c.estar = t.number("estar", c.estar, 0.0, kBig, "Pa", true);
  c.kappa = t.number("kappa", c.kappa, 0.0, kBig, "(kn/ks)", true);
  if (c.stiffness == "given") {
    c.kn_sand = t.required_number("kn_sand", 0.0, kBig, "N/m", true);
    c.kn_wall = t.required_number("kn_wall", 0.0, kBig, "N/m", true);
    c.kn_rock = t.required_number("kn_rock", 0.0, kBig, "N/m", true);
  } else {
    for (const char* k : {"kn_sand", "kn_wall", "kn_rock"})
      if (t.has(k)) t.fail(k, "only with stiffness = \"given\"");
  }
  c.friction = t.number("friction", c.friction, 0.0, 10.0, "");
  c.damping = t.choice("damping", c.damping, {"local", "viscous", "none"});
  c.local_damping = t.number("local_damping", c.local_damping, 0.0, 0.99, "");
  c.viscous_ratio = t.number("viscous_ratio", c.viscous_ratio, 0.0, 0.99, "");
  if (c.damping == "viscous" && !t.has("viscous_ratio"))
    t.fail("viscous_ratio", "damping = \"viscous\" needs the critical damping ratio viscous_ratio");
  c.rock_stiffness = t.choice("rock_stiffness", c.rock_stiffness, {"ball", "facet", "estar"});
  c.rock_estar = t.number("rock_estar", c.rock_estar, 0.0, kBig, "Pa", true);
  if (c.rock_stiffness == "estar" && !t.has("rock_estar"))
    t.fail("rock_estar", "rock_stiffness = \"estar\" needs the modulus rock_estar (Pa)");
  if (c.rock_stiffness != "estar" && t.has("rock_estar"))
    t.fail("rock_estar", "only with rock_stiffness = \"estar\"");
  if (c.stiffness == "given" && c.rock_stiffness != "ball")
    t.fail("rock_stiffness", "with stiffness = \"given\" the sand-rock stiffness is kn_rock");
  c.law = read_law(t, c.law);
  c.rolling_friction = t.number("rolling_friction", c.rolling_friction, 0.0, 10.0, "");
  c.rock_rolling_friction = t.number("rock_rolling_friction", c.sand_rock_rolling(), 0.0, 10.0, "");
  if ((c.rolling_friction > 0.0 || c.rock_rolling_friction > 0.0) && !(c.law == kSpecLaw))
    t.fail(t.has("rolling_friction") ? "rolling_friction" : "rock_rolling_friction",
           "rolling resistance is implemented under the spec's law only (law = \"spec\")");
  return c;
}

BedCase read_bed(const TomlDocument& doc, TableReader& root) {
  BedCase b;
  b.file = doc.file;
  TableReader& t = root.table("bed");
  if (!root.has("bed")) throw Error(doc.file + ": missing the [bed] table");
  b.name = t.text("name", std::filesystem::path(doc.file).stem().string());
  const auto box = t.numbers("box", {}, 0.0, 1e4, "m", 3);
  if (box.size() != 3) t.fail("box", "expected [x, y, z] (m)");
  for (double v : box)
    if (!(v > 0.0)) t.fail("box", "every extent must be positive");
  b.spec.box = {{0, 0, 0}, {box[0], box[1], box[2]}};
  const auto radius = t.numbers("radius", {}, 0.0, 1e3, "m", 2);
  if (radius.size() != 2) t.fail("radius", "expected [rmin, rmax] (m)");
  if (!(radius[0] > 0.0)) t.fail("radius", "the radii must be positive");
  if (radius[0] > radius[1]) t.fail("radius", "rmin > rmax");
  b.spec.rmin = radius[0], b.spec.rmax = radius[1];
  if (2.0 * b.spec.rmax > std::min({box[0], box[1], box[2]}))
    t.fail("radius", "the largest grain does not fit the box");
  b.spec.distribution = t.choice("distribution", "gaussian", {"gaussian", "uniform"}) == "gaussian"
                            ? RadiusDistribution::gaussian
                            : RadiusDistribution::uniform;
  b.spec.sigma_fraction = t.number("sigma_fraction", 1.0 / 6.0, 0.0, 10.0, "", true);
  b.spec.seed = std::uint32_t(t.integer("seed", 12345, 0, 0xffffffffll));
  b.spec.density = t.number("density", 2600.0, 0.0, 1e5, "kg/m^3", true);
  b.target_porosity = t.number("target_porosity", 0.35, 0.0, 1.0, "", true);
  if (b.target_porosity >= 1.0) t.fail("target_porosity", "expected a porosity in (0, 1)");
  b.porosity_tolerance = t.number("porosity_tolerance", 0.01, 0.0, 1.0, "");
  b.source = t.choice("source", "lattice", {"lattice", "data"});
  b.data_file = relative_to(doc.file, t.text("data_file", ""));
  if (b.source == "data" && b.data_file.empty())
    t.fail("data_file", "source = \"data\" needs data_file (a LAMMPS data file)");
  const double volume = box[0] * box[1] * box[2];
  if (t.has("count")) {
    b.spec.count = std::size_t(t.integer("count", 0, 1, 50'000'000));
  } else {
    t.integer("count", 0, 1, 1);  // mark as known
    const double n = (1.0 - b.target_porosity) * volume / mean_sphere_volume(b.spec);
    if (n > 5e7) t.fail("radius", "the porosity and radii give over 5e7 grains");
    b.spec.count = std::size_t(std::llround(n));
  }
  const double solid = double(b.spec.count) * mean_sphere_volume(b.spec);
  if (b.source == "lattice" && solid > volume * 0.75)
    t.fail("count", "the grains' volume exceeds 75 % of the box: they cannot fit");

  TableReader& p = root.table("preparation");
  b.time_step = p.number("time_step", 0.0, 0.0, 1.0, "s");
  if (p.has("time_step") && !(b.time_step > 0.0))
    p.fail("time_step", "the time step must be positive (or leave it out for the estimate)");
  ContactModel prep;
  prep.damping = "none";
  b.contact = read_contact(p.table("contact"), prep);
  b.compaction_friction = p.number("compaction_friction", 0.0, 0.0, 10.0, "");
  b.settle_damping = p.number("damping", 0.7, 0.0, 0.99, "");
  b.compaction_time = p.number("compaction_time", 3.0, 0.0, 1e4, "s");
  b.settle_time = p.number("settle_time", 1.0, 0.0, 1e4, "s");
  b.ke_per_particle = p.number("ke_per_particle", 1e-6, 0.0, 1e6, "J", true);
  b.method = p.choice("method", "lattice", {"lattice", "expansion"});
  if (b.method == "expansion" && b.source == "data")
    p.fail("method", "a bed read from a data file is not prepared here (source = \"data\")");
  if (b.method == "lattice") {
    for (const char* k :
         {"initial_scale", "expansion_stages", "expansion_time", "expansion_friction"})
      if (p.has(k)) p.fail(k, "only with method = \"expansion\"");
  } else {
    b.initial_scale = p.number("initial_scale", 0.5, 0.05, 1.0, "");
    b.expansion_stages = int(p.integer("expansion_stages", 10, 1, 1000));
    b.expansion_time = p.number("expansion_time", 0.5, 0.0, 1e4, "s", true);
    b.expansion_friction = p.number("expansion_friction", 0.0, 0.0, 10.0, "");
    if (solid > volume * (1.0 - b.target_porosity) * 1.0001)
      t.fail("box", "the grains at the target porosity do not fit in the box's height");
  }
  return b;
}

std::string fmt(double v) {
  std::ostringstream m;
  m.precision(17);
  m << v;
  return m.str();
}

std::string shortest(double v) {  // the shortest text that reads back as the same double
  for (int p = 1; p <= 17; ++p) {
    std::ostringstream m;
    m.precision(p);
    m << v;
    if (std::stod(m.str()) == v) return m.str();
  }
  return fmt(v);
}

std::string law_key(const LawPolicy& law) {
  std::string key = ",";
  key.append(to_string(law.normal)).append(",").append(to_string(law.friction));
  return key.append(",").append(to_string(law.frame));
}

std::string contact_key(const ContactModel& c) {
  return c.stiffness + "," + fmt(c.estar) + "," + fmt(c.kappa) + "," + fmt(c.kn_sand) + "," +
         fmt(c.kn_wall) + "," + fmt(c.kn_rock) + "," + fmt(c.friction) + "," + c.damping + "," +
         fmt(c.local_damping) + "," + fmt(c.viscous_ratio) +
         // (the ball rule adds nothing: keys made before these options stay valid)
         (c.rock_stiffness == "ball" ? "" : "," + c.rock_stiffness + "," + fmt(c.rock_estar)) +
         (c.law == kSpecLaw ? std::string() : law_key(c.law)) +
         (c.rolling_friction == 0.0 && c.sand_rock_rolling() == 0.0
              ? std::string()
              : ",rolling," + fmt(c.rolling_friction) + "," + fmt(c.sand_rock_rolling()));
}

ImpactCase read_impact(const TomlDocument& doc, TableReader& root,
                       const std::vector<std::string>& overrides) {
  ImpactCase c;
  c.file = doc.file;
  c.name = root.text("name", std::filesystem::path(doc.file).stem().string());
  c.description = root.text("description", "");
  const std::string bed = root.text("bed", "");
  if (bed.empty()) root.fail("bed", "missing: the bed file this case starts from");
  const std::string bed_path = relative_to(doc.file, bed);
  if (!std::filesystem::exists(bed_path)) root.fail("bed", "no such bed file: " + bed_path);
  std::vector<std::string> bed_overrides;
  for (const auto& o : overrides)
    if (o.rfind("bed.", 0) == 0 || o.rfind("preparation.", 0) == 0) bed_overrides.push_back(o);
  c.bed = load_bed_case(bed_path, bed_overrides);
  c.contact = read_contact(root.table("contact"), ContactModel{});
  TableReader& r = root.table("rock");
  c.rock.shape = r.choice("shape", "sphere", {"sphere", "block"});
  if (c.rock.shape == "sphere") {
    c.rock.radius = r.required_number("radius", 0.0, 1e3, "m", true);
    for (const char* k : {"block", "pebble_radius"})
      if (r.has(k)) r.fail(k, "only with shape = \"block\"");
  } else {
    if (r.has("radius"))
      r.fail("radius", "a block's radius is that of the sphere of its volume: give block");
    const auto size = r.numbers("block", {}, 0.0, 1e3, "m", 3);
    if (size.size() != 3 || !(size[0] > 0 && size[1] > 0 && size[2] > 0))
      r.fail("block", "expected three positive extents [x, y, z] in m");
    c.rock.block = {size[0], size[1], size[2]};
    c.rock.pebble_radius = r.required_number("pebble_radius", 0.0, 1e3, "m", true);
    if (2 * c.rock.pebble_radius > std::min({size[0], size[1], size[2]}))
      r.fail("pebble_radius", "a pebble is wider than the block");
    c.rock.radius = std::cbrt(3.0 * size[0] * size[1] * size[2] / (4.0 * M_PI));
  }
  c.rock.density = r.number("density", 2187.0, 0.0, 1e6, "kg/m^3", true);
  c.rock.mass = r.number("mass", 0.0, 0.0, 1e12, "kg", true);
  if (r.has("mass") && r.has("density")) r.fail("mass", "give either mass or density, not both");
  c.rock.gap = r.number("gap", 0.005, 0.0, 1.0, "m");
  c.rock.local_damping = r.number("local_damping", 0.0, 0.0, 0.99, "");
  const Vec3d e = c.bed.spec.box.extent();
  // the rock's half extents in plan: its radius, or a block's half sides
  const double half_x = c.rock.shape == "block" ? 0.5 * c.rock.block.x : c.rock.radius,
               half_y = c.rock.shape == "block" ? 0.5 * c.rock.block.y : c.rock.radius;
  if (2.0 * half_x >= e.x || 2.0 * half_y >= e.y)
    r.fail(c.rock.shape == "block" ? "block" : "radius", "the rock (" + fmt(2 * half_x) + " x " +
                                                             fmt(2 * half_y) +
                                                             " m in plan) does not fit the box");

  TableReader& u = root.table("run");
  c.run.time_step = u.number("time_step", 0.0, 0.0, 1.0, "s");
  if (u.has("time_step") && !(c.run.time_step > 0.0))
    u.fail("time_step", "the time step must be positive (or leave it out for the estimate)");
  c.run.heights = root.numbers("heights", {50.0}, 0.0, 1e4, "m");
  for (double h : c.run.heights)
    if (!(h > 0.0)) root.fail("heights", "drop heights must be positive");
  c.run.max_time = u.number("max_time", 0.25, 0.0, 100.0, "s", true);
  c.run.rest_speed = u.number("rest_speed", 0.05, 0.0, 100.0, "m/s");
  c.run.rest_time = u.number("rest_time", 0.02, 0.0, 100.0, "s");
  c.run.end_on_rebound = u.boolean("end_on_rebound", true);
  c.run.settle_time = u.number("settle_time", 0.05, 0.0, 100.0, "s");
  c.run.settle_ke = u.number("settle_ke", 0.0, 0.0, 1e6, "J");
  c.run.settle_ratio = u.number("settle_ratio", 0.0, 0.0, 1.0, "");
  c.run.settle_damping = u.number("settle_damping", -1.0, 0.0, 0.99, "");
  if (!u.has("settle_damping")) c.run.settle_damping = -1.0;
  c.run.output_interval = u.number("output_interval", 1e-4, 0.0, 1.0, "s", true);
  c.run.snapshots = u.choice("snapshots", "cut", {"cut", "full", "none"});
  c.run.threads = int(u.integer("threads", 2, 1, 1024));
  c.run.max_overlap = u.number("max_overlap", SimulationConfig{}.max_overlap_fraction, 0.0, 20.0,
                               "(of the radius)", true);
  c.run.force_time_step = u.boolean("force_time_step", false);
  if (c.run.time_step > 0.0 && c.bed.source == "lattice") {
    const double crit = critical_time_step_estimate(c);
    if (c.run.time_step > kTimeStepSafety * crit && !c.run.force_time_step)
      u.fail("time_step", "time step " + fmt(c.run.time_step) + " s is above the stability limit " +
                              fmt(kTimeStepSafety * crit) + " s (0.3 x sqrt(m/k) = " + fmt(crit) +
                              " s for the lightest grain against its stiffest contact); lower it, "
                              "or set run.force_time_step = true to run it anyway");
  }

  for (TableReader* s : root.array_of_tables("series")) {
    SeriesSpec spec;
    spec.name = s->text("name", "");
    if (spec.name.empty()) s->fail("name", "every series needs a name");
    for (const auto& p : s->points("points", 2)) {
      if (std::abs(p[0]) + half_x > 0.5 * e.x || std::abs(p[1]) + half_y > 0.5 * e.y)
        s->fail("points", "the impact point (" + fmt(p[0]) + ", " + fmt(p[1]) +
                              ") relative to the bed centre puts the rock outside the bed (" +
                              fmt(e.x) + " x " + fmt(e.y) + " m)");
      spec.points.push_back({p[0], p[1]});
    }
    for (const auto& other : c.series)
      if (other.name == spec.name) s->fail("name", "two series are called \"" + spec.name + "\"");
    c.series.push_back(spec);
  }
  if (c.series.empty())
    root.fail("series", "missing: at least one [[series]] with name and points");
  return c;
}

}  // namespace

const char* to_string(NormalForce v) {
  return v == NormalForce::compressive ? "compressive" : "tensile";
}
const char* to_string(FrictionCap v) {
  return v == FrictionCap::elastic_spring ? "elastic-spring" : "damped-total";
}
const char* to_string(SpringFrame v) {
  return v == SpringFrame::every_step ? "every-step" : "above-round-off";
}

double critical_time_step_estimate(const ImpactCase& c) {
  // the engine's estimate for the lightest grain, before any grain exists
  const double r = c.bed.spec.rmin;
  const double m = c.bed.spec.density * 4.0 / 3.0 * M_PI * r * r * r;
  return critical_time_step(m, stiffest_contact(contact_table(c.contact), kSand, r));
}

double RockSpec::rock_mass() const {
  if (mass > 0.0) return mass;
  return density * (shape == "block" ? block.x * block.y * block.z
                                     : 4.0 / 3.0 * M_PI * radius * radius * radius);
}

std::vector<Vec3d> RockSpec::pebble_offsets() const {
  // along each axis, pebbles at most a diameter apart from face to face (touching or overlapping)
  auto along = [&](double extent) {
    const double span = extent - 2.0 * pebble_radius;
    const int n = span <= 0.0 ? 1 : int(std::ceil(span / (2.0 * pebble_radius))) + 1;
    std::vector<double> at(std::size_t(n), 0.0);
    for (int k = 0; k < n && n > 1; ++k) at[std::size_t(k)] = -0.5 * span + span * k / (n - 1);
    return at;
  };
  std::vector<Vec3d> out;
  for (const double z : along(block.z))
    for (const double y : along(block.y))
      for (const double x : along(block.x)) out.push_back({x, y, z});
  return out;
}

std::string BedCase::key() const {
  std::ostringstream m;
  m << "bed:" << name << "," << fmt(spec.box.upper.x) << "," << fmt(spec.box.upper.y) << ","
    << fmt(spec.box.upper.z) << "," << spec.count << "," << fmt(spec.rmin) << "," << fmt(spec.rmax)
    << "," << int(spec.distribution) << "," << fmt(spec.sigma_fraction) << "," << spec.seed << ","
    << fmt(spec.density) << "," << source << "," << data_file << "," << fmt(time_step) << ","
    << contact_key(contact) << "," << fmt(compaction_friction) << "," << fmt(settle_damping) << ","
    << fmt(compaction_time) << "," << fmt(settle_time) << "," << fmt(ke_per_particle);
  if (method == "expansion")  // (the lattice adds nothing: keys made before stay valid)
    m << ",expansion," << fmt(initial_scale) << "," << expansion_stages << ","
      << fmt(expansion_time) << "," << fmt(expansion_friction);
  return m.str();
}

std::string ImpactCase::settings_key() const {
  std::ostringstream m;
  m << bed.key() << "|" << contact_key(contact) << "|" << fmt(rock.radius) << ","
    << fmt(rock.rock_mass()) << "," << fmt(rock.gap) << "," << fmt(rock.local_damping)
    << (rock.shape == "sphere" ? std::string()
                               : ",block," + fmt(rock.block.x) + "," + fmt(rock.block.y) + "," +
                                     fmt(rock.block.z) + "," + fmt(rock.pebble_radius))
    << "|" << fmt(run.time_step) << "," << fmt(run.max_time) << "," << fmt(run.rest_speed) << ","
    << fmt(run.rest_time) << "," << fmt(run.settle_time) << "," << fmt(run.settle_ke) << ","
    << fmt(run.settle_ratio) << "," << fmt(run.settle_damping)
    << (run.end_on_rebound ? "" : ",falls back");
  return m.str();
}

BedCase load_bed_case(const std::string& path, const std::vector<std::string>& overrides) {
  TomlDocument doc = parse_toml_file(path);
  for (const auto& o : overrides) apply_override(doc, o);
  TableReader root(doc, doc.root, "");
  BedCase b = read_bed(doc, root);
  root.finish();
  return b;
}

std::vector<ImpactCase> load_impact_case(const std::string& path,
                                         const std::vector<std::string>& overrides) {
  TomlDocument base = parse_toml_file(path);
  std::vector<std::string> own;  // overrides of this file (bed keys go to the bed file)
  for (const auto& o : overrides)
    if (!(o.rfind("bed.", 0) == 0 || o.rfind("preparation.", 0) == 0)) own.push_back(o);
  for (const auto& o : own) apply_override(base, o);
  // The sweep: lists of values for keys; one case per combination.
  std::vector<std::pair<std::string, std::vector<std::string>>> sweep;
  if (const toml::node* s = base.root.get("sweep")) {
    if (!s->is_table()) throw Error(path + ": [sweep] must be a table of key = [values]");
    for (const auto& [k, v] : *s->as_table()) {
      const toml::array* a = v.as_array();
      if (!a || a->empty())
        throw Error(path + ": sweep key '" + std::string(k.str()) + "' needs a list of values");
      std::vector<std::string> values;
      for (const toml::node& e : *a) {
        std::ostringstream m;
        if (e.is_string())
          m << '"' << *e.value<std::string>() << '"';
        else if (e.is_floating_point())
          m << shortest(*e.value<double>());
        else if (e.is_integer())
          m << *e.value<std::int64_t>();
        else if (e.is_boolean())
          m << (*e.value<bool>() ? "true" : "false");
        else
          throw Error(path + ": sweep key '" + std::string(k.str()) +
                      "': values must be numbers, strings or booleans");
        values.push_back(m.str());
      }
      sweep.emplace_back(std::string(k.str()), values);
    }
    base.root.erase("sweep");
  }
  std::vector<ImpactCase> out;
  std::vector<std::size_t> idx(sweep.size(), 0);
  for (;;) {
    // Parsed again for each combination: a copied table loses the source lines of its keys.
    TomlDocument doc = parse_toml_file(path);
    doc.root.erase("sweep");
    for (const auto& o : own) apply_override(doc, o);
    std::string variant;
    std::vector<std::string> all = overrides;
    for (std::size_t k = 0; k < sweep.size(); ++k) {
      const std::string a = sweep[k].first + "=" + sweep[k].second[idx[k]];
      if (!(a.rfind("bed.", 0) == 0 || a.rfind("preparation.", 0) == 0))
        apply_override(doc, a, "sweep");
      all.push_back(a);
      variant += (variant.empty() ? "" : " ") + a;
    }
    TableReader root(doc, doc.root, "");
    try {
      ImpactCase c = read_impact(doc, root, all);
      root.finish();
      c.variant = variant;
      c.overrides = overrides;
      out.push_back(std::move(c));
    } catch (const Error& e) {
      if (variant.empty()) throw;
      throw Error(std::string(e.what()) + " [in the sweep combination " + variant + "]");
    }
    std::size_t k = 0;
    while (k < sweep.size() && ++idx[k] == sweep[k].second.size()) idx[k++] = 0;
    if (k == sweep.size()) break;
  }
  return out;
}

}  // namespace dem::cases
