#include "work_units.hpp"

#include <toml++/toml.h>

#include <cmath>
#include <sstream>
#include <utility>

#include "engine/errors.hpp"

namespace dem::cases {

SeriesCounts& SeriesCounts::operator+=(const SeriesCounts& o) {
  impacts_run += o.impacts_run, impacts_reused += o.impacts_reused;
  impacts_failed += o.impacts_failed;
  steps += o.steps, particle_steps += o.particle_steps;
  wall_s += o.wall_s;
  return *this;
}

std::string series_unit_key(const std::string& out_dir, std::size_t job) {
  return "series|" + out_dir + "|" + std::to_string(job);
}

namespace {

toml::table parse_message(const std::string& text, const char* what) {
  try {
    return toml::parse(text);
  } catch (const toml::parse_error& e) {
    throw Error(std::string("a ") + what + " message that cannot be read (" +
                std::string(e.description()) + ")");
  }
}

std::string text_of(const toml::table& t) {
  std::ostringstream m;
  m << t;
  return m.str();
}

// Counts travel as strings: TOML integers are signed 64-bit.
std::string u64(std::uint64_t v) {
  return std::to_string(v);
}
std::uint64_t u64_of(const toml::table& t, const char* k) {
  return std::stoull(t[k].value_or(std::string("0")));
}

}  // namespace

std::string WorkUnit::to_text() const {
  toml::array set;
  for (const auto& s : request.overrides) set.push_back(s);
  const toml::table t{{"kind", kind == Kind::bed ? "bed" : "series"},
                      {"case_file", request.case_file},
                      {"overrides", set},
                      {"out_dir", request.out_dir},
                      {"store_dir", request.store_dir},
                      {"cache_dir", request.cache_dir},
                      {"bed_file", request.bed_file},
                      {"threads", request.threads},
                      {"job", u64(job)},
                      {"label", label},
                      {"key", key}};
  return text_of(t);
}

WorkUnit WorkUnit::from_text(const std::string& text) {
  const toml::table t = parse_message(text, "work unit");
  WorkUnit u;
  u.kind = t["kind"].value_or(std::string()) == "bed" ? Kind::bed : Kind::series;
  u.request.case_file = t["case_file"].value_or(std::string());
  if (const toml::array* a = t["overrides"].as_array())
    for (const auto& e : *a) u.request.overrides.push_back(e.value_or(std::string()));
  u.request.out_dir = t["out_dir"].value_or(std::string());
  u.request.store_dir = t["store_dir"].value_or(std::string());
  u.request.cache_dir = t["cache_dir"].value_or(std::string());
  u.request.bed_file = t["bed_file"].value_or(std::string());
  u.request.threads = int(t["threads"].value_or(std::int64_t(0)));
  u.job = std::size_t(u64_of(t, "job"));
  u.label = t["label"].value_or(std::string());
  u.key = t["key"].value_or(std::string());
  return u;
}

std::string UnitOutcome::to_text() const {
  const toml::table t{{"ok", ok},
                      {"message", message},
                      {"impacts_run", u64(counts.impacts_run)},
                      {"impacts_reused", u64(counts.impacts_reused)},
                      {"impacts_failed", u64(counts.impacts_failed)},
                      {"steps", u64(counts.steps)},
                      {"particle_steps", u64(counts.particle_steps)},
                      {"wall_s", counts.wall_s}};
  return text_of(t);
}

UnitOutcome UnitOutcome::from_text(const std::string& text) {
  const toml::table t = parse_message(text, "unit outcome");
  UnitOutcome o;
  o.ok = t["ok"].value_or(false);
  o.message = t["message"].value_or(std::string());
  o.counts.impacts_run = std::size_t(u64_of(t, "impacts_run"));
  o.counts.impacts_reused = std::size_t(u64_of(t, "impacts_reused"));
  o.counts.impacts_failed = std::size_t(u64_of(t, "impacts_failed"));
  o.counts.steps = u64_of(t, "steps");
  o.counts.particle_steps = u64_of(t, "particle_steps");
  o.counts.wall_s = t["wall_s"].value_or(0.0);
  return o;
}

Scheduler::Scheduler(std::vector<std::vector<std::size_t>> after, std::vector<Priority> priority)
    : after_(std::move(after)), priority_(std::move(priority)), state_(after_.size(), 0) {
  priority_.resize(after_.size(), Priority{0.0, 0.0});
  for (std::size_t u = 0; u < after_.size(); ++u)
    for (std::size_t d : after_[u])
      if (d >= u) throw Error("work units: a unit may only wait for an earlier one");
}

std::vector<Scheduler::Priority> Scheduler::priorities_of(const std::vector<WorkUnit>& units) {
  std::vector<Priority> p;
  p.reserve(units.size());
  for (const auto& u : units)  // a bed first: everything on it waits for it
    p.emplace_back(u.kind == WorkUnit::Kind::bed ? INFINITY : u.bound_s, u.height_m);
  return p;
}

std::optional<std::size_t> Scheduler::take() {
  std::optional<std::size_t> best;
  for (std::size_t u = 0; u < after_.size(); ++u) {
    if (state_[u] != 0) continue;
    bool ready = true;
    for (std::size_t d : after_[u]) ready = ready && state_[d] == 2;
    if (ready && (!best || priority_[u] > priority_[*best])) best = u;
  }
  if (best) state_[*best] = 1, ++running_;
  return best;
}

void Scheduler::finish(std::size_t unit) {
  if (unit >= state_.size() || state_[unit] == 2) return;
  if (state_[unit] == 1) --running_;
  state_[unit] = 2;
  ++finished_;
}

}  // namespace dem::cases
