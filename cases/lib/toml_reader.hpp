#pragma once
// Reads a TOML table strictly: every key is typed and range-checked, every key that is not read
// is an error, and every error names the file, the key, the line and what was expected.
// Values given on the command line (--set key=value) are merged in first and named as such.
#include <toml++/toml.h>

#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

namespace dem::cases {

// A parsed case file with its --set overrides applied.
struct TomlDocument {
  std::string file;
  toml::table root;
  std::map<std::string, std::string> overridden;  // dotted key -> "--set" or "sweep"
};

// Parses `path` (throws dem::Error "file:line:column: ..." on a syntax error).
TomlDocument parse_toml_file(const std::string& path);
TomlDocument parse_toml_text(const std::string& text, const std::string& name);
// Applies "key=value" (the value in TOML syntax; a bare word is taken as a string).
void apply_override(TomlDocument& doc, const std::string& assignment,
                    const std::string& origin = "--set");

class TableReader {
 public:
  TableReader(const TomlDocument& doc, const toml::table& table, std::string prefix);
  TableReader(const TomlDocument& doc, std::string prefix);  // an absent table: no keys
  TableReader(const TableReader&) = delete;
  TableReader& operator=(const TableReader&) = delete;
  ~TableReader() = default;

  bool has(const std::string& key) const;
  void touch(const std::string& key) { used_.insert(key); }  // read by other means
  double number(const std::string& key, double fallback, double lo, double hi, const char* unit,
                bool lo_open = false);
  double required_number(const std::string& key, double lo, double hi, const char* unit,
                         bool lo_open = false);
  std::int64_t integer(const std::string& key, std::int64_t fallback, std::int64_t lo,
                       std::int64_t hi);
  bool boolean(const std::string& key, bool fallback);
  std::string text(const std::string& key, const std::string& fallback);
  std::string choice(const std::string& key, const std::string& fallback,
                     const std::vector<std::string>& allowed);
  std::vector<double> numbers(const std::string& key, std::vector<double> fallback, double lo,
                              double hi, const char* unit, std::size_t min_count = 1);
  std::vector<std::vector<double>> points(const std::string& key, std::size_t dims);
  TableReader& table(const std::string& key);  // a sub-table (empty if absent)
  std::vector<TableReader*> array_of_tables(const std::string& key);
  // Throws for the first key of this table (or of a sub-table read through it) that nobody
  // read: a misspelt or unknown key. Call after reading everything.
  void finish() const;

  [[noreturn]] void fail(const std::string& key, const std::string& what) const;
  std::string where(const std::string& key) const;  // "file:line:col (key 'a.b')"

 private:
  const toml::node* get(const std::string& key);
  const TomlDocument& doc_;
  toml::table empty_;  // stands in for an absent sub-table
  const toml::table& table_;
  std::string prefix_;
  std::set<std::string> used_;
  std::vector<std::unique_ptr<TableReader>> children_;
};

}  // namespace dem::cases
