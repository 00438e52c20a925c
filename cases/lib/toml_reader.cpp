#include "toml_reader.hpp"

#include <cmath>
#include <sstream>

#include "engine/errors.hpp"

namespace dem::cases {

namespace {
std::string located(const std::string& file, const toml::source_region& r) {
  std::ostringstream m;
  m << file;
  if (r.begin.line > 0) m << ":" << r.begin.line << ":" << r.begin.column;
  return m.str();
}
std::string describe(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::string:
      return "a string";
    case toml::node_type::integer:
      return "an integer";
    case toml::node_type::floating_point:
      return "a number";
    case toml::node_type::boolean:
      return "a boolean";
    case toml::node_type::array:
      return "an array";
    case toml::node_type::table:
      return "a table";
    default:
      return "a date or time";
  }
}
std::string format_number(double v) {
  std::ostringstream m;
  m << v;
  return m.str();
}
}  // namespace

TomlDocument parse_toml_text(const std::string& text, const std::string& name) {
  TomlDocument d;
  d.file = name;
  try {
    d.root = toml::parse(text, name);
  } catch (const toml::parse_error& e) {
    throw Error(located(name, e.source()) + ": " + std::string(e.description()));
  }
  return d;
}

TomlDocument parse_toml_file(const std::string& path) {
  TomlDocument d;
  d.file = path;
  try {
    d.root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw Error(located(path, e.source()) + ": " + std::string(e.description()));
  }
  return d;
}

void apply_override(TomlDocument& doc, const std::string& assignment, const std::string& origin) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw Error(origin + " " + assignment + ": expected key=value (for instance heights=[50])");
  std::string key = assignment.substr(0, eq), value = assignment.substr(eq + 1);
  while (!key.empty() && key.back() == ' ') key.pop_back();
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    try {  // a bare word: a string
      parsed = toml::parse("v = \"" + value + "\"");
    } catch (const toml::parse_error& e) {
      throw Error(origin + " " + key + ": cannot read the value '" + value +
                  "' (TOML syntax: 0.5, [10, 50], \"local\")");
    }
  }
  toml::table* t = &doc.root;
  std::string::size_type start = 0;
  for (;;) {
    const auto dot = key.find('.', start);
    const std::string part = key.substr(start, dot == std::string::npos ? dot : dot - start);
    if (part.empty()) throw Error(origin + " " + key + ": empty key component");
    if (dot == std::string::npos) {
      t->insert_or_assign(part, *parsed.get("v"));
      break;
    }
    toml::node* next = t->get(part);
    if (!next) {
      t->insert(part, toml::table{});
      next = t->get(part);
    }
    if (!next->is_table())
      throw Error(origin + " " + key + ": '" + part + "' is not a table in " + doc.file);
    t = next->as_table();
    start = dot + 1;
  }
  doc.overridden[key] = origin;
}

TableReader::TableReader(const TomlDocument& doc, const toml::table& table, std::string prefix)
    : doc_(doc), table_(table), prefix_(std::move(prefix)) {}

TableReader::TableReader(const TomlDocument& doc, std::string prefix)
    : doc_(doc), table_(empty_), prefix_(std::move(prefix)) {}

std::string TableReader::where(const std::string& key) const {
  const std::string full = prefix_.empty() ? key : prefix_ + "." + key;
  if (const auto o = doc_.overridden.find(full); o != doc_.overridden.end())
    return o->second + " " + full + " (for " + doc_.file + ")";
  const toml::node* n = table_.get(key);
  const toml::source_region r = n ? n->source() : table_.source();
  return located(doc_.file, r) + ": key '" + full + "'";
}

void TableReader::fail(const std::string& key, const std::string& what) const {
  throw Error(where(key) + ": " + what);
}

bool TableReader::has(const std::string& key) const {
  return table_.get(key) != nullptr;
}

const toml::node* TableReader::get(const std::string& key) {
  used_.insert(key);
  return table_.get(key);
}

double TableReader::number(const std::string& key, double fallback, double lo, double hi,
                           const char* unit, bool lo_open) {
  const toml::node* n = get(key);
  if (!n) return fallback;
  double v;
  if (auto i = n->value_exact<std::int64_t>())
    v = double(*i);
  else if (auto d = n->value_exact<double>())
    v = *d;
  else
    fail(key, std::string("expected a number (") + unit + "), got " + describe(*n));
  const bool low_bad = lo_open ? !(v > lo) : !(v >= lo);
  if (!std::isfinite(v) || low_bad || !(v <= hi))
    fail(key, "expected a number in " + std::string(lo_open ? "(" : "[") + format_number(lo) +
                  ", " + format_number(hi) + "] " + unit + ", got " + format_number(v));
  return v;
}

double TableReader::required_number(const std::string& key, double lo, double hi, const char* unit,
                                    bool lo_open) {
  if (!has(key)) {
    used_.insert(key);
    throw Error(located(doc_.file, table_.source()) + ": missing required key '" +
                (prefix_.empty() ? key : prefix_ + "." + key) + "' (a number, " + unit + ")");
  }
  return number(key, 0.0, lo, hi, unit, lo_open);
}

std::int64_t TableReader::integer(const std::string& key, std::int64_t fallback, std::int64_t lo,
                                  std::int64_t hi) {
  const toml::node* n = get(key);
  if (!n) return fallback;
  const auto i = n->value_exact<std::int64_t>();
  if (!i) fail(key, "expected an integer, got " + describe(*n));
  if (*i < lo || *i > hi)
    fail(key, "expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                  "], got " + std::to_string(*i));
  return *i;
}

bool TableReader::boolean(const std::string& key, bool fallback) {
  const toml::node* n = get(key);
  if (!n) return fallback;
  const auto b = n->value_exact<bool>();
  if (!b) fail(key, "expected true or false, got " + describe(*n));
  return *b;
}

std::string TableReader::text(const std::string& key, const std::string& fallback) {
  const toml::node* n = get(key);
  if (!n) return fallback;
  const auto s = n->value_exact<std::string>();
  if (!s) fail(key, "expected a string, got " + describe(*n));
  return *s;
}

std::string TableReader::choice(const std::string& key, const std::string& fallback,
                                const std::vector<std::string>& allowed) {
  std::string v = text(key, fallback);
  for (const auto& a : allowed)
    if (a == v) return v;
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "\"" : ", \"") + a + "\"";
  fail(key, "expected one of " + list + ", got \"" + v + "\"");
}

std::vector<double> TableReader::numbers(const std::string& key, std::vector<double> fallback,
                                         double lo, double hi, const char* unit,
                                         std::size_t min_count) {
  const toml::node* n = get(key);
  if (!n) return fallback;
  const toml::array* a = n->as_array();
  if (!a) fail(key, std::string("expected a list of numbers (") + unit + "), got " + describe(*n));
  std::vector<double> out;
  for (const toml::node& e : *a) {
    double v;
    if (auto i = e.value_exact<std::int64_t>())
      v = double(*i);
    else if (auto d = e.value_exact<double>())
      v = *d;
    else
      fail(key, std::string("expected a list of numbers (") + unit + "), found " + describe(e));
    if (!std::isfinite(v) || !(v >= lo) || !(v <= hi))
      fail(key, "every value must be in [" + format_number(lo) + ", " + format_number(hi) + "] " +
                    unit + ", got " + format_number(v));
    out.push_back(v);
  }
  if (out.size() < min_count)
    fail(key, "expected at least " + std::to_string(min_count) + " value(s)");
  return out;
}

std::vector<std::vector<double>> TableReader::points(const std::string& key, std::size_t dims) {
  const toml::node* n = get(key);
  if (!n) fail(key, "missing: expected a list of [x, y] points (m)");
  const toml::array* a = n->as_array();
  if (!a || a->empty()) fail(key, "expected a non-empty list of [x, y] points (m)");
  std::vector<std::vector<double>> out;
  for (const toml::node& e : *a) {
    const toml::array* p = e.as_array();
    if (!p || p->size() != dims)
      fail(key, "every point must be a list of " + std::to_string(dims) + " numbers");
    std::vector<double> q;
    for (const toml::node& c : *p) {
      if (auto i = c.value_exact<std::int64_t>())
        q.push_back(double(*i));
      else if (auto d = c.value_exact<double>())
        q.push_back(*d);
      else
        fail(key, "point coordinates must be numbers (m)");
      if (!std::isfinite(q.back())) fail(key, "point coordinates must be finite");
    }
    out.push_back(q);
  }
  return out;
}

TableReader& TableReader::table(const std::string& key) {
  const toml::node* n = get(key);
  const std::string p = prefix_.empty() ? key : prefix_ + "." + key;
  if (!n) {
    children_.push_back(std::make_unique<TableReader>(doc_, p));
  } else {
    if (!n->is_table()) fail(key, "expected a table ([" + p + "]), got " + describe(*n));
    children_.push_back(std::make_unique<TableReader>(doc_, *n->as_table(), p));
  }
  return *children_.back();
}

std::vector<TableReader*> TableReader::array_of_tables(const std::string& key) {
  const toml::node* n = get(key);
  std::vector<TableReader*> out;
  if (!n) return out;
  const toml::array* a = n->as_array();
  if (!a) fail(key, "expected an array of tables ([[" + key + "]])");
  std::size_t k = 0;
  for (const toml::node& e : *a) {
    if (!e.is_table()) fail(key, "expected an array of tables ([[" + key + "]])");
    children_.push_back(std::make_unique<TableReader>(
        doc_, *e.as_table(),
        (prefix_.empty() ? key : prefix_ + "." + key) + "[" + std::to_string(k++) + "]"));
    out.push_back(children_.back().get());
  }
  return out;
}

void TableReader::finish() const {
  for (const auto& [k, v] : table_) {
    const std::string key(k.str());
    if (!used_.count(key)) {
      std::string known;
      for (const auto& u : used_) known += (known.empty() ? "" : ", ") + u;
      fail(key, "unknown key (this table takes: " + known + ")");
    }
  }
  for (const auto& c : children_) c->finish();
}

}  // namespace dem::cases
