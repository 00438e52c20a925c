#include "impact.hpp"

#include <chrono>
#include <cmath>
#include <optional>
#include <sstream>

#include "engine/errors.hpp"
#include "prepare.hpp"
#include "toml_reader.hpp"

namespace dem::cases {

namespace {
using Clock = std::chrono::steady_clock;
constexpr double kG = kGravity;  // the spec's g, as the engine's
}  // namespace

void apply_impact_stage(Simulation& sim, const ImpactCase& c) {
  sim.set_contact_table(contact_table(c.contact));
  sim.set_local_damping(c.contact.damping == "local" ? c.contact.local_damping : 0.0);
  sim.set_gravity({0, 0, -kG});
  sim.set_max_overlap_fraction(c.run.max_overlap);
  sim.set_allow_unstable_time_step(c.run.force_time_step);
  if (c.run.time_step > 0.0) {
    sim.set_time_step(c.run.time_step);
  } else {
    sim.set_time_step(sim.default_time_step());
  }
}

double rock_start_height(const Simulation& sim, double x, double y, double radius, double gap) {
  const ParticleStore& s = sim.particles();
  double top = -INFINITY;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double reach = radius + s.radius[i];
    const double d2 = (s.x[i] - x) * (s.x[i] - x) + (s.y[i] - y) * (s.y[i] - y);
    if (d2 < reach * reach) top = std::max(top, s.z[i] + std::sqrt(reach * reach - d2));
  }
  if (!std::isfinite(top)) throw Error("impact: no sand under the impact point");
  return top + gap;
}

// A block's centre: its lowest face `gap` above the highest grain under its footprint.
double block_start_height(const Simulation& sim, double x, double y, const Vec3d& block,
                          double gap) {
  const ParticleStore& s = sim.particles();
  double top = -INFINITY;
  for (std::size_t i = 0; i < s.size(); ++i)
    if (std::abs(s.x[i] - x) < 0.5 * block.x + s.radius[i] &&
        std::abs(s.y[i] - y) < 0.5 * block.y + s.radius[i])
      top = std::max(top, s.z[i] + s.radius[i]);
  if (!std::isfinite(top)) throw Error("impact: no sand under the impact point");
  return top + gap + 0.5 * block.z;
}

// The rock of a case, its lowest point `gap` above the sand under (x, y), falling at v0.
BodyId add_rock(Simulation& sim, const ImpactCase& c, double x, double y, double v0) {
  const RockSpec& rock = c.rock;
  const bool facet = c.contact.rock_stiffness == "facet";
  if (rock.shape == "sphere")
    return sim.add_large_sphere({{x, y, rock_start_height(sim, x, y, rock.radius, rock.gap)},
                                 {0, 0, -v0},
                                 {},
                                 rock.radius,
                                 rock.rock_mass(),
                                 kRock,
                                 false,
                                 rock.local_damping,
                                 facet});
  const Vec3d centre{x, y, block_start_height(sim, x, y, rock.block, rock.gap)};
  ClumpSpec clump;
  for (const Vec3d& o : rock.pebble_offsets())
    clump.centres.push_back(centre + o), clump.radii.push_back(rock.pebble_radius);
  clump.velocity = {0, 0, -v0}, clump.mass = rock.rock_mass(), clump.material = kRock;
  clump.local_damping = rock.local_damping, clump.facet_stiffness = facet;
  return sim.add_clump(clump);
}

ImpactResult run_impact(Simulation& sim, const ImpactContext& ctx, int index, double height,
                        double x, double y, std::vector<ImpactSample>& samples) {
  const ImpactCase& c = *ctx.c;
  const auto w0 = Clock::now();
  const std::uint64_t s0 = sim.steps();
  const PhaseTimes phases0 = sim.phase_times();
  const std::uint64_t rebuilds0 = sim.rebuilds(), partial0 = sim.partial_rebuilds(),
                      prunes0 = sim.prunes();
  ImpactResult r;
  r.index = index, r.x_m = x, r.y_m = y, r.height_m = height;
  r.v0 = std::sqrt(2.0 * kG * height);
  const double M = c.rock.rock_mass();
  const BodyId rock = add_rock(sim, c, x, y, r.v0);
  samples.clear();
  const double dt = sim.config().time_step;
  double t_contact = -1, next_sample = 0, still_since = -1, last_progress = 0;
  double vz_before = -r.v0;
  bool fell_below_weight = false, interrupted = false, first_step = true;
  std::optional<ImpactSample> pending;  // a sample waiting for its step's bed energy
  auto penetration = [&](const LargeBody& b) { return ctx.surface_z - b.lowest_point(); };
  // Every step the engine's watcher (Simulation::step) sees the rock at the step's end, before
  // the sand of that step is gathered; what the gather measures (the sand's kinetic energy, the
  // deepest sand-sand and sand-wall contacts) it reads at the next step's call, the last step's
  // after the stop. No step needs the whole state: every one keeps the engine's fused pass.
  const auto take_gathered = [&](const Simulation& s) {  // of the step before
    const OverlapDepths depth = s.overlap_depths();
    r.deepest_sand_overlap = std::max(r.deepest_sand_overlap, depth.sand_sand);
    r.deepest_wall_overlap = std::max(r.deepest_wall_overlap, depth.sand_wall);
    if (pending) {
      pending->bed_kinetic = s.gathered_sand_kinetic_energy();
      samples.push_back(*pending);
      pending.reset();
    }
  };
  using Watch = Simulation::Watch;
  const auto watch = [&](const Simulation& s) -> Watch {
    if (ctx.stop && ctx.stop->load()) return interrupted = true, Watch::stop;
    if (!first_step) take_gathered(s);
    first_step = false;
    const LargeBody& b = s.body(rock);
    r.deepest_rock_overlap = std::max(r.deepest_rock_overlap, s.overlap_depths().sand_body);
    const double t_abs = s.time();
    if (t_contact < 0) {
      if (b.sand_contacts == 0) {
        if (b.lowest_point() < s.config().domain.lower.z - 1.0)  // 1 m below the floor
          throw Error("impact: the rock fell through the bed");
        return Watch::go_on;
      }
      t_contact = t_abs - dt;  // the contact began during this step
    }
    const double t = t_abs - t_contact;
    // the sand's force on the rock (the impact force), the walls' apart
    const double fz = b.sand_force.z, fm = std::sqrt(norm2(b.sand_force));
    const double wall_z = b.wall_force.z;
    const double ma = M * (b.velocity.z - vz_before) / dt + M * kG;  // M (a + g), over the step
    vz_before = b.velocity.z;
    const double pen = penetration(b);
    if (fz > r.peak_force_kN * 1e3) {
      r.peak_force_kN = fz / 1e3, r.peak_time_s = t, r.penetration_at_peak_m = pen;
      fell_below_weight = false, r.rebound_speed_m_s = 0.0;
    }
    r.peak_force_magnitude_kN = std::max(r.peak_force_magnitude_kN, fm / 1e3);
    r.peak_normal_sum_kN = std::max(r.peak_normal_sum_kN, b.sand_normal_sum / 1e3);
    r.peak_force_ma_kN = std::max(r.peak_force_ma_kN, ma / 1e3);
    r.peak_wall_force_kN = std::max(r.peak_wall_force_kN, std::sqrt(norm2(b.wall_force)) / 1e3);
    if (b.wall_contacts > 0 && std::isnan(r.first_wall_contact_s)) r.first_wall_contact_s = t;
    r.rebound_speed_m_s = std::max(r.rebound_speed_m_s, b.velocity.z);
    if (!fell_below_weight && r.peak_force_kN > 0 && fz < M * kG) {
      fell_below_weight = true;
      r.contact_duration_s = t;
      r.penetration_pulse_end_m = pen;
    }
    if (pen > r.max_penetration_m) r.max_penetration_m = pen, r.max_penetration_time_s = t;
    if (std::isnan(r.penetration_50ms_m) && t >= 0.05) r.penetration_50ms_m = pen;
    if (std::isnan(r.penetration_100ms_m) && t >= 0.1) r.penetration_100ms_m = pen;
    if (t >= next_sample - 1e-12) {
      pending = ImpactSample{t,       fz / 1e3,     fm / 1e3,
                             pen,     b.position.z, b.velocity.z,
                             0.0,     wall_z / 1e3, b.sand_normal_sum / 1e3,
                             ma / 1e3};
      next_sample += c.run.output_interval;
    }
    // end criteria
    const double speed = std::sqrt(norm2(b.velocity));
    const bool left = c.run.end_on_rebound && b.sand_contacts == 0 && b.velocity.z > 0.0;
    if ((speed < c.run.rest_speed && b.sand_contacts > 0) || left) {  // (not at a flight's apex)
      if (still_since < 0) still_since = t;
    } else {
      still_since = -1;
    }
    std::string end;
    if (still_since >= 0 && t - still_since >= c.run.rest_time)
      end = left ? "left the bed" : "rest";
    if (t >= c.run.max_time) end = "max_time";
    if (ctx.progress) {
      const double wall = std::chrono::duration<double>(Clock::now() - w0).count();
      if (wall - last_progress > 3.0) ctx.progress(t, r), last_progress = wall;
    }
    if (!end.empty()) {
      r.ended_by = end;
      r.end_time_s = t;
      r.end_speed_m_s = speed;
      r.residual_penetration_m = pen;
      if (end == "rest") r.penetration_at_rest_m = pen;
      return Watch::stop;
    }
    return Watch::go_on;
  };
  while (r.ended_by.empty() && !interrupted)                 // (a watcher's stop ends the call)
    sim.step(std::uint64_t(1) << 40, watch, take_gathered);  // (look: after the stop)
  if (interrupted) throw Interrupted();
  if (!fell_below_weight) r.duration_complete = false, r.contact_duration_s = r.end_time_s;
  r.rock = rock;
  r.steps = sim.steps() - s0;
  r.wall_s = std::chrono::duration<double>(Clock::now() - w0).count();
  r.phases = sim.phase_times().since(phases0);
  r.rebuilds = sim.rebuilds() - rebuilds0, r.partial_rebuilds = sim.partial_rebuilds() - partial0;
  r.prunes = sim.prunes() - prunes0;
  return r;
}

double settle_after_impact(Simulation& sim, const ImpactContext& ctx) {
  const RunSettings& run = ctx.c->run;
  if (run.settle_damping >= 0.0) sim.set_local_damping(run.settle_damping);
  const double t0 = sim.time();
  const std::uint64_t chunk = 100;
  while (sim.time() - t0 < run.settle_time - 1e-12) {
    if (ctx.stop && ctx.stop->load()) throw Interrupted();
    const auto left = std::uint64_t(
        std::ceil((run.settle_time - (sim.time() - t0)) / sim.config().time_step - 1e-9));
    sim.step(std::min(chunk, std::max<std::uint64_t>(left, 1)));
    if (run.settle_ke > 0.0 &&
        sim.sand_kinetic_energy() < run.settle_ke * double(sim.particle_count()))
      break;
    if (run.settle_ratio > 0.0 && sim.unbalanced_force_ratio() < run.settle_ratio) break;
  }
  return sim.time() - t0;
}

namespace {
using Observable = std::pair<const char*, double (*)(const ImpactResult&)>;
const std::vector<Observable>& observable_table() {
  static const std::vector<Observable> table = {
      {"peak_force_kN", [](const ImpactResult& r) { return r.peak_force_kN; }},
      {"peak_force_magnitude_kN", [](const ImpactResult& r) { return r.peak_force_magnitude_kN; }},
      {"peak_normal_sum_kN", [](const ImpactResult& r) { return r.peak_normal_sum_kN; }},
      {"peak_force_ma_kN", [](const ImpactResult& r) { return r.peak_force_ma_kN; }},
      {"peak_wall_force_kN", [](const ImpactResult& r) { return r.peak_wall_force_kN; }},
      {"peak_time_s", [](const ImpactResult& r) { return r.peak_time_s; }},
      {"contact_duration_s", [](const ImpactResult& r) { return r.contact_duration_s; }},
      {"penetration_at_peak_m", [](const ImpactResult& r) { return r.penetration_at_peak_m; }},
      {"penetration_pulse_end_m", [](const ImpactResult& r) { return r.penetration_pulse_end_m; }},
      {"max_penetration_m", [](const ImpactResult& r) { return r.max_penetration_m; }},
      {"residual_penetration_m", [](const ImpactResult& r) { return r.residual_penetration_m; }},
      {"penetration_at_rest_m", [](const ImpactResult& r) { return r.penetration_at_rest_m; }},
      {"penetration_50ms_m", [](const ImpactResult& r) { return r.penetration_50ms_m; }},
      {"penetration_100ms_m", [](const ImpactResult& r) { return r.penetration_100ms_m; }},
      {"rebound_speed_m_s", [](const ImpactResult& r) { return r.rebound_speed_m_s; }},
      {"end_time_s", [](const ImpactResult& r) { return r.end_time_s; }},
      {"end_speed_m_s", [](const ImpactResult& r) { return r.end_speed_m_s; }},
      {"touched_wall",
       [](const ImpactResult& r) { return std::isfinite(r.first_wall_contact_s) ? 1.0 : 0.0; }},
      {"ended_at_max_time",
       [](const ImpactResult& r) { return r.ended_by == "max_time" ? 1.0 : 0.0; }},
  };
  return table;
}
}  // namespace

const std::vector<std::string>& impact_observables() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& [name, f] : observable_table()) n.emplace_back(name);
    return n;
  }();
  return names;
}

double impact_observable(const ImpactResult& r, const std::string& name) {
  for (const auto& [n, f] : observable_table())
    if (name == n) return f(r);
  throw Error("unknown impact observable '" + name + "'");
}

std::string impact_result_toml(const ImpactResult& r) {
  std::ostringstream m;
  m.precision(17);
  auto num = [&](const char* k, double v) {
    m << k << " = ";
    if (std::isnan(v))
      m << "nan";
    else
      m << v;
    m << "\n";
  };
  m << "kind = \"impact\"\nindex = " << r.index << "\n";
  num("x_m", r.x_m), num("y_m", r.y_m), num("height_m", r.height_m), num("v0_m_s", r.v0);
  num("peak_force_kN", r.peak_force_kN), num("peak_force_magnitude_kN", r.peak_force_magnitude_kN);
  num("peak_time_s", r.peak_time_s), num("contact_duration_s", r.contact_duration_s);
  num("peak_wall_force_kN", r.peak_wall_force_kN),
      num("first_wall_contact_s", r.first_wall_contact_s);
  num("peak_normal_sum_kN", r.peak_normal_sum_kN), num("peak_force_ma_kN", r.peak_force_ma_kN);
  num("penetration_at_peak_m", r.penetration_at_peak_m);
  num("penetration_pulse_end_m", r.penetration_pulse_end_m);
  num("penetration_at_rest_m", r.penetration_at_rest_m);
  num("rebound_speed_m_s", r.rebound_speed_m_s);
  num("deepest_sand_overlap", r.deepest_sand_overlap);
  num("deepest_wall_overlap", r.deepest_wall_overlap);
  num("deepest_rock_overlap", r.deepest_rock_overlap);
  m << "duration_complete = " << (r.duration_complete ? "true" : "false") << "\n";
  num("max_penetration_m", r.max_penetration_m),
      num("max_penetration_time_s", r.max_penetration_time_s);
  num("residual_penetration_m", r.residual_penetration_m);
  num("penetration_50ms_m", r.penetration_50ms_m),
      num("penetration_100ms_m", r.penetration_100ms_m);
  m << "ended_by = \"" << r.ended_by << "\"\n";
  num("end_time_s", r.end_time_s), num("end_speed_m_s", r.end_speed_m_s);
  m << "steps = " << r.steps << "\n";
  num("wall_s", r.wall_s);
  m << "rebuilds = " << r.rebuilds << "\npartial_rebuilds = " << r.partial_rebuilds
    << "\nprunes = " << r.prunes << "\n";
  m << "phases_s = {";  // inline: the text is also an [[impact]] of a calibration's record
  const char* sep = " ";
  PhaseTimes::each(r.phases,
                   [&](const char* k, double v) { m << sep << k << " = " << v, sep = ", "; });
  m << " }\n";
  return m.str();
}

ImpactResult impact_result_from_toml(const std::string& text, const std::string& source) {
  TomlDocument doc = parse_toml_text(text, source);
  TableReader t(doc, doc.root, "");
  if (t.text("kind", "") != "impact") throw Error(source + ": not an impact result");
  ImpactResult r;
  auto num = [&](const char* k) {
    const toml::node* n = doc.root.get(k);
    if (n && n->is_floating_point() && std::isnan(*n->value<double>())) {
      t.touch(k);
      return double(NAN);
    }
    return t.required_number(k, -1e300, 1e300, "");
  };
  r.index = int(t.integer("index", 0, 0, 1 << 30));
  r.x_m = num("x_m"), r.y_m = num("y_m"), r.height_m = num("height_m"), r.v0 = num("v0_m_s");
  r.peak_force_kN = num("peak_force_kN"),
  r.peak_force_magnitude_kN = num("peak_force_magnitude_kN");
  r.peak_time_s = num("peak_time_s"), r.contact_duration_s = num("contact_duration_s");
  r.duration_complete = t.boolean("duration_complete", true);
  r.peak_wall_force_kN = num("peak_wall_force_kN"),
  r.first_wall_contact_s = num("first_wall_contact_s");
  r.peak_normal_sum_kN = num("peak_normal_sum_kN"), r.peak_force_ma_kN = num("peak_force_ma_kN");
  r.penetration_at_peak_m = num("penetration_at_peak_m");
  r.penetration_pulse_end_m = num("penetration_pulse_end_m");
  r.penetration_at_rest_m = num("penetration_at_rest_m");
  r.rebound_speed_m_s = num("rebound_speed_m_s");
  const auto optional_num = [&](const char* k) { return doc.root.get(k) ? num(k) : double(NAN); };
  r.deepest_sand_overlap = optional_num("deepest_sand_overlap");
  r.deepest_wall_overlap = optional_num("deepest_wall_overlap");
  r.deepest_rock_overlap = optional_num("deepest_rock_overlap");
  r.max_penetration_m = num("max_penetration_m"),
  r.max_penetration_time_s = num("max_penetration_time_s");
  r.residual_penetration_m = num("residual_penetration_m");
  r.penetration_50ms_m = num("penetration_50ms_m"),
  r.penetration_100ms_m = num("penetration_100ms_m");
  r.ended_by = t.text("ended_by", "");
  r.end_time_s = num("end_time_s"), r.end_speed_m_s = num("end_speed_m_s");
  r.steps = std::uint64_t(t.integer("steps", 0, 0, 1ll << 62));
  r.wall_s = num("wall_s");
  const auto count = [&](const char* k) { return std::uint64_t(t.integer(k, 0, 0, 1ll << 62)); };
  r.rebuilds = count("rebuilds"), r.partial_rebuilds = count("partial_rebuilds");
  r.prunes = count("prunes");
  TableReader& phases = t.table("phases_s");
  PhaseTimes::each(r.phases,
                   [&](const char* k, double& v) { v = phases.number(k, 0, 0, 1e300, "s"); });
  t.finish();
  return r;
}

std::string impact_csv(const std::vector<ImpactSample>& samples) {
  std::string out = std::string(kImpactCsvHeader) + "\n";
  char line[256];
  for (const auto& s : samples) {
    std::snprintf(line, sizeof line, "%.6f,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g\n", s.t,
                  s.force_z, s.force, s.penetration, s.rock_z, s.rock_vz, s.bed_kinetic,
                  s.wall_force_z, s.normal_sum, s.force_ma);
    out += line;
  }
  return out;
}

}  // namespace dem::cases
