#include "study.hpp"

#include <toml++/toml.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>
#include <vector>

#include "case_file.hpp"
#include "engine/errors.hpp"
#include "engine/files.hpp"
#include "labiouse.hpp"
#include "plate.hpp"
#include "series.hpp"
#include "toml_reader.hpp"

namespace dem::cases {

namespace fs = std::filesystem;

namespace {

constexpr double kG = kGravity;           // the spec's g, as the engine's
constexpr double kMattersPercent = 10.0;  // a first impact "matters" above this difference

std::string f1(double v, int digits = 1) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

const SeriesResult* find_series(const CaseResult& r, const std::string& name, double h,
                                const std::string& variant = "") {
  for (const auto& s : r.series)
    if (s.name == name && s.height_m == h && s.variant == variant) return &s;
  return nullptr;
}

}  // namespace

std::string run_study(const StudyOptions& o, std::size_t* impacts_failed) {
  const auto w0 = std::chrono::steady_clock::now();
  const std::string study_file = o.dir + "/study.toml";
  if (!fs::exists(study_file)) throw Error(o.dir + ": no study.toml in this directory");
  TomlDocument doc = parse_toml_file(study_file);
  TableReader root(doc, doc.root, "");
  const std::string name = root.text("name", fs::path(o.dir).filename().string());
  std::vector<std::string> files;
  {
    const toml::node* n = doc.root.get("cases");
    root.touch("cases");
    if (!n || !n->is_array() || n->as_array()->empty())
      root.fail("cases", "expected a list of case files");
    for (const auto& e : *n->as_array()) {
      if (!e.is_string()) root.fail("cases", "expected a list of case file names");
      files.push_back(o.dir + "/" + *e.value<std::string>());
    }
  }
  TableReader& lab = root.table("labiouse");
  const std::string lab_case = lab.text("case", "");
  const std::string lab_series = lab.text("series", "centre");
  const double me = lab.number("me", 5200.0, 0.0, 1e9, "kN/m^2", true);
  const bool plate_test = lab.boolean("plate_bearing", false);
  PlateTestSpec plate_spec;
  plate_spec.diameter = lab.number("plate_diameter", plate_spec.diameter, 0.0, 1e3, "m");
  TableReader& pos = root.table("positions");
  const std::string pos_case = pos.text("case", "");
  root.finish();

  // Every case is read and checked before anything runs.
  std::vector<std::vector<ImpactCase>> cases;
  cases.reserve(files.size());
  for (const auto& f : files) cases.push_back(load_impact_case(f, o.set));
  const std::string out = o.out_dir.empty() ? "results/" + name : o.out_dir;
  fs::create_directories(out);
  remove_stale_temporaries(out);  // report files of a study killed while writing them

  auto run_options = [&](const std::vector<ImpactCase>& variants) {
    RunOptions ro;
    ro.out_dir = out + "/" + variants.front().name;
    ro.store_dir = out + "/impacts";  // shared: the "after O" series reuse the centre impacts
    ro.cache_dir = o.cache_dir;
    ro.threads = o.threads;
    ro.quiet = o.quiet;
    ro.stop = o.stop;
    ro.pool = o.pool;
    return ro;
  };
  if (o.pool) {  // every case's series at once, spread over the processes
    std::vector<CaseRequest> requests;
    for (const auto& variants : cases)
      requests.push_back(case_request(variants, run_options(variants)));
    o.pool->run(requests);
  }
  std::vector<CaseResult> results;
  for (const auto& variants : cases) {
    const RunOptions ro = run_options(variants);
    if (!o.quiet)
      std::fprintf(stderr, "study %s: case %s\n", name.c_str(), variants.front().name.c_str());
    results.push_back(run_case(variants, ro));
    if (o.figures) {
      const std::string msg = make_figures(ro.out_dir, "run", true);
      if (!o.quiet) std::fprintf(stderr, "  %s\n", msg.c_str());
    }
  }
  auto result_of = [&](const std::string& n) -> const CaseResult* {
    for (const auto& r : results)
      if (r.name == n) return &r;
    return nullptr;
  };

  std::ostringstream md;
  toml::table js;
  toml::array case_dirs;
  for (const auto& r : results) case_dirs.push_back(r.name);
  js.insert("case_dirs", case_dirs);
  md << "# Study `" << name << "`\n\n";
  md << "Produced by `dem study " << o.dir << "` (dem " << DEM_VERSION_STRING
     << "). Every number below was computed by this run or read back from its stored impacts.\n\n";
  md << "## Cases\n\n| case | grains | porosity | depth (m) | coordination | dt (s) | impacts run "
        "| reused | wall (s) |\n|---|---|---|---|---|---|---|---|---|\n";
  double total_wall = 0;
  for (const auto& r : results) {
    md << "| " << r.name << " | " << r.bed.particles << " | " << f1(r.bed.porosity, 4) << " | "
       << f1(r.bed.surface_m, 3) << " | " << f1(r.bed.coordination, 2) << " | " << r.dt << " | "
       << r.impacts_run << " | " << r.impacts_reused << " | " << f1(r.wall_s) << " |\n";
    total_wall += r.wall_s;
  }
  md << "\nContact model, damping and rock of each case: its `summary.json` (`contact`, `rock`).\n";

  std::size_t failures = 0;
  for (const auto& r : results) failures += r.impacts_failed;
  if (impacts_failed) *impacts_failed = failures;
  if (failures > 0) {
    md << "\n## Impacts that went unstable\n\nThese series stopped at the impact named; the "
          "impacts before it are valid and in the tables.\n\n";
    for (const auto& r : results)
      for (const auto& s : r.series)
        if (!s.failed.empty()) md << "- " << r.name << " / " << s.dir << ": " << s.failed << "\n";
  }
  // Per case: the impacts, and how each ended.
  for (const auto& r : results) {
    md << "\n## " << r.name
       << ": every impact\n\nThe impact force is the sand's on the rock (a wall's force on "
          "the rock, if it touched one, is the last column); the paper's penetration is compared "
          "with the maximum.\n\n| series | H (m) | impact | peak F (kN) | t_peak (ms) | duration "
          "(ms) | pen. at peak (m) | max pen. (m) | residual (m) | ended by | rock speed then "
          "(m/s) | rebound (m/s) | wall force (kN) |\n|---|---|---|---|---|---|---|---|---|---|---|"
          "---|---|\n";
    for (const auto& s : r.series)
      for (const auto& i : s.impacts)
        md << "| " << s.name << (s.variant.empty() ? "" : " (" + s.variant + ")") << " | "
           << s.height_m << " | " << i.index << " | " << f1(i.peak_force_kN) << " | "
           << f1(i.peak_time_s * 1e3, 2) << " | " << f1(i.contact_duration_s * 1e3, 1)
           << (i.duration_complete ? "" : "+") << " | " << f1(i.penetration_at_peak_m, 3) << " | "
           << f1(i.max_penetration_m, 3) << " | " << f1(i.residual_penetration_m, 3) << " | "
           << i.ended_by << " | " << f1(i.end_speed_m_s, 3) << " | " << f1(i.rebound_speed_m_s, 2)
           << " | " << (std::isfinite(i.first_wall_contact_s) ? f1(i.peak_wall_force_kN) : "-")
           << " |\n";
    md << "\nFigures: ";
    for (const auto& s : r.series)
      md << "[force " << s.dir << "](" << r.name << "/figures/force_" << s.dir << ".png), ";
    md << "[peak force vs impact](" << r.name
       << "/figures/peak_force_vs_impact.png), [peak penetration vs impact](" << r.name
       << "/figures/peak_penetration_vs_impact.png). ParaView: `" << r.name
       << "/<series>/snapshots.pvd`.\n";
  }

  // Labiouse and alpha(t), with the M_E of the paper and (optionally) the one measured on the bed.
  if (const CaseResult* lr = result_of(lab_case)) {
    const RockSpec& rock = lr->variants.front().rock;
    PlateTestResult plate;
    double plate_grain_diameter = 0.0;  // the bed's mean grain diameter
    bool plate_done = false;
    std::string md_plate_error;
    if (plate_test) {
      const ImpactCase& c = lr->variants.front();
      const PreparedBed bed =
          load_or_prepare_bed(c.bed, o.threads > 0 ? o.threads : c.run.threads,
                              o.cache_dir.empty() ? default_cache_dir() : o.cache_dir, nullptr);
      const Box& dom = bed.state.config.domain;
      for (const double r : bed.state.store.radius) plate_grain_diameter += 2.0 * r;
      plate_grain_diameter /= double(std::max<std::size_t>(1, bed.state.store.size()));
      auto say = [&](const std::string& l) {
        if (!o.quiet) std::fprintf(stderr, "  %s\n", l.c_str());
      };
      try {
        plate = plate_bearing_test(bed.state, c.contact, 0.5 * (dom.lower.x + dom.upper.x),
                                   0.5 * (dom.lower.y + dom.upper.y), plate_spec,
                                   o.threads > 0 ? o.threads : c.run.threads, say);
        plate_done = true;
      } catch (const Error& e) {  // the study's results stand without it
        md_plate_error = e.what();
      }
    }
    const double W = rock.rock_mass() * kG / 1e3;
    md << "\n## Labiouse formula and the multi-impact coefficient\n\n";
    md << "P_max = 1.765 M_E^0.4 R^0.2 (W H)^0.6 with M_E = " << me
       << " kN/m^2, R = " << rock.radius << " m, W = " << f1(W, 2) << " kN.\n\n";
    std::vector<double> ts, ratios;
    toml::table sim_by_t, ratios_by_h;
    toml::array formula;
    std::vector<double> heights = lr->variants.front().run.heights;
    std::size_t nt = 0;
    for (double h : heights) {
      const SeriesResult* s = find_series(*lr, lab_series, h);
      if (!s || s->impacts.empty()) continue;
      nt = std::max(nt, s->impacts.size());
      toml::array rr;
      for (const auto& i : s->impacts) {
        const double ratio = i.peak_force_kN / s->impacts.front().peak_force_kN;
        ts.push_back(i.index), ratios.push_back(ratio);
        rr.push_back(toml::array{double(i.index), ratio});
        const std::string key = std::to_string(i.index);
        if (!sim_by_t.contains(key)) sim_by_t.insert(key, toml::array{});
        sim_by_t[key].as_array()->push_back(toml::array{h, i.peak_force_kN});
      }
      ratios_by_h.insert(f1(h, 0), rr);
      formula.push_back(toml::array{h, labiouse_peak_force_kN(me, rock.radius, W, h)});
    }
    toml::table lab_js{{"me", me}, {"simulated", sim_by_t}, {"formula", formula}};
    if (plate_done) {
      toml::array fm;
      for (double h : heights)
        fm.push_back(toml::array{h, labiouse_peak_force_kN(plate.me_kN_m2, rock.radius, W, h)});
      lab_js.insert("formula_measured", fm);
      lab_js.insert("me_measured", plate.me_kN_m2);
    }
    js.insert("labiouse", lab_js);
    AlphaFit fit;
    bool fitted = false;
    try {
      fit = fit_alpha(ts, ratios);
      fitted = true;
    } catch (const Error& e) {
      md << "The alpha(t) fit was not possible: " << e.what() << "\n\n";
    }
    if (fitted) {
      js.insert("alpha_fit", toml::table{{"a", fit.a},
                                         {"b", fit.b},
                                         {"c", fit.c},
                                         {"t_max", double(nt)},
                                         {"ratios", ratios_by_h}});
      md << "Least-squares fit (Levenberg-Marquardt) of alpha(t) = a - b c^t to the " << ts.size()
         << " ratios P_t / P_1 of all heights: **a = " << f1(fit.a, 4) << ", b = " << f1(fit.b, 4)
         << ", c = " << f1(fit.c, 4) << "**; alpha(1) = " << f1(fit.alpha(1), 4)
         << "; residuals: rms " << f1(fit.rms, 4) << ", largest " << f1(fit.largest, 4) << ".\n\n";
      if (fit.c > 0.99 || std::abs(fit.b) > 10.0)
        md << "The fit is degenerate: with c -> 1 the best member of the family is a straight "
              "line, alpha(t) = "
           << f1(fit.alpha(1), 4) << " + (t - 1) x " << f1(fit.alpha(2) - fit.alpha(1), 4)
           << " (a and b alone mean nothing here). The simulated ratios do not follow a "
              "coefficient that settles with the impact number.\n\n";
    }
    md << "| H (m) | impact t | simulated P_t (kN) | P_t / P_1 | alpha(t) fit | Labiouse alpha(t) "
          "P_max (kN) | error vs simulation |\n|---|---|---|---|---|---|---|\n";
    double worst = 0;
    for (double h : heights) {
      const SeriesResult* s = find_series(*lr, lab_series, h);
      if (!s || s->impacts.empty()) continue;
      const double pmax = labiouse_peak_force_kN(me, rock.radius, W, h);
      for (const auto& i : s->impacts) {
        const double al = fitted ? fit.alpha(i.index) : (i.index == 1 ? 1.0 : NAN);
        const double pf = al * pmax;
        const double err = 100.0 * (pf - i.peak_force_kN) / i.peak_force_kN;
        if (std::isfinite(err)) worst = std::max(worst, std::abs(err));
        md << "| " << h << " | " << i.index << " | " << f1(i.peak_force_kN) << " | "
           << f1(i.peak_force_kN / s->impacts.front().peak_force_kN, 3) << " | " << f1(al, 3)
           << " | " << f1(pf) << " | " << f1(err, 1) << " % |\n";
      }
    }
    md << "\nLargest error of the formula (with the fitted alpha) against the simulation: **"
       << f1(worst, 1)
       << " %**. Figures: [Labiouse](figures/labiouse.png), [alpha fit](figures/alpha_fit.png).\n";
    if (!md_plate_error.empty())
      md << "\nThe plate bearing test failed: " << md_plate_error << "\n";
    if (plate_done) {
      const PlateTestSpec& ps = plate_spec;
      const double spans = ps.diameter / plate_grain_diameter;
      md << "\n### M_E of the impacted bed: a virtual plate bearing test\n\nA rigid plate of "
         << ps.diameter << " m pushed into the centre of the prepared bed under load control "
         << "(servo), each load step held until the settlement stopped; M_E = D dp/ds between "
         << ps.me_from << " and " << ps.me_to << " kN/m^2 (SN 670 317). Local damping "
         << ps.damping << " during the test (quasi-static). The plate spans " << f1(spans, 1)
         << " mean grain diameters of this bed"
         << (spans < 10.0
                 ? ": the standard assumes grains much smaller than the plate, and an M_E measured "
                   "on so few grains is theirs more than the bed's (a larger plate: "
                   "`plate_diameter` in the study's [labiouse])"
                 : "")
         << ". Settlements count from the plate's first contact with the surface.\n\n"
         << "| load (kN/m^2) | settlement (mm) |\n|---|---|\n";
      for (std::size_t k = 0; k < plate.curve.size(); ++k)
        md << "| " << plate.curve[k][0] << " | " << f1(1e3 * plate.curve[k][1], 2)
           << (plate.held[k]
                   ? ""
                   : " (not held: the load did not stay within the tolerance in the step's time)")
           << " |\n";
      md << "\n**M_E measured = " << f1(plate.me_kN_m2, 0) << " kN/m^2** over " << plate.me_from
         << "-" << plate.me_to << " kN/m^2 (paper: " << me << ")"
         << (plate.converged ? ""
                             : "; the loads not held mark a bearing failure of the surface under "
                               "the plate, and M_E is then taken over the highest two held steps")
         << "; " << f1(plate.simulated_s, 2) << " s simulated, " << f1(plate.wall_s, 0)
         << " s wall.\n\n"
         << "| H (m) | simulated P_1 (kN) | Labiouse, paper M_E (kN) | Labiouse, measured M_E (kN) "
            "|\n|---|---|---|---|\n";
      for (double h : heights) {
        const SeriesResult* s = find_series(*lr, lab_series, h);
        if (!s || s->impacts.empty()) continue;
        md << "| " << h << " | " << f1(s->impacts.front().peak_force_kN) << " | "
           << f1(labiouse_peak_force_kN(me, rock.radius, W, h)) << " | "
           << f1(labiouse_peak_force_kN(plate.me_kN_m2, rock.radius, W, h)) << " |\n";
      }
    }
  }

  // Impact positions: "X single" against the second impact of "X after O".
  if (const CaseResult* pr = result_of(pos_case)) {
    md << "\n## Impact position\n\nSingle impact at the point against an impact at the point after "
          "one at O (second impact of the pair). Difference = (after - single) / single.\n\n";
    md << "| point | offset (m) | H (m) | peak F single (kN) | after O (kN) | diff | max pen. "
          "single (m) | after O (m) | diff |\n|---|---|---|---|---|---|---|---|---|\n";
    toml::table by_h;
    std::map<double, double> worst_by_offset;  // largest |diff| over heights and both measures
    for (double h : pr->variants.front().run.heights) {
      toml::array rows;
      for (const auto& s : pr->series) {
        const std::string suffix = " single";
        if (s.height_m != h || s.name.size() <= suffix.size() ||
            s.name.compare(s.name.size() - suffix.size(), suffix.size(), suffix) != 0)
          continue;
        const std::string label = s.name.substr(0, s.name.size() - suffix.size());
        const SeriesResult* after = find_series(*pr, label + " after O", h, s.variant);
        if (!after || after->impacts.size() < 2 || s.impacts.empty()) continue;
        const ImpactResult &a = s.impacts.front(), &b = after->impacts[1];
        const auto& pts = after->c->series;
        double offset = 0;
        for (const auto& sp : pts)
          if (sp.name == after->name) offset = std::hypot(sp.points[1][0], sp.points[1][1]);
        const double df = 100.0 * (b.peak_force_kN - a.peak_force_kN) / a.peak_force_kN;
        const double dp = 100.0 * (b.max_penetration_m - a.max_penetration_m) / a.max_penetration_m;
        worst_by_offset[offset] = std::max({worst_by_offset[offset], std::abs(df), std::abs(dp)});
        md << "| " << label << " | " << offset << " | " << h << " | " << f1(a.peak_force_kN)
           << " | " << f1(b.peak_force_kN) << " | " << f1(df, 1) << " % | "
           << f1(a.max_penetration_m, 3) << " | " << f1(b.max_penetration_m, 3) << " | "
           << f1(dp, 1) << " % |\n";
        rows.push_back(toml::table{{"offset_m", offset},
                                   {"force_single", a.peak_force_kN},
                                   {"force_after", b.peak_force_kN},
                                   {"penetration_single", a.max_penetration_m},
                                   {"penetration_after", b.max_penetration_m}});
      }
      by_h.insert(f1(h, 0), rows);
    }
    js.insert("positions", toml::table{{"by_height", by_h}});
    double beyond = NAN;  // the smallest offset from which on every difference stays small
    for (auto it = worst_by_offset.rbegin(); it != worst_by_offset.rend(); ++it) {
      if (it->second < kMattersPercent)
        beyond = it->first;
      else
        break;
    }
    md << "\nOffset beyond which the first (centre) impact no longer matters (every difference in "
          "peak force and penetration below "
       << kMattersPercent << " % at every height, for that offset and all larger ones): **"
       << (std::isfinite(beyond) ? f1(beyond, 2) + " m" : std::string("none of the offsets run"))
       << "**. Figures: [force](figures/positions_force.png), "
          "[penetration](figures/positions_penetration.png).\n";
  }

  // Sensitivity to swept parameters.
  for (const auto& r : results) {
    if (r.variants.size() < 2) continue;
    md << "\n## Sensitivity (" << r.name
       << ")\n\nFirst impact of each series, for each combination of the swept values.\n\n| "
          "variant | series | H (m) | peak F (kN) | max pen. (m) |\n|---|---|---|---|---|\n";
    for (const auto& s : r.series)
      if (!s.impacts.empty())
        md << "| " << s.variant << " | " << s.name << " | " << s.height_m << " | "
           << f1(s.impacts.front().peak_force_kN) << " | "
           << f1(s.impacts.front().max_penetration_m, 3) << " |\n";
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  md << "\n## Timing\n\nStudy wall time " << f1(wall) << " s (cases: " << f1(total_wall)
     << " s), threads " << (results.empty() ? 0 : results.front().threads) << ".\n";
  std::ostringstream j;
  j << toml::json_formatter{js} << "\n";
  write_file_atomically(out + "/study.json", j.str());
  if (o.figures) {
    const std::string msg = make_figures(out, "study", true);
    md << "\n" << msg << "\n";
  }
  write_file_atomically(out + "/report.md", md.str());
  return out + "/report.md";
}

}  // namespace dem::cases
