#include "series.hpp"

#include <toml++/toml.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <sstream>

#include "engine/checkpoint.hpp"
#include "engine/errors.hpp"
#include "engine/files.hpp"
#include "engine_fingerprint.hpp"
#include "plot_script.hpp"
#include "text_format.hpp"
#include "vtk_output.hpp"

namespace dem::cases {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

std::string slug(const std::string& s) {
  std::string o;
  for (char ch : s) {
    if (std::isalnum(static_cast<unsigned char>(ch)) || ch == '.' || ch == '-')
      o += ch;
    else if (!o.empty() && o.back() != '_')
      o += '_';
  }
  while (!o.empty() && o.back() == '_') o.pop_back();
  return o.empty() ? "x" : o;
}

std::string fmt(double v) {
  std::ostringstream m;
  m.precision(17);
  m << v;
  return m.str();
}

std::string short_num(double v) {
  std::ostringstream m;
  m << v;
  return m.str();
}

std::vector<double> z_by_id(const SimulationState& st) {
  std::vector<double> z(st.next_particle_id, 0.0);
  for (std::size_t i = 0; i < st.store.size(); ++i) z[st.store.id[i]] = st.store.z[i];
  return z;
}

void copy_into(const fs::path& from, const fs::path& to) {
  if (fs::exists(from)) write_file_atomically(to.string(), read_file(from.string()));
}

void write_impact_csv_partial(const fs::path& item, const std::vector<ImpactSample>& samples) {
  write_file_atomically((item / "failed_impact.csv").string(), impact_csv(samples));
}

}  // namespace

std::string default_cache_dir() {
  const char* env = std::getenv("DEM_CACHE");
  return env && *env ? env : "dem-cache";
}

namespace {

// One series of a case run: a variant, a series and a drop height (plan order: variant-major,
// then the case's series, then its heights).
struct Job {
  const ImpactCase* c;
  const SeriesSpec* s;
  double h;
};

std::vector<Job> plan_jobs(const std::vector<ImpactCase>& variants) {
  std::vector<Job> jobs;
  for (const auto& v : variants)
    for (const auto& s : v.series)
      for (double h : v.run.heights) jobs.push_back({&v, &s, h});
  return jobs;
}

std::string series_dir(const Job& job) {
  return (job.c->variant.empty() ? "" : slug(job.c->variant) + "/") + slug(job.s->name) + "-H" +
         short_num(job.h);
}

using Say = std::function<void(const std::string&)>;

// The prepared bed of a case run, and what its stored impacts are keyed by.
struct CaseBed {
  PreparedBed bed;
  std::string identity;    // the bed grain by grain, and the engine
  std::vector<double> z0;  // initial heights by particle id (snapshots)
  Box box;                 // the bed's footprint, up to its surface
  double rmax = 0;
};

CaseBed open_case_bed(const std::vector<ImpactCase>& variants, const RunOptions& o, int threads,
                      const Say& say) {
  const ImpactCase& first = variants.front();
  // The same for every variant: the sweep may not change the bed.
  for (const auto& v : variants)
    if (v.bed.key() != first.bed.key())
      throw Error(first.file + ": a sweep may not change the bed (bed.* or preparation.* keys)");
  CaseBed cb;
  cb.bed = o.bed_file.empty()
               ? load_or_prepare_bed(first.bed, threads,
                                     o.cache_dir.empty() ? default_cache_dir() : o.cache_dir, say)
               : load_bed_file(o.bed_file, first.bed, threads);
  // A stored impact is reused only for the same bed, grain by grain (a bed prepared again by
  // another engine is another bed), and the same engine.
  cb.identity =
      (o.bed_file.empty() ? first.bed.key() + "|state:" + hex(fnv1a64(read_file(cb.bed.checkpoint)))
                          : "file:" + hex(fnv1a64(read_file(o.bed_file)))) +
      "|engine:" + kEngineFingerprint;
  const auto& dom = cb.bed.state.config.domain;
  cb.z0 = z_by_id(cb.bed.state);
  cb.box = Box{dom.lower, {dom.upper.x, dom.upper.y, dom.lower.z + cb.bed.report.surface_m}};
  for (double r : cb.bed.state.store.radius) cb.rmax = std::max(cb.rmax, r);
  return cb;
}

// The key of every impact of a job, in order, before any bed exists (what decides whether two
// series share impacts): the settings, the bed asked for, the height and the points so far.
std::vector<std::string> logical_impact_keys(const Job& job, const std::string& bed_source) {
  std::vector<std::string> keys;
  std::string key = job.c->settings_key();
  key.append("|").append(bed_source).append("|H=").append(fmt(job.h));
  for (const auto& p : job.s->points) {  // (append: GCC 12's -Wrestrict misfires on a + chain)
    key.append("|").append(fmt(p[0])).append(",").append(fmt(p[1]));
    keys.push_back(key);
  }
  return keys;
}

// Progress over a whole case run (the ETA lines).
struct Progress {
  std::size_t total_impacts = 0, done_impacts = 0;
  double planned = 0;    // simulated seconds still to run (upper bound)
  double simulated = 0;  // simulated seconds run so far
  Clock::time_point start = Clock::now();
};

Progress progress_of(const std::vector<Job>& jobs) {
  Progress pg;
  for (const auto& j : jobs) {
    pg.total_impacts += j.s->points.size();
    pg.planned += double(j.s->points.size()) * (j.c->run.max_time + j.c->run.settle_time);
  }
  return pg;
}

// Where each series' outputs go, and what a series leaves there.
struct SeriesOutput {
  std::string out_dir, store;
  bool series_files = true;  // false: only the store (a unit run for another process)
};

constexpr const char* kFailureRecord = "failure.toml";  // an impact that went unstable

// The stored failure of an impact, if one was recorded under this overlap guard (the guard is
// not part of an impact's key: it changes nothing but whether the impact stops).
std::optional<toml::table> stored_failure(const fs::path& item, double max_overlap) {
  const std::string rec = (item / kFailureRecord).string();
  if (!fs::exists(rec)) return std::nullopt;
  toml::table t;
  try {
    t = toml::parse_file(rec);
  } catch (const toml::parse_error& e) {
    throw Error(rec + ": a stored failure record that cannot be read (" +
                std::string(e.description()) + "); delete " + item.string() +
                " to run the impact again");
  }
  double guard = -1.0;  // (written with 17 digits: read back as the same number)
  if (const toml::node* g = t.get("max_overlap")) {
    if (g->is_floating_point()) guard = *g->value<double>();
    if (g->is_integer()) guard = double(*g->value<std::int64_t>());
  }
  if (std::abs(guard - max_overlap) > 1e-12) return std::nullopt;
  return t;
}

// Runs (or reuses from the store) the impacts of one series.
SeriesResult run_series(const Job& job, const CaseBed& cb, const SeriesOutput& out,
                        const RunOptions& o, int threads, Progress& pg, SeriesCounts& counts,
                        double& dt, const Say& say) {
  const auto tidy = [&](const fs::path& d) {  // a run killed mid-write leaves temporary files
    if (const int n = remove_stale_temporaries(d.string()))
      say("removed " + std::to_string(n) + " unfinished file(s) of an interrupted run from " +
          d.string());
  };
  const ImpactCase& c = *job.c;
  SeriesResult sr;
  sr.name = job.s->name, sr.variant = c.variant, sr.c = &c, sr.height_m = job.h;
  sr.dir = series_dir(job);
  const fs::path dir = fs::path(out.out_dir) / sr.dir;
  if (out.series_files) {
    fs::create_directories(dir);
    tidy(dir);
  }
  std::string key = c.settings_key() + "|" + cb.identity + "|H=" + fmt(job.h);
  std::string last_state;  // checkpoint of the last finished impact ("" : the bed)
  std::unique_ptr<Simulation> sim;
  std::vector<std::pair<double, std::string>> snapshots;
  const double cx = 0.5 * (cb.box.lower.x + cb.box.upper.x);
  const double cy = 0.5 * (cb.box.lower.y + cb.box.upper.y);
  int index = 0;
  for (const auto& p : job.s->points) {
    if (o.stop && o.stop->load()) throw Interrupted();
    ++index;
    key.append("|").append(fmt(p[0])).append(",").append(fmt(p[1]));
    const fs::path item = fs::path(out.store) / hex(fnv1a64(key));
    const fs::path ckpt = item / "state.ckpt";
    const std::string tag = "impact_" + std::to_string(index);
    ImpactResult r;
    tidy(item);
    if (fs::exists(ckpt)) {  // finished before (this run, an earlier one, or another series)
      Checkpoint cp = read_checkpoint(ckpt.string());
      r = impact_result_from_toml(cp.metadata, ckpt.string());
      sim.reset();
      last_state = ckpt.string();
      ++counts.impacts_reused;
      say("  " + sr.dir + " " + tag + ": finished earlier, reused (" + item.string() + ")");
    } else if (const auto failure = stored_failure(item, c.run.max_overlap)) {
      // went unstable before, under the same guard (its key leaves the guard out): it would again
      sr.failed = (*failure)["failed"].value_or(tag + ": unstable");
      ++counts.impacts_failed;
      say("  " + sr.dir + " " + sr.failed + " (stored; delete " + item.string() +
          " to run it again)");
      break;
    } else {
      if (!sim) {
        if (last_state.empty())
          sim = std::make_unique<Simulation>(cb.bed.state, threads);
        else
          sim = std::make_unique<Simulation>(read_checkpoint(last_state).state, threads);
      }
      apply_impact_stage(*sim, c);
      dt = sim->config().time_step;
      ImpactContext ctx;
      ctx.c = &c;
      ctx.surface_z = cb.box.upper.z;  // the floor's z + the surface's height above it
      ctx.stop = o.stop;
      const auto impact_start = Clock::now();
      const std::uint64_t impact_steps0 = sim->steps();
      const double sim_t0 = sim->time();
      ctx.progress = [&](double t, const ImpactResult& so_far) {
        if (o.quiet) return;
        const double wall = std::chrono::duration<double>(Clock::now() - pg.start).count();
        const double now_sim = pg.simulated + (sim->time() - sim_t0);
        const double rate = now_sim / std::max(wall, 1e-9);
        const double steps_s =
            double(sim->steps() - impact_steps0) /
            std::max(1e-9, std::chrono::duration<double>(Clock::now() - impact_start).count());
        char line[400];
        std::snprintf(line, sizeof line,
                      "  [%zu/%zu] %s %s: t = %.4f s, peak %.1f kN, penetration %.3f m | %.0f "
                      "steps/s | ETA %s",
                      pg.done_impacts + 1, pg.total_impacts, sr.dir.c_str(), tag.c_str(), t,
                      so_far.peak_force_kN, so_far.max_penetration_m, steps_s,
                      eta_text((pg.planned - now_sim) / std::max(rate, 1e-12)).c_str());
        say(line);
      };
      std::vector<ImpactSample> samples;
      const std::uint64_t steps0 = sim->steps();
      try {
        r = run_impact(*sim, ctx, index, job.h, cx + p[0], cy + p[1], samples);
      } catch (const Error& e) {  // unstable: keep the state for inspection, results stay valid
        fs::create_directories(item);
        const std::string last = (item / "failed.ckpt").string();
        std::string where = "; the last state is in " + last;
        try {
          write_checkpoint(last, sim->capture_state(), "kind = \"failed impact\"\n");
        } catch (const std::exception& e2) {
          where = "; the last state could not be saved: " + std::string(e2.what());
        }
        write_impact_csv_partial(item, samples);
        // This series cannot go on; the others can (they start from the prepared bed).
        sr.failed = tag + ": " + e.what() + where;
        // Recorded under the impact's key: the engine is deterministic, the same impact would
        // go unstable again (a resumed run, or another process, reads it instead).
        std::ostringstream rec;
        rec.precision(17);
        rec << "kind = \"unstable impact\"\nfailed = " << toml::value<std::string>(sr.failed)
            << "\nmax_overlap = " << c.run.max_overlap << "\n";
        write_file_atomically((item / kFailureRecord).string(), rec.str());
        say("  " + sr.dir + " " + sr.failed +
            "; the impacts finished before are kept, the series stops here");
        ++counts.impacts_failed;
        break;
      }
      fs::create_directories(item);
      write_file_atomically((item / "impact.csv").string(), impact_csv(samples));
      if (c.run.snapshots != "none") {
        const SnapshotSelection sel{c.run.snapshots == "cut", cy + p[1], 2.0 * cb.rmax};
        write_file_atomically((item / "snapshot.vtp").string(), vtp_snapshot(*sim, cb.z0, sel));
        write_file_atomically((item / "cut.csv").string(),
                              cut_csv(*sim, cb.z0, {true, cy + p[1], 2.0 * cb.rmax}));
      }
      sim->remove_large_body(r.rock);
      settle_after_impact(*sim, ctx);
      counts.steps += sim->steps() - steps0;
      counts.particle_steps += (sim->steps() - steps0) * sim->particle_count();
      pg.simulated += sim->time() - sim_t0;
      // The state last: its presence marks the impact finished. The run continues from the
      // stored state, exactly as a resumed run would.
      SimulationState st = sim->capture_state();
      write_checkpoint(ckpt.string(), st, impact_result_toml(r));
      sim = std::make_unique<Simulation>(st, threads);
      last_state = ckpt.string();
      ++counts.impacts_run;
      char line[300];
      std::snprintf(line, sizeof line,
                    "  %s %s: peak %.1f kN at %.4f s, max penetration %.3f m, residual %.3f m "
                    "(ended by %s at %.3f s, rock speed %.3f m/s; %.1f s wall)",
                    sr.dir.c_str(), tag.c_str(), r.peak_force_kN, r.peak_time_s,
                    r.max_penetration_m, r.residual_penetration_m, r.ended_by.c_str(), r.end_time_s,
                    r.end_speed_m_s, r.wall_s);
      say(line);
    }
    ++pg.done_impacts;
    pg.planned -= c.run.max_time + c.run.settle_time;
    pg.planned = std::max(pg.planned, pg.simulated);
    if (out.series_files) {
      copy_into(item / "impact.csv", dir / (tag + ".csv"));
      copy_into(item / "snapshot.vtp", dir / (tag + ".vtp"));
      copy_into(item / "cut.csv", dir / (tag + "_cut.csv"));
      write_file_atomically((dir / (tag + ".toml")).string(), impact_result_toml(r));
    }
    if (fs::exists(item / "snapshot.vtp")) snapshots.emplace_back(index, tag + ".vtp");
    sr.impacts.push_back(r);
  }
  if (out.series_files && !snapshots.empty())
    write_file_atomically((dir / "snapshots.pvd").string(), pvd_collection(snapshots));
  return sr;
}

std::string store_of(const RunOptions& o) {
  return o.store_dir.empty() ? o.out_dir + "/impacts" : o.store_dir;
}

RunOptions run_options_of(const CaseRequest& q) {
  RunOptions ro;
  ro.out_dir = q.out_dir, ro.store_dir = q.store_dir, ro.cache_dir = q.cache_dir;
  ro.bed_file = q.bed_file, ro.threads = q.threads;
  return ro;
}

}  // namespace

CaseRequest case_request(const std::vector<ImpactCase>& variants, const RunOptions& o) {
  CaseRequest q;
  q.case_file = variants.front().file;
  q.overrides = variants.front().overrides;
  // the cache as this process resolves it ($DEM_CACHE need not reach the other ranks)
  q.out_dir = o.out_dir, q.store_dir = store_of(o);
  q.cache_dir = o.cache_dir.empty() ? default_cache_dir() : o.cache_dir;
  q.bed_file = o.bed_file;
  q.threads = o.threads > 0 ? o.threads : variants.front().run.threads;
  return q;
}

UnitGraph plan_units(const std::vector<CaseRequest>& requests) {
  UnitGraph g;
  std::vector<std::vector<std::string>> keys;  // per unit: its impacts' logical keys
  auto add = [&](WorkUnit u, std::vector<std::size_t> after, std::vector<std::string> k) {
    g.units.push_back(std::move(u));
    g.after.push_back(std::move(after));
    keys.push_back(std::move(k));
    return g.units.size() - 1;
  };
  for (const CaseRequest& q : requests) {
    std::vector<ImpactCase> variants;
    try {
      variants = load_impact_case(q.case_file, q.overrides);
    } catch (const Error& e) {
      g.refused.push_back(q.case_file + ": " + e.what());
      continue;
    }
    const ImpactCase& first = variants.front();
    // The bed: prepared once, before any series of it (a bed file is read by each series).
    std::vector<std::size_t> after;
    std::string bed_source = "file:" + q.bed_file;
    if (q.bed_file.empty()) {
      const std::string cache = q.cache_dir.empty() ? default_cache_dir() : q.cache_dir;
      bed_source = "bed:" + bed_checkpoint_path(cache, first.bed);
      std::size_t bed_unit = g.units.size();
      for (std::size_t u = 0; u < g.units.size(); ++u)
        if (g.units[u].key == bed_source) bed_unit = u;
      if (bed_unit == g.units.size()) {
        WorkUnit u;
        u.kind = WorkUnit::Kind::bed, u.request = q, u.label = "bed " + first.bed.name;
        u.key = bed_source;
        bed_unit = add(std::move(u), {}, {});
      }
      after.push_back(bed_unit);
    }
    const std::vector<Job> jobs = plan_jobs(variants);
    for (std::size_t j = 0; j < jobs.size(); ++j) {
      std::vector<std::string> k = logical_impact_keys(jobs[j], bed_source);
      // Waits for the earlier series that runs the most of its first impacts (it reuses them).
      std::size_t best = g.units.size(), shared = 0;
      for (std::size_t u = 0; u < g.units.size(); ++u) {
        std::size_t n = 0;
        while (n < k.size() && n < keys[u].size() && keys[u][n] == k[n]) ++n;
        if (n > shared) best = u, shared = n;
      }
      std::vector<std::size_t> a = after;
      if (best < g.units.size()) a.push_back(best);
      WorkUnit u;
      u.kind = WorkUnit::Kind::series, u.request = q, u.job = j;
      u.label = first.name + " / " + series_dir(jobs[j]);
      u.key = series_unit_key(q.out_dir, j);
      u.bound_s =
          double(jobs[j].s->points.size()) * (jobs[j].c->run.max_time + jobs[j].c->run.settle_time);
      u.height_m = jobs[j].h;
      add(std::move(u), std::move(a), std::move(k));
    }
  }
  return g;
}

UnitOutcome run_unit(const WorkUnit& unit, const std::atomic<bool>* stop, bool quiet) {
  UnitOutcome out;
  try {
    const std::vector<ImpactCase> variants =
        load_impact_case(unit.request.case_file, unit.request.overrides);
    RunOptions ro = run_options_of(unit.request);
    ro.stop = stop, ro.quiet = quiet;
    const int threads = ro.threads > 0 ? ro.threads : variants.front().run.threads;
    const Say say = [&](const std::string& l) {
      if (!quiet) std::fprintf(stderr, "%s\n", l.c_str());
    };
    const CaseBed cb = open_case_bed(variants, ro, threads, say);
    if (unit.kind == WorkUnit::Kind::bed) return out;
    const std::vector<Job> jobs = plan_jobs(variants);
    if (unit.job >= jobs.size())
      throw Error(unit.request.case_file + ": no series " + std::to_string(unit.job) +
                  " in this case (the case file changed while the job ran?)");
    Progress pg = progress_of({jobs[unit.job]});
    double dt = 0;
    const SeriesOutput so{ro.out_dir, store_of(ro), false};
    fs::create_directories(so.store);
    run_series(jobs[unit.job], cb, so, ro, threads, pg, out.counts, dt, say);
    out.counts.wall_s = std::chrono::duration<double>(Clock::now() - pg.start).count();
  } catch (const Interrupted&) {
    out.ok = false, out.message = "interrupted";
  } catch (const std::exception& e) {
    out.ok = false, out.message = e.what();
  }
  return out;
}

CaseResult run_case(const std::vector<ImpactCase>& variants, const RunOptions& o) {
  if (variants.empty()) throw Error("run: no case to run");
  auto w0 = Clock::now();
  const ImpactCase& first = variants.front();
  CaseResult res;
  res.name = first.name, res.file = first.file, res.version = DEM_VERSION_STRING;
  res.engine = kEngineFingerprint;
  res.variants = variants;
  res.threads = o.threads > 0 ? o.threads : first.run.threads;
  fs::create_directories(o.out_dir);
  const std::string store = store_of(o);
  fs::create_directories(store);
  const Say say = [&](const std::string& line) {
    if (!o.quiet) std::fprintf(stderr, "%s\n", line.c_str());
  };
  if (const int n = remove_stale_temporaries(o.out_dir))
    say("removed " + std::to_string(n) + " unfinished file(s) of an interrupted run from " +
        o.out_dir);
  // Other processes run the series first (their results are stored); this run assembles them
  // (its own seconds counted from here: those of the series are theirs, added below).
  if (o.pool) {
    o.pool->run({case_request(variants, o)});
    w0 = Clock::now();
  }

  const CaseBed cb = open_case_bed(variants, o, res.threads, say);
  say(std::string(cb.bed.reused ? "bed: reused " : "bed: prepared ") + cb.bed.checkpoint + " (" +
      std::to_string(cb.bed.report.particles) + " grains, porosity " +
      short_num(cb.bed.report.porosity) + ", surface " + short_num(cb.bed.report.surface_m) +
      " m)");
  res.bed = cb.bed.report;
  res.bed_checkpoint = cb.bed.checkpoint;

  const std::vector<Job> jobs = plan_jobs(variants);
  Progress pg = progress_of(jobs);
  SeriesCounts total;  // wall_s: of the series other processes ran
  const SeriesOutput so{o.out_dir, store, true};
  for (std::size_t j = 0; j < jobs.size(); ++j) {
    SeriesCounts here;
    res.series.push_back(run_series(jobs[j], cb, so, o, res.threads, pg, here, res.dt, say));
    // What the process that ran the series did (here, only reused) is what this run did.
    const SeriesCounts* there = o.pool ? o.pool->counts(series_unit_key(o.out_dir, j)) : nullptr;
    total += there ? *there : here;
  }
  res.impacts_run = total.impacts_run, res.impacts_reused = total.impacts_reused;
  res.impacts_failed = total.impacts_failed;
  res.steps = total.steps, res.particle_steps = total.particle_steps;
  // With other processes: this one's seconds and theirs on the case's series, summed.
  res.wall_s = std::chrono::duration<double>(Clock::now() - w0).count() + total.wall_s;
  if (res.dt == 0.0) {  // everything reused: the time step the case asks for
    Simulation probe(cb.bed.state, 1);
    apply_impact_stage(probe, first);
    res.dt = probe.config().time_step;
  }
  write_file_atomically(o.out_dir + "/summary.json", summary_json(res));
  return res;
}

namespace {
// An impact's timing in summary.json: its steps and wall time, the engine's phases over them and
// its list maintenance (ImpactResult::phases).
toml::table impact_timing(const ImpactResult& i) {
  toml::table phases;
  PhaseTimes::each(i.phases, [&](const char* k, double v) { phases.insert(k, v); });
  return toml::table{{"steps", std::int64_t(i.steps)},
                     {"wall_s", i.wall_s},
                     {"ms_per_step", i.steps > 0 ? 1e3 * i.wall_s / double(i.steps) : 0.0},
                     {"rebuilds", std::int64_t(i.rebuilds)},
                     {"partial_rebuilds", std::int64_t(i.partial_rebuilds)},
                     {"prunes", std::int64_t(i.prunes)},
                     {"phases_s", std::move(phases)}};
}
}  // namespace

std::string summary_json(const CaseResult& r) {
  toml::table root;
  root.insert("case", r.name);
  root.insert("file", r.file);
  root.insert("version", r.version);
  root.insert("engine", r.engine);
  toml::table bed{{"particles", std::int64_t(r.bed.particles)},
                  {"depth_m", r.bed.surface_m},
                  {"coordination", r.bed.coordination},
                  {"checkpoint", r.bed_checkpoint}};
  if (std::isfinite(r.bed.porosity)) bed.insert("porosity", r.bed.porosity);  // else: too small
  root.insert("bed", std::move(bed));
  auto contact = [](const ContactModel& m) {
    toml::table t{{"stiffness", m.stiffness},
                  {"kappa", m.kappa},
                  {"friction", m.friction},
                  {"damping", m.damping}};
    if (m.stiffness == "deformability")
      t.insert("estar_Pa", m.estar);
    else
      t.insert("kn_sand_N_m", m.kn_sand), t.insert("kn_wall_N_m", m.kn_wall),
          t.insert("kn_rock_N_m", m.kn_rock);
    if (m.damping == "local") t.insert("local_damping", m.local_damping);
    if (m.damping == "viscous") t.insert("viscous_ratio", m.viscous_ratio);
    t.insert("rock_stiffness", m.rock_stiffness);
    if (m.rock_stiffness == "estar") t.insert("rock_estar_Pa", m.rock_estar);
    t.insert("normal_force", to_string(m.law.normal));
    t.insert("friction_cap", to_string(m.law.friction));
    t.insert("spring_frame", to_string(m.law.frame));
    t.insert("rolling_friction", m.rolling_friction);
    t.insert("rock_rolling_friction", m.sand_rock_rolling());
    return t;
  };
  root.insert("contact", contact(r.variants.front().contact));
  const RockSpec& rock = r.variants.front().rock;
  toml::table rock_table{{"radius_m", rock.radius},
                         {"mass_kg", rock.rock_mass()},
                         {"local_damping", rock.local_damping},
                         {"shape", rock.shape}};
  if (rock.shape == "block")
    rock_table.insert("block_m", toml::array{rock.block.x, rock.block.y, rock.block.z}),
        rock_table.insert("pebble_radius_m", rock.pebble_radius),
        rock_table.insert("pebbles", std::int64_t(rock.pebble_offsets().size()));
  root.insert("rock", std::move(rock_table));
  const RunSettings& run = r.variants.front().run;
  toml::table settle{{"max_time_s", run.settle_time}};
  if (run.settle_ratio > 0) settle.insert("unbalanced_ratio", run.settle_ratio);
  if (run.settle_ke > 0) settle.insert("ke_per_grain_J", run.settle_ke);
  if (run.settle_damping >= 0) settle.insert("local_damping", run.settle_damping);
  root.insert("settling", std::move(settle));
  root.insert("dt_s", r.dt);
  root.insert("threads", r.threads);
  toml::array series;
  for (const auto& s : r.series) {
    toml::array impacts;
    for (const auto& i : s.impacts) {
      toml::table t{{"index", i.index},
                    {"x_m", i.x_m},
                    {"y_m", i.y_m},
                    {"peak_force_kN", i.peak_force_kN},
                    {"peak_time_s", i.peak_time_s},
                    {"contact_duration_s", i.contact_duration_s},
                    {"max_penetration_m", i.max_penetration_m},
                    {"residual_penetration_m", i.residual_penetration_m},
                    {"peak_force_magnitude_kN", i.peak_force_magnitude_kN},
                    {"max_penetration_time_s", i.max_penetration_time_s},
                    {"duration_complete", i.duration_complete},
                    {"ended_by", i.ended_by},
                    {"end_time_s", i.end_time_s},
                    {"end_speed_m_s", i.end_speed_m_s},
                    {"csv", s.dir + "/impact_" + std::to_string(i.index) + ".csv"},
                    {"peak_wall_force_kN", i.peak_wall_force_kN},
                    {"touched_wall", std::isfinite(i.first_wall_contact_s)},
                    {"peak_normal_sum_kN", i.peak_normal_sum_kN},
                    {"peak_force_ma_kN", i.peak_force_ma_kN},
                    {"penetration_at_peak_m", i.penetration_at_peak_m},
                    {"rebound_speed_m_s", i.rebound_speed_m_s}};
      for (const auto& [key, v] : {std::pair{"deepest_sand_overlap", i.deepest_sand_overlap},
                                   {"deepest_wall_overlap", i.deepest_wall_overlap},
                                   {"deepest_rock_overlap", i.deepest_rock_overlap}})
        if (std::isfinite(v)) t.insert(key, v);
      if (std::isfinite(i.first_wall_contact_s))
        t.insert("first_wall_contact_s", i.first_wall_contact_s);
      if (std::isfinite(i.penetration_pulse_end_m))
        t.insert("penetration_pulse_end_m", i.penetration_pulse_end_m);
      if (std::isfinite(i.penetration_at_rest_m))
        t.insert("penetration_at_rest_m", i.penetration_at_rest_m);
      if (std::isfinite(i.penetration_50ms_m)) t.insert("penetration_50ms_m", i.penetration_50ms_m);
      if (std::isfinite(i.penetration_100ms_m))
        t.insert("penetration_100ms_m", i.penetration_100ms_m);
      t.insert("timing", impact_timing(i));
      impacts.push_back(std::move(t));
    }
    toml::table st{{"name", s.name},
                   {"height_m", s.height_m},
                   {"dir", s.dir},
                   {"impacts", std::move(impacts)}};
    if (!s.failed.empty()) st.insert("failed", s.failed);
    if (!s.variant.empty()) {
      st.insert("variant", s.variant);
      st.insert("contact", contact(s.c->contact));
    }
    series.push_back(std::move(st));
  }
  root.insert("series", std::move(series));
  root.insert("timing", toml::table{{"wall_s", r.wall_s},
                                    {"steps", std::int64_t(r.steps)},
                                    {"particle_steps_per_s",
                                     r.wall_s > 0 ? double(r.particle_steps) / r.wall_s : 0.0},
                                    {"impacts_run", std::int64_t(r.impacts_run)},
                                    {"impacts_reused", std::int64_t(r.impacts_reused)},
                                    {"impacts_failed", std::int64_t(r.impacts_failed)}});
  std::ostringstream m;
  m << toml::json_formatter{root} << "\n";
  return m.str();
}

std::string make_figures(const std::string& out_dir, const std::string& mode, bool quiet) {
  const std::string script = out_dir + "/plot_results.py";
  write_file_atomically(script, kPlotScript);
  const std::string python = fs::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
  const std::string cmd = python + " '" + script + "' '" + out_dir + "' " + mode +
                          (quiet ? " > /dev/null 2>&1" : " 2>&1");
  const int rc = std::system(cmd.c_str());
  if (rc != 0)
    return "figures: not made (python3 with matplotlib is needed: apt-get install "
           "python3-matplotlib; then run " +
           python + " " + script + " " + out_dir + " " + mode + ")";
  return "figures: written by " + script;
}

}  // namespace dem::cases
