#include "calibrate.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <nlopt.hpp>
#include <random>
#include <sstream>

#include "case_file.hpp"
#include "engine/checkpoint.hpp"
#include "engine/errors.hpp"
#include "engine/files.hpp"
#include "engine_fingerprint.hpp"
#include "impact.hpp"
#include "series.hpp"
#include "text_format.hpp"
#include "toml_reader.hpp"

namespace dem::cases {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

std::string fmt(double v) {  // the shortest text that reads back as the same double
  char b[64];
  const auto r = std::to_chars(b, b + sizeof b, v);
  std::string s(b, r.ptr);
  // a TOML float needs a fraction or an exponent where the text is an integer
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

std::string fixed(double v, int digits) {
  if (!std::isfinite(v)) return "-";
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

std::string relative_to(const std::string& file, const std::string& path) {
  if (path.empty() || path[0] == '/') return path;
  return (fs::path(file).parent_path() / path).lexically_normal().string();
}

// A continuous parameter's value at normalised u (linear or logarithmic between the bounds),
// rounded to 6 significant digits: the value a case file would hold, and the evaluation's key.
double value_at(const CalibrationParameter& p, double u) {
  u = std::clamp(u, 0.0, 1.0);
  const double v = p.log_scale ? std::exp(std::log(p.lo) + u * (std::log(p.hi) - std::log(p.lo)))
                               : p.lo + u * (p.hi - p.lo);
  char b[40];
  std::snprintf(b, sizeof b, "%.6g", v);
  return std::strtod(b, nullptr);
}
double normalised(const CalibrationParameter& p, double v) {
  if (p.hi == p.lo) return 0.5;
  return p.log_scale ? (std::log(v) - std::log(p.lo)) / (std::log(p.hi) - std::log(p.lo))
                     : (v - p.lo) / (p.hi - p.lo);
}

}  // namespace

std::string CalibrationTarget::label() const {
  char h[32];
  std::snprintf(h, sizeof h, "%g", height);
  std::string l = series + " H" + h + " #" + std::to_string(impact);
  if (relative_to > 0) l += "/#" + std::to_string(relative_to);
  return l + " " + observable;
}

double calibration_objective(const std::vector<CalibrationTarget>& targets,
                             const std::vector<double>& simulated, double failure_error) {
  double sum = 0.0, weights = 0.0;
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const CalibrationTarget& t = targets[k];
    const double s = k < simulated.size() ? simulated[k] : NAN;
    const double e = !std::isfinite(s) ? failure_error
                     : t.value != 0.0  ? (s - t.value) / std::abs(t.value)
                                       : s - t.value;
    sum += t.weight * e * e, weights += t.weight;
  }
  return weights > 0.0 ? std::sqrt(sum / weights) : 0.0;
}

// ---------------------------------------------------------------------------------------------
// The calibration file

namespace {
// The list of "key=value" overrides at `key` of `table` (read through `reader`, which names the
// place of an error); empty where absent.
std::vector<std::string> override_list(const toml::table* table, TableReader& reader,
                                       const std::string& key) {
  std::vector<std::string> out;
  const toml::node* n = table ? table->get(key) : nullptr;
  if (!n) return out;
  const toml::array* a = n->as_array();
  if (!a) reader.fail(key, "expected a list of \"key=value\" overrides of the case");
  for (const toml::node& e : *a) {
    if (!e.is_string()) reader.fail(key, "expected a list of \"key=value\" strings");
    out.push_back(*e.value<std::string>());
  }
  reader.touch(key);
  return out;
}
}  // namespace

CalibrationSpec load_calibration(const std::string& path,
                                 const std::vector<std::string>& overrides) {
  TomlDocument doc = parse_toml_file(path);
  for (const auto& o : overrides) apply_override(doc, o);
  TableReader root(doc, doc.root, "");
  CalibrationSpec c;
  c.file = path;
  c.name = root.text("name", fs::path(path).stem().string());
  c.description = root.text("description", "");
  const std::string base = root.text("case", "");
  if (base.empty()) root.fail("case", "missing: the base case file to calibrate");
  c.case_file = relative_to(path, base);
  if (!fs::exists(c.case_file)) root.fail("case", "no such case file: " + c.case_file);
  c.set = override_list(&doc.root, root, "set");
  TableReader& search = root.table("search");
  c.algorithm =
      search.choice("algorithm", c.algorithm, {"bobyqa", "sbplx", "neldermead", "cobyla"});
  c.budget = int(search.integer("budget", c.budget, 1, 100000));
  c.start_points = int(search.integer("start_points", c.start_points, 0, 100000));
  if (c.start_points > c.budget)
    search.fail("start_points", "more start points than the budget of evaluations");
  c.seed = std::uint32_t(search.integer("seed", c.seed, 0, 0xffffffffll));
  c.initial_step = search.number("initial_step", c.initial_step, 0.0, 1.0, "(of the range)", true);
  c.sensitivity_step =
      search.number("sensitivity_step", c.sensitivity_step, 0.0, 0.5, "(of the range)");
  c.failure_error = search.number("failure_error", c.failure_error, 0.0, 1e6, "", true);
  c.replicas = override_list(doc.root["search"].as_table(), search, "replicas");
  if (search.has("replicas") && c.replicas.empty())
    search.fail("replicas", "expected a non-empty list of \"key=value\" overrides, one run each");

  for (TableReader* p : root.array_of_tables("parameter")) {
    CalibrationParameter q;
    q.key = p->text("key", "");
    if (q.key.empty()) p->fail("key", "every parameter needs the case key it sets");
    for (const auto& other : c.parameters)
      if (other.key == q.key) p->fail("key", "the parameter '" + q.key + "' is given twice");
    if (p->has("values")) {
      p->touch("values");  // read below, as TOML values of any type
      if (p->has("bounds") || p->has("scale") || p->has("start"))
        p->fail("values", "a parameter has either values (discrete) or bounds, not both");
    } else {
      const auto b = p->numbers("bounds", {}, -1e300, 1e300, "", 2);
      if (b.size() != 2 || !(b[0] < b[1]))
        p->fail("bounds", "expected [low, high] with low < high");
      q.lo = b[0], q.hi = b[1];
      q.log_scale = p->choice("scale", "linear", {"linear", "log"}) == "log";
      if (q.log_scale && !(q.lo > 0.0)) p->fail("bounds", "a log scale needs positive bounds");
      if (p->has("start")) {
        q.start = p->number("start", 0.0, q.lo, q.hi, "");
        q.has_start = true;
      }
    }
    c.parameters.push_back(q);
  }
  // The discrete values, read as TOML values of any type (the reader has no generic accessor).
  if (const toml::array* ps =
          doc.root.get("parameter") ? doc.root.get("parameter")->as_array() : nullptr) {
    for (std::size_t k = 0; k < ps->size() && k < c.parameters.size(); ++k) {
      const toml::table* t = (*ps)[k].as_table();
      const toml::node* v = t ? t->get("values") : nullptr;
      if (!v) continue;
      const toml::array* a = v->as_array();
      const std::string where = path + ": parameter '" + c.parameters[k].key + "': values";
      if (!a || a->empty()) throw Error(where + ": expected a non-empty list of readings");
      for (const toml::node& e : *a) {
        if (e.is_string())  // (quoted by appending: GCC 12 warned of the + chain, -Wrestrict)
          c.parameters[k].values.push_back(std::string(1, '"').append(*e.value<std::string>()) +
                                           '"');
        else if (e.is_floating_point())
          c.parameters[k].values.push_back(fmt(*e.value<double>()));
        else if (e.is_integer())
          c.parameters[k].values.push_back(std::to_string(*e.value<std::int64_t>()));
        else if (e.is_boolean())
          c.parameters[k].values.push_back(*e.value<bool>() ? "true" : "false");
        else
          throw Error(where + ": values must be numbers, strings or booleans");
      }
    }
  }
  if (c.parameters.empty()) root.fail("parameter", "missing: at least one [[parameter]] to fit");

  // The base case with every fixed override: checked now, and its series and heights known.
  const std::vector<ImpactCase> base_cases = load_impact_case(c.case_file, c.set);
  if (base_cases.size() != 1)
    root.fail("case", "the base case may not have a [sweep] (the calibration chooses the values)");
  const ImpactCase& ic = base_cases.front();
  const auto& names = impact_observables();
  for (TableReader* t : root.array_of_tables("target")) {
    CalibrationTarget q;
    q.series = t->text("series", ic.series.front().name);
    const SeriesSpec* series = nullptr;
    for (const auto& s : ic.series)
      if (s.name == q.series) series = &s;
    if (!series) t->fail("series", "the case has no series \"" + q.series + "\"");
    q.height = t->required_number("height", 0.0, 1e4, "m", true);
    if (std::find(ic.run.heights.begin(), ic.run.heights.end(), q.height) == ic.run.heights.end())
      t->fail("height", "the case does not run H = " + fmt(q.height) +
                            " m (its heights; add it with set = [\"heights=[...]\"])");
    const auto n = std::int64_t(series->points.size());
    q.impact = int(t->integer("impact", 1, 1, n));
    q.relative_to = int(t->integer("relative_to", 0, 0, n));
    q.observable = t->text("observable", "peak_force_kN");
    if (std::find(names.begin(), names.end(), q.observable) == names.end()) {
      std::string all;
      for (const auto& m : names) all += (all.empty() ? "" : ", ") + m;
      t->fail("observable", "unknown observable '" + q.observable + "' (known: " + all + ")");
    }
    q.value = t->required_number("value", -1e300, 1e300, "");
    q.weight = t->number("weight", 1.0, 0.0, 1e6, "");
    c.targets.push_back(q);
  }
  if (c.targets.empty()) root.fail("target", "missing: at least one [[target]]");
  root.finish();

  // The base case with the fixed overrides and one more is a valid case (else: `where` refuses).
  const auto check_with = [&](const std::string& extra, const std::string& where) {
    std::vector<std::string> set = c.set;
    set.push_back(extra);
    try {
      load_impact_case(c.case_file, set);
    } catch (const Error& e) {
      throw Error(path + ": " + where + ": the case refuses it: " + e.what());
    }
  };
  for (const auto& r : c.replicas) {  // each replica is a valid case, of no searched key
    const std::string key = r.substr(0, r.find('='));
    for (const auto& p : c.parameters)
      if (p.key == key)
        throw Error(path + ": search.replicas: \"" + r + "\" sets the searched parameter '" + key +
                    "'");
    check_with(r, "search.replicas: \"" + r + "\"");
  }
  // Every reading the search may try is a valid case: the bounds and the discrete values.
  for (const auto& p : c.parameters) {
    std::vector<std::string> probes;
    if (p.continuous())
      probes = {p.key + "=" + fmt(p.lo), p.key + "=" + fmt(p.hi)};
    else
      for (const auto& v : p.values) probes.push_back(p.key + "=" + v);
    for (const auto& a : probes)
      check_with(a, "parameter '" + p.key + "' at " + a.substr(p.key.size() + 1));
  }
  return c;
}

// ---------------------------------------------------------------------------------------------
// Evaluations

namespace {

struct StoredImpact {
  std::string series;
  double height;
  ImpactResult r;
  int replica = 0;  // which of the spec's replicas ran it (0 without replicas)
};

class Evaluator {
 public:
  Evaluator(const CalibrationSpec& spec, const CalibrationOptions& o, std::string out)
      : spec_(spec), o_(o), out_(std::move(out)), start_(Clock::now()) {}

  // Runs (or reuses) the case at these settings and scores it.
  Evaluation evaluate(const std::string& phase, const std::vector<std::string>& assignment,
                      const std::vector<double>& u) {
    if (o_.stop && o_.stop->load()) throw Interrupted();
    Evaluation e;
    e.index = int(done_.size()) + 1;
    e.phase = phase, e.assignment = assignment, e.u = u;
    const fs::path dir = dir_of(assignment);
    const fs::path record = dir / "evaluation.toml";
    const auto w0 = Clock::now();
    std::vector<StoredImpact> impacts;
    if (fs::exists(record)) {
      read_record(record.string(), e, impacts);
      e.reused = true;
    } else {
      if (!spec_.replicas.empty()) prefetch({assignment});  // the replicas side by side (MPI)
      run(dir, e, impacts);
      e.wall_s = std::chrono::duration<double>(Clock::now() - w0).count();
      write_record(record.string(), e, impacts);
    }
    for (const auto& t : spec_.targets) e.simulated.push_back(simulated(t, impacts));
    e.objective = calibration_objective(spec_.targets, e.simulated, spec_.failure_error);
    done_.push_back(e);
    report_progress(e);
    return e;
  }
  // Runs the series of these evaluations on the pool's processes first, all at once (those
  // stored already are left out); evaluate() then finds their impacts stored.
  void prefetch(const std::vector<std::vector<std::string>>& assignments) {
    if (!o_.pool) return;
    std::vector<CaseRequest> requests;
    for (const auto& a : assignments) {
      const fs::path dir = dir_of(a);
      if (fs::exists(dir / "evaluation.toml")) continue;
      for (int k = 0; k < replica_count(); ++k) {
        const std::string out = run_dir(dir, k).string();
        bool again = false;  // the same point twice in a batch: run once
        for (const auto& q : requests) again = again || q.out_dir == out;
        if (again) continue;
        CaseRequest q;
        q.case_file = spec_.case_file;
        q.overrides = overrides_of(a, k);
        q.out_dir = out;
        q.store_dir = store();
        q.cache_dir = o_.cache_dir.empty() ? default_cache_dir() : o_.cache_dir;
        q.threads = o_.threads;
        requests.push_back(std::move(q));
      }
    }
    if (!requests.empty()) o_.pool->run(requests);
  }
  const std::vector<Evaluation>& done() const { return done_; }
  std::size_t best() const {
    std::size_t b = 0;
    for (std::size_t k = 1; k < done_.size(); ++k)
      if (done_[k].objective < done_[b].objective) b = k;
    return b;
  }
  void set_planned(int n) { planned_ = n; }

 private:
  fs::path dir_of(const std::vector<std::string>& assignment) const {
    std::string key = spec_.case_file + "|" + kEngineFingerprint;
    for (const auto& s : spec_.set) key += "|" + s;
    for (const auto& a : assignment) key += "|" + a;
    if (!spec_.replicas.empty()) key += "|replicas";  // (keys without replicas stay as they were)
    for (const auto& r : spec_.replicas) key += "|" + r;
    return fs::path(out_) / "evaluations" / hex(fnv1a64(key));
  }
  int replica_count() const { return std::max(1, int(spec_.replicas.size())); }
  // Where replica k of an evaluation runs: its directory, or a sub-directory per replica.
  fs::path run_dir(const fs::path& dir, int k) const {
    return spec_.replicas.empty() ? dir : dir / ("replica_" + std::to_string(k + 1));
  }
  std::vector<std::string> overrides_of(const std::vector<std::string>& assignment,
                                        int replica = 0) const {
    std::vector<std::string> set = spec_.set;
    set.insert(set.end(), assignment.begin(), assignment.end());
    if (!spec_.replicas.empty()) set.push_back(spec_.replicas[std::size_t(replica)]);
    return set;
  }
  std::string store() const {  // shared by the evaluations: equal impacts run once
    return (fs::path(out_) / "impacts").string();
  }

  void run(const fs::path& dir, Evaluation& e, std::vector<StoredImpact>& impacts) {
    for (int k = 0; k < replica_count(); ++k) run_replica(dir, k, e, impacts);
  }
  void run_replica(const fs::path& dir, int k, Evaluation& e, std::vector<StoredImpact>& impacts) {
    try {
      const std::vector<ImpactCase> variants =
          load_impact_case(spec_.case_file, overrides_of(e.assignment, k));
      RunOptions ro;
      ro.out_dir = run_dir(dir, k).string();
      ro.store_dir = store();
      ro.cache_dir = o_.cache_dir;
      ro.threads = o_.threads;
      ro.quiet = true, ro.plots = false;
      ro.stop = o_.stop;
      ro.pool = o_.pool;
      const CaseResult r = run_case(variants, ro);
      for (const auto& s : r.series) {
        for (const auto& i : s.impacts) impacts.push_back({s.name, s.height_m, i, k});
        if (!s.failed.empty()) {
          e.failed = true;
          e.message += (e.message.empty() ? "" : "; ") + s.dir + ": " + s.failed;
        }
      }
    } catch (const Interrupted&) {
      throw;
    } catch (const Error& err) {  // refused or unstable before any impact: scored as a failure
      e.failed = true;
      e.message += (e.message.empty() ? "" : "; ") + replica_label(k) + err.what();
    }
  }
  std::string replica_label(int k) const {
    return spec_.replicas.empty() ? "" : spec_.replicas[std::size_t(k)] + ": ";
  }

  // A target's simulated value: its value in each replica's run, averaged (NaN if a replica's
  // run did not get there).
  double simulated(const CalibrationTarget& t, const std::vector<StoredImpact>& impacts) const {
    double sum = 0.0;
    for (int k = 0; k < replica_count(); ++k) sum += simulated_in(t, impacts, k);
    return sum / replica_count();
  }

  static double simulated_in(const CalibrationTarget& t, const std::vector<StoredImpact>& impacts,
                             int replica) {
    auto find = [&](int index) -> const ImpactResult* {
      for (const auto& s : impacts)
        if (s.replica == replica && s.series == t.series && s.height == t.height &&
            s.r.index == index)
          return &s.r;
      return nullptr;
    };
    const ImpactResult* a = find(t.impact);
    if (!a) return NAN;
    const double v = impact_observable(*a, t.observable);
    if (t.relative_to == 0) return v;
    const ImpactResult* b = find(t.relative_to);
    if (!b) return NAN;
    const double w = impact_observable(*b, t.observable);
    return w != 0.0 ? v / w : NAN;
  }

  void write_record(const std::string& path, const Evaluation& e,
                    const std::vector<StoredImpact>& impacts) const {
    std::ostringstream m;
    m.precision(17);
    m << "kind = \"calibration evaluation\"\nassignment = [";
    for (std::size_t k = 0; k < e.assignment.size(); ++k)
      m << (k ? ", " : "") << toml::value<std::string>(e.assignment[k]);
    m << "]\nfailed = " << (e.failed ? "true" : "false")
      << "\nmessage = " << toml::value<std::string>(e.message) << "\nwall_s = " << e.wall_s << "\n";
    for (const auto& s : impacts) {
      m << "\n[[impact]]\nseries = " << toml::value<std::string>(s.series) << "\n"
        << "replica = " << s.replica << "\n"
        << impact_result_toml(s.r);  // with its height_m
    }
    write_file_atomically(path, m.str());
  }

  static void read_record(const std::string& path, Evaluation& e,
                          std::vector<StoredImpact>& impacts) {
    toml::table t;
    try {
      t = toml::parse_file(path);
    } catch (const toml::parse_error& err) {
      throw Error(path + ": a stored evaluation that cannot be read (" +
                  std::string(err.description()) + "); delete it to run it again");
    }
    e.failed = t["failed"].value_or(false);
    e.message = t["message"].value_or(std::string());
    e.wall_s = t["wall_s"].value_or(0.0);
    if (const toml::array* a = t["impact"].as_array())
      for (const toml::node& n : *a) {
        const toml::table& it = *n.as_table();
        toml::table rest = it;
        const std::string series = rest["series"].value_or(std::string());
        const int replica = int(rest["replica"].value_or(std::int64_t(0)));
        rest.erase("series"), rest.erase("replica");
        std::ostringstream m;
        m << rest;
        const ImpactResult r = impact_result_from_toml(m.str(), path);
        impacts.push_back({series, r.height_m, r, replica});
      }
  }

  void report_progress(const Evaluation& e) const {
    if (o_.quiet) return;
    const double wall = std::chrono::duration<double>(Clock::now() - start_).count();
    double ran = 0.0;
    int ran_n = 0;
    for (const auto& d : done_)
      if (!d.reused) ran += d.wall_s, ++ran_n;
    const int left = std::max(0, planned_ - int(done_.size()));
    const double eta = ran_n > 0 ? left * ran / ran_n : NAN;
    std::string a;
    for (const auto& s : e.assignment) a += (a.empty() ? "" : " ") + s;
    std::fprintf(
        stderr, "  [%d/%d] %s %s: objective %.4f%s%s (best %.4f) | %.0f s%s | %s wall, ETA %s\n",
        e.index, planned_, e.phase.c_str(), a.c_str(), e.objective, e.failed ? " FAILED: " : "",
        e.failed ? e.message.substr(0, 160).c_str() : "", done_[best()].objective, e.wall_s,
        e.reused ? " (stored)" : "", eta_text(wall).c_str(), eta_text(eta).c_str());
  }

  const CalibrationSpec& spec_;
  const CalibrationOptions& o_;
  std::string out_;
  Clock::time_point start_;
  std::vector<Evaluation> done_;
  int planned_ = 0;
};

// Latin hypercube in [0, 1]^n: `count` points, one per stratum of every dimension (seeded).
std::vector<std::vector<double>> latin_hypercube(std::size_t count, std::size_t n,
                                                 std::uint32_t seed) {
  std::mt19937 rng(seed);
  auto unit = [&] { return double(rng()) / 4294967296.0; };
  std::vector<std::vector<double>> pts(count, std::vector<double>(n));
  for (std::size_t d = 0; d < n; ++d) {
    std::vector<std::size_t> perm(count);
    for (std::size_t k = 0; k < count; ++k) perm[k] = k;
    for (std::size_t k = count; k > 1; --k) std::swap(perm[k - 1], perm[rng() % k]);
    for (std::size_t k = 0; k < count; ++k) pts[k][d] = (double(perm[k]) + unit()) / double(count);
  }
  return pts;
}

nlopt::algorithm algorithm_of(const std::string& name) {
  if (name == "sbplx") return nlopt::LN_SBPLX;
  if (name == "neldermead") return nlopt::LN_NELDERMEAD;
  if (name == "cobyla") return nlopt::LN_COBYLA;
  return nlopt::LN_BOBYQA;
}

std::string figure_script();

}  // namespace

// ---------------------------------------------------------------------------------------------
// The search

CalibrationResult run_calibration(const CalibrationSpec& spec, const CalibrationOptions& o) {
  const auto w0 = Clock::now();
  CalibrationResult res;
  res.out_dir = o.out_dir.empty() ? "results/" + spec.name : o.out_dir;
  fs::create_directories(res.out_dir);
  Evaluator ev(spec, o, res.out_dir);
  auto say = [&](const std::string& l) {
    if (!o.quiet) std::fprintf(stderr, "%s\n", l.c_str());
  };

  std::vector<std::size_t> cont, disc;
  for (std::size_t k = 0; k < spec.parameters.size(); ++k)
    (spec.parameters[k].continuous() ? cont : disc).push_back(k);
  // Every combination of the discrete readings; the budget is shared among them.
  std::vector<std::vector<std::size_t>> combos(1);
  for (std::size_t k : disc) {
    std::vector<std::vector<std::size_t>> next;
    for (const auto& c : combos)
      for (std::size_t v = 0; v < spec.parameters[k].values.size(); ++v) {
        auto d = c;
        d.push_back(v);
        next.push_back(d);
      }
    combos = next;
  }
  const int per_combo = std::max(1, spec.budget / int(combos.size()));
  const int sens = spec.sensitivity_step > 0.0 ? 2 * int(cont.size()) : 0;
  ev.set_planned(per_combo * int(combos.size()) + sens);
  say("calibration '" + spec.name + "': " + std::to_string(spec.parameters.size()) +
      " parameter(s), " + std::to_string(spec.targets.size()) + " target(s), " +
      std::to_string(combos.size()) + " combination(s) of readings x " + std::to_string(per_combo) +
      " evaluations (" + spec.algorithm + " after " +
      std::to_string(std::min(spec.start_points, per_combo)) + " space-filling points)" +
      (sens ? ", then " + std::to_string(sens) + " for the sensitivity table" : "") + "; into " +
      res.out_dir);

  auto assignment_of = [&](const std::vector<double>& u, const std::vector<std::size_t>& combo) {
    std::vector<std::string> a;
    std::size_t ci = 0, di = 0;
    for (std::size_t k = 0; k < spec.parameters.size(); ++k) {
      const CalibrationParameter& p = spec.parameters[k];
      a.push_back(p.key + "=" +
                  (p.continuous() ? fmt(value_at(p, u[ci++])) : p.values[combo[di++]]));
    }
    return a;
  };
  std::vector<std::vector<std::size_t>> combo_of_eval;
  auto evaluate = [&](const std::string& phase, const std::vector<double>& u,
                      const std::vector<std::size_t>& combo) {
    const Evaluation e = ev.evaluate(phase, assignment_of(u, combo), u);
    combo_of_eval.push_back(combo);
    return e.objective;
  };

  if (cont.empty()) {  // only discrete readings: every combination is independent, one batch
    std::vector<std::vector<std::string>> batch;
    for (const auto& combo : combos) batch.push_back(assignment_of({}, combo));
    ev.prefetch(batch);
  }
  for (const auto& combo : combos) {
    int used = 0;
    if (cont.empty()) {
      evaluate("reading", {}, combo);
      continue;
    }
    // Space-filling start (the given start point first, when every parameter has one).
    std::vector<std::vector<double>> starts;
    bool all_start = true;
    std::vector<double> given;
    for (std::size_t k : cont) {
      all_start = all_start && spec.parameters[k].has_start;
      given.push_back(spec.parameters[k].has_start
                          ? normalised(spec.parameters[k], spec.parameters[k].start)
                          : 0.5);
    }
    const int n_start = std::min(spec.start_points, per_combo);
    if (all_start && n_start > 0) starts.push_back(given);
    for (const auto& p :
         latin_hypercube(std::size_t(n_start - int(starts.size())), cont.size(), spec.seed))
      starts.push_back(p);
    std::vector<double> best_u = given;
    double best_f = INFINITY;
    {  // the start points are independent: one batch
      std::vector<std::vector<std::string>> batch;
      for (const auto& u : starts) batch.push_back(assignment_of(u, combo));
      ev.prefetch(batch);
    }
    for (const auto& u : starts) {
      const double f = evaluate("start", u, combo);
      ++used;
      if (f < best_f) best_f = f, best_u = u;
    }
    // Local search from the best start, within the bounds.
    const int left = per_combo - used;
    if (left > 0) {
      nlopt::srand(spec.seed);
      const unsigned n = unsigned(cont.size());
      nlopt::algorithm alg = algorithm_of(spec.algorithm);
      if (alg == nlopt::LN_BOBYQA && n < 2) alg = nlopt::LN_SBPLX;  // BOBYQA needs 2 dimensions
      nlopt::opt opt(alg, n);
      opt.set_lower_bounds(std::vector<double>(n, 0.0));
      opt.set_upper_bounds(std::vector<double>(n, 1.0));
      opt.set_maxeval(left);
      opt.set_xtol_abs(1e-4);
      opt.set_ftol_abs(1e-5);
      opt.set_initial_step(std::vector<double>(n, spec.initial_step));
      std::exception_ptr failure;
      // NLopt turns an exception in the objective into its own failure: keep ours (a stop).
      std::function<double(const std::vector<double>&)> f = [&](const std::vector<double>& u) {
        try {
          return evaluate("search", u, combo);
        } catch (...) {
          failure = std::current_exception();
          throw nlopt::forced_stop();
        }
      };
      opt.set_min_objective(
          [](const std::vector<double>& u, std::vector<double>&, void* data) {
            return (*static_cast<std::function<double(const std::vector<double>&)>*>(data))(u);
          },
          &f);
      std::vector<double> x = best_u;
      double fx = 0.0;
      try {
        opt.optimize(x, fx);
      } catch (const nlopt::roundoff_limited&) {  // converged as far as round-off allows
      } catch (const nlopt::forced_stop&) {
      } catch (const std::invalid_argument& e) {
        throw Error(std::string("calibration: the optimiser refused the problem: ") + e.what());
      } catch (const std::runtime_error& e) {
        if (!failure) say(std::string("  the local search ended: ") + e.what());
      }
      if (failure) std::rethrow_exception(failure);
    }
  }
  // One-at-a-time sensitivity around the best point.
  const std::size_t best = ev.best();
  const Evaluation best_eval = ev.done()[best];
  const std::vector<std::size_t> best_combo = combo_of_eval[best];
  struct Sensitivity {
    std::size_t param;
    std::vector<std::size_t> evals;  // minus, plus
  };
  std::vector<Sensitivity> table;
  auto sensitivity_point = [&](std::size_t c, double sign) {
    std::vector<double> u = best_eval.u;
    u[c] = std::clamp(u[c] + sign * spec.sensitivity_step, 0.0, 1.0);
    return u;
  };
  if (sens && !cont.empty()) {  // independent points: one batch
    std::vector<std::vector<std::string>> batch;
    for (std::size_t c = 0; c < cont.size(); ++c)
      for (double sign : {-1.0, 1.0})
        batch.push_back(assignment_of(sensitivity_point(c, sign), best_combo));
    ev.prefetch(batch);
  }
  if (sens && !cont.empty())
    for (std::size_t c = 0; c < cont.size(); ++c) {
      Sensitivity s{cont[c], {}};
      for (double sign : {-1.0, 1.0}) {
        evaluate("sensitivity", sensitivity_point(c, sign), best_combo);
        s.evals.push_back(ev.done().size() - 1);
      }
      table.push_back(s);
    }
  res.evaluations = ev.done();
  res.best = best;
  res.wall_s = std::chrono::duration<double>(Clock::now() - w0).count();

  // calibration.json: every evaluation.
  toml::table root;
  root.insert("calibration", spec.name);
  root.insert("file", spec.file);
  root.insert("case", spec.case_file);
  root.insert("engine", kEngineFingerprint);
  root.insert("algorithm", spec.algorithm);
  root.insert("budget", spec.budget);
  root.insert("start_points", spec.start_points);
  root.insert("seed", std::int64_t(spec.seed));
  if (!spec.replicas.empty()) {
    toml::array replicas;
    for (const auto& r : spec.replicas) replicas.push_back(r);
    root.insert("replicas", std::move(replicas));
  }
  root.insert("wall_s", res.wall_s);
  toml::array targets;
  for (const auto& t : spec.targets)
    targets.push_back(toml::table{{"label", t.label()},
                                  {"series", t.series},
                                  {"height_m", t.height},
                                  {"impact", t.impact},
                                  {"relative_to", t.relative_to},
                                  {"observable", t.observable},
                                  {"value", t.value},
                                  {"weight", t.weight}});
  root.insert("targets", std::move(targets));
  toml::array evals;
  for (const auto& e : res.evaluations) {
    toml::array a, sim;
    for (const auto& s : e.assignment) a.push_back(s);
    for (double v : e.simulated)
      if (std::isfinite(v))
        sim.push_back(v);
      else
        sim.push_back("nan");
    evals.push_back(toml::table{{"index", e.index},
                                {"phase", e.phase},
                                {"assignment", std::move(a)},
                                {"objective", e.objective},
                                {"failed", e.failed},
                                {"message", e.message},
                                {"simulated", std::move(sim)},
                                {"wall_s", e.wall_s},
                                {"reused", e.reused}});
  }
  root.insert("evaluations", std::move(evals));
  root.insert("best", int(best) + 1);
  std::ostringstream js;
  js << toml::json_formatter{root} << "\n";
  write_file_atomically(res.out_dir + "/calibration.json", js.str());

  // The best reading as a case file: the base case with the fixed and the fitted settings.
  {
    TomlDocument doc = parse_toml_file(spec.case_file);
    for (const auto& s : spec.set) apply_override(doc, s);
    for (const auto& a : best_eval.assignment) apply_override(doc, a);
    doc.root.erase("sweep");
    const std::string bed = doc.root["bed"].value_or(std::string());
    const fs::path bed_abs = fs::absolute(relative_to(spec.case_file, bed));
    doc.root.insert_or_assign(
        "bed", fs::relative(bed_abs, fs::absolute(res.out_dir)).lexically_normal().string());
    std::ostringstream m;
    m << "# The best reading of calibration '" << spec.name << "' (" << spec.file << "), objective "
      << fixed(best_eval.objective, 4) << ":\n";
    for (const auto& a : best_eval.assignment) m << "#   " << a << "\n";
    m << "# The base case " << spec.case_file << " with these settings; written by dem calibrate.\n"
      << toml::toml_formatter{doc.root} << "\n";
    res.best_case = res.out_dir + "/best_case.toml";
    write_file_atomically(res.best_case, m.str());
  }

  // report.md
  std::ostringstream md;
  md << "# Calibration `" << spec.name << "`\n\n";
  if (!spec.description.empty()) md << spec.description << "\n\n";
  md << "Base case `" << spec.case_file << "`";
  for (const auto& s : spec.set) md << ", `" << s << "`";
  md << ". " << res.evaluations.size() << " evaluations (" << spec.algorithm << " after "
     << spec.start_points << " Latin-hypercube points, seed " << spec.seed << "), "
     << fixed(res.wall_s, 0) << " s wall. Objective: weighted RMS of the relative errors";
  if (!spec.replicas.empty()) {
    md << ", each target on the mean of " << spec.replicas.size() << " replicas (";
    for (std::size_t k = 0; k < spec.replicas.size(); ++k)
      md << (k ? ", " : "") << "`" << spec.replicas[k] << "`";
    md << ")";
  }
  md << ".\n\n";
  md << "## Best reading (evaluation " << best + 1 << ", objective "
     << fixed(best_eval.objective, 4) << ")\n\n";
  for (const auto& a : best_eval.assignment) md << "- `" << a << "`\n";
  if (best_eval.failed) md << "- (this run failed: " << best_eval.message << ")\n";
  md << "\nAs a case file: `best_case.toml`.\n\n| target | value | simulated | error | weight |\n"
     << "| --- | --- | --- | --- | --- |\n";
  for (std::size_t k = 0; k < spec.targets.size(); ++k) {
    const auto& t = spec.targets[k];
    const double s = best_eval.simulated[k];
    md << "| " << t.label() << " | " << fmt(t.value) << " | " << fixed(s, 4) << " | "
       << (std::isfinite(s) && t.value != 0
               ? fixed(100.0 * (s - t.value) / std::abs(t.value), 1) + " %"
               : fixed(s - t.value, 4))
       << " | " << fmt(t.weight) << " |\n";
  }
  if (!table.empty()) {
    md << "\n## Sensitivity (one parameter at a time, +- " << fmt(spec.sensitivity_step)
       << " of its range)\n\n| parameter | value | objective |";
    for (const auto& t : spec.targets) md << " " << t.label() << " |";
    md << "\n| --- | --- | --- |";
    for (std::size_t k = 0; k < spec.targets.size(); ++k) md << " --- |";
    md << "\n";
    auto row = [&](const std::string& p, const Evaluation& e, const std::string& value) {
      md << "| " << p << " | " << value << " | " << fixed(e.objective, 4) << " |";
      for (double v : e.simulated) md << " " << fixed(v, 3) << " |";
      md << "\n";
    };
    for (const auto& s : table) {
      const auto& p = spec.parameters[s.param];
      for (std::size_t k = 0; k < s.evals.size(); ++k) {
        const Evaluation& e = res.evaluations[s.evals[k]];
        std::string v = e.assignment[s.param].substr(p.key.size() + 1);
        row(p.key, e, v + (k == 0 ? " (-)" : " (+)"));
      }
      row(p.key, best_eval, best_eval.assignment[s.param].substr(p.key.size() + 1) + " (best)");
    }
  }
  md << "\n## Every evaluation\n\n| # | phase | settings | objective | note |\n"
     << "| --- | --- | --- | --- | --- |\n";
  for (const auto& e : res.evaluations) {
    std::string a;
    for (const auto& s : e.assignment) a += (a.empty() ? "" : ", ") + ("`" + s + "`");
    md << "| " << e.index << " | " << e.phase << " | " << a << " | " << fixed(e.objective, 4)
       << " | " << (e.failed ? "failed: " + e.message.substr(0, 200) : "") << " |\n";
  }
  md << "\nFigures: [objective history](figures/objective_history.png), [simulated vs "
        "target](figures/targets.png). Every evaluation is a case run in `evaluations/<key>/`.\n";
  res.report = res.out_dir + "/report.md";
  write_file_atomically(res.report, md.str());

  if (o.figures) {
    const std::string script = res.out_dir + "/plot_calibration.py";
    write_file_atomically(script, figure_script());
    const std::string python = fs::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
    const std::string cmd = python + " '" + script + "' '" + res.out_dir + "'" +
                            (o.quiet ? " > /dev/null 2>&1" : " 2>&1");
    if (std::system(cmd.c_str()) != 0)
      say("figures: not made (python3 with matplotlib is needed; then run python3 " + script + " " +
          res.out_dir + ")");
  }
  return res;
}

namespace {
std::string figure_script() {
  return R"PY(# Figures of a calibration: objective against evaluation, simulated against target values.
import json, os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
out = sys.argv[1]
d = json.load(open(os.path.join(out, "calibration.json")))
os.makedirs(os.path.join(out, "figures"), exist_ok=True)
ev = d["evaluations"]
x = [e["index"] for e in ev]
f = [e["objective"] for e in ev]
best = []
for v in f:
    best.append(min(v, best[-1]) if best else v)
fig, ax = plt.subplots(figsize=(7, 4))
ax.semilogy(x, f, "o", ms=4, label="evaluation")
ax.semilogy(x, best, "-", label="best so far")
for e in ev:
    if e["failed"]:
        ax.semilogy([e["index"]], [e["objective"]], "rx")
ax.set_xlabel("evaluation"); ax.set_ylabel("objective (RMS relative error)"); ax.legend()
ax.set_title("calibration " + d["calibration"])
fig.tight_layout(); fig.savefig(os.path.join(out, "figures", "objective_history.png"), dpi=120)
b = ev[d["best"] - 1]
t = d["targets"]
fig, ax = plt.subplots(figsize=(8, 0.35 * len(t) + 1.5))
labels = [q["label"] for q in t]
vals = [q["value"] for q in t]
sim = [s if isinstance(s, (int, float)) else float("nan") for s in b["simulated"]]
rel = [100.0 * (s - v) / abs(v) if v else 0.0 for s, v in zip(sim, vals)]
ax.barh(range(len(t)), rel, color=["tab:red" if abs(r) > 10 else "tab:blue" for r in rel])
ax.set_yticks(range(len(t))); ax.set_yticklabels(labels, fontsize=7)
ax.axvline(0, color="k", lw=0.8)
ax.set_xlabel("simulated vs target (%), best reading"); fig.tight_layout()
fig.savefig(os.path.join(out, "figures", "targets.png"), dpi=120)
)PY";
}
}  // namespace

}  // namespace dem::cases
