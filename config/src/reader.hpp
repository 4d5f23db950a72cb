// The configuration parser's machinery (internal to gyroless::config): positions, the
// diagnostics context, value checks and the TableReader through which every table parser
// reads its keys (and which reports every key it did not read as unknown). See config.cpp.
#pragma once

#include "gyroless/config/config.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace gyroless::config_detail {

inline std::string join(std::span<const std::string_view> names) {
  std::string out;
  for (const auto& n : names) {
    if (!out.empty()) out += ", ";
    out += n;
  }
  return out;
}


struct Pos {
  int line{0};
  int column{0};
};

inline Pos pos_of(const toml::source_region& r) {
  return {static_cast<int>(r.begin.line), static_cast<int>(r.begin.column)};
}

inline std::string type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a floating-point number";
    case toml::node_type::boolean: return "a boolean";
    case toml::node_type::date: return "a date";
    case toml::node_type::time: return "a time";
    case toml::node_type::date_time: return "a date-time";
    case toml::node_type::array:
      return n.is_array_of_tables() ? "an array of tables" : "an array";
    case toml::node_type::table: return "a table";
    case toml::node_type::none: break;
  }
  return "nothing";
}

inline std::string format_number(double v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

/// Levenshtein distance, for "did you mean" hints on unknown keys.
inline std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> prev(b.size() + 1);
  std::vector<std::size_t> cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t sub = prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1);
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, sub});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

class Context {
 public:
  explicit Context(std::string file) : file_(std::move(file)) {}

  void error(Pos p, std::string key_path, std::string message) {
    diagnostics_.push_back(
        ConfigDiagnostic{file_, p.line, p.column, std::move(key_path), std::move(message)});
  }
  const std::string& file() const noexcept { return file_; }
  bool ok() const noexcept { return diagnostics_.empty(); }
  std::size_t count() const noexcept { return diagnostics_.size(); }
  std::vector<ConfigDiagnostic> take() {
    std::stable_sort(diagnostics_.begin(), diagnostics_.end(),
                     [](const ConfigDiagnostic& a, const ConfigDiagnostic& b) {
                       return std::pair(a.line, a.column) < std::pair(b.line, b.column);
                     });
    return std::move(diagnostics_);
  }

 private:
  std::string file_;
  std::vector<ConfigDiagnostic> diagnostics_;
};

enum class Need { kRequired, kOptional };

/// A number that passed its type check, with where it came from.
struct Number {
  double value{0.0};
  Pos pos;
  std::string path;
};

/// Range checks for numbers; each returns an empty string when the value is fine.
using Check = std::function<std::string(double)>;

inline std::string check_finite(double v) {
  return std::isfinite(v) ? std::string() : "must be a finite number (got " + format_number(v) + ")";
}
inline Check positive() {
  return [](double v) { return v > 0.0 ? std::string() : "must be > 0 (got " + format_number(v) + ")"; };
}
inline Check non_negative() {
  return [](double v) { return v >= 0.0 ? std::string() : "must be >= 0 (got " + format_number(v) + ")"; };
}
inline Check any_value() {
  return [](double) { return std::string(); };
}
inline Check within(double lo, double hi, std::string_view unit) {
  return [lo, hi, unit = std::string(unit)](double v) {
    if (v >= lo && v <= hi) return std::string();
    return "must be within [" + format_number(lo) + ", " + format_number(hi) + "]" +
           (unit.empty() ? "" : " " + unit) + " (got " + format_number(v) + ")";
  };
}

/// Reads the keys of one table; finish() reports the keys nobody asked for.
class TableReader {
 public:
  TableReader(Context& ctx, const toml::table& table, std::string path, Pos table_pos,
              std::string display_name)
      : ctx_(ctx),
        table_(table),
        path_(std::move(path)),
        table_pos_(table_pos),
        display_name_(std::move(display_name)) {
    // Implicit tables (created by dotted keys) have no source: fall back to their first key.
    if (table_pos_.line <= 0) {
      table_pos_ = Pos{1, 1};
      for (auto&& [k, v] : table_) {
        (void)v;
        const Pos p = pos_of(k.source());
        if (p.line > 0 && (table_pos_.line <= 1 || p.line < table_pos_.line)) table_pos_ = p;
      }
    }
  }

  Context& ctx() noexcept { return ctx_; }
  const std::string& path() const noexcept { return path_; }
  Pos table_pos() const noexcept { return table_pos_; }

  std::string key_path(std::string_view key) const {
    return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
  }

  /// Marks `key` as known and returns its node (nullptr if absent; reports it if required).
  const toml::node* get(std::string_view key, Need need, std::string_view what = "key") {
    known_.emplace_back(key);
    const auto it = table_.find(key);
    if (it == table_.end()) {
      if (need == Need::kRequired) {
        ctx_.error(table_pos_, key_path(key),
                   "missing required " + std::string(what) + " in " + display_name_);
      }
      return nullptr;
    }
    return &it->second;
  }

  /// Whether the table has `key` (does not mark it as known).
  bool has(std::string_view key) const { return table_.find(key) != table_.end(); }

  /// Where `key` is written (the key itself, so the column points at the start of the line).
  Pos key_pos(std::string_view key) const {
    const auto it = table_.find(key);
    if (it == table_.end()) return table_pos_;
    const Pos p = pos_of(it->first.source());
    return p.line > 0 ? p : pos_of(it->second.source());
  }

  void type_error(std::string_view key, std::string_view expected, const toml::node& got) {
    ctx_.error(key_pos(key), key_path(key),
               "expected " + std::string(expected) + ", got " + type_name(got));
  }

  std::optional<double> real(std::string_view key, Need need, const Check& check) {
    const toml::node* n = get(key, need);
    if (n == nullptr) return std::nullopt;
    auto v = number_of(*n);
    if (!v) {
      type_error(key, "a number", *n);
      return std::nullopt;
    }
    return checked(key_pos(key), key_path(key), *v, check);
  }

  std::optional<std::int64_t> integer(std::string_view key, Need need, std::int64_t lo,
                                      std::int64_t hi) {
    const toml::node* n = get(key, need);
    if (n == nullptr) return std::nullopt;
    const auto* i = n->as_integer();
    if (i == nullptr) {
      type_error(key, "an integer", *n);
      return std::nullopt;
    }
    const std::int64_t v = i->get();
    if (v < lo || v > hi) {
      ctx_.error(key_pos(key), key_path(key),
                 "must be within [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (got " +
                     std::to_string(v) + ")");
      return std::nullopt;
    }
    return v;
  }

  std::optional<std::string> string(std::string_view key, Need need) {
    const toml::node* n = get(key, need);
    if (n == nullptr) return std::nullopt;
    const auto* s = n->as_string();
    if (s == nullptr) {
      type_error(key, "a string", *n);
      return std::nullopt;
    }
    return s->get();
  }

  std::optional<bool> boolean(std::string_view key, Need need) {
    const toml::node* n = get(key, need);
    if (n == nullptr) return std::nullopt;
    const auto* b = n->as_boolean();
    if (b == nullptr) {
      type_error(key, "a boolean (true or false)", *n);
      return std::nullopt;
    }
    return b->get();
  }

  /// An array of exactly N integers within [lo, hi], or (scalar_ok) one integer for all N.
  template <std::size_t N>
  std::optional<std::array<std::int64_t, N>> integers(std::string_view key, Need need,
                                                      bool scalar_ok, std::int64_t lo,
                                                      std::int64_t hi) {
    const toml::node* n = get(key, need);
    if (n == nullptr) return std::nullopt;
    const auto range_msg = [lo, hi](std::int64_t v) {
      return "must be within [" + std::to_string(lo) + ", " + std::to_string(hi) + "] (got " +
             std::to_string(v) + ")";
    };
    if (scalar_ok) {
      if (const auto* i = n->as_integer()) {
        if (i->get() < lo || i->get() > hi) {
          ctx_.error(key_pos(key), key_path(key), range_msg(i->get()));
          return std::nullopt;
        }
        std::array<std::int64_t, N> out;
        out.fill(i->get());
        return out;
      }
    }
    const std::string expected = (scalar_ok ? "an integer or an array of " : "an array of ") +
                                 std::to_string(N) + " integers";
    const auto* a = n->as_array();
    if (a == nullptr) {
      type_error(key, expected, *n);
      return std::nullopt;
    }
    if (a->size() != N) {
      ctx_.error(key_pos(key), key_path(key),
                 "expected " + expected + ", got an array of " + std::to_string(a->size()) +
                     (a->size() == 1 ? " element" : " elements"));
      return std::nullopt;
    }
    std::array<std::int64_t, N> out{};
    bool good = true;
    for (std::size_t i = 0; i < N; ++i) {
      const toml::node& e = *a->get(i);
      const std::string epath = key_path(key) + "[" + std::to_string(i) + "]";
      Pos epos = pos_of(e.source());
      if (epos.line <= 0) epos = key_pos(key);
      const auto* v = e.as_integer();
      if (v == nullptr) {
        ctx_.error(epos, epath, "expected an integer, got " + type_name(e));
        good = false;
      } else if (v->get() < lo || v->get() > hi) {
        ctx_.error(epos, epath, range_msg(v->get()));
        good = false;
      } else {
        out[i] = v->get();
      }
    }
    if (!good) return std::nullopt;
    return out;
  }

  /// An array of exactly N numbers, or (scalar_ok) one number for all N; each range-checked.
  /// Returns nullopt if anything is wrong.
  template <std::size_t N>
  std::optional<std::array<double, N>> numbers(std::string_view key, Need need,
                                               const Check& check, bool scalar_ok = true) {
    const toml::node* n = get(key, need);
    if (n == nullptr) return std::nullopt;
    if (auto v = scalar_ok ? number_of(*n) : std::nullopt) {
      auto c = checked(key_pos(key), key_path(key), *v, check);
      if (!c) return std::nullopt;
      std::array<double, N> out;
      out.fill(*c);
      return out;
    }
    const std::string array_of = "an array of " + std::to_string(N) + " numbers";
    const std::string expected = scalar_ok ? "a number or " + array_of : array_of;
    const auto* a = n->as_array();
    if (a == nullptr) {
      type_error(key, expected, *n);
      return std::nullopt;
    }
    if (a->size() != N) {
      ctx_.error(key_pos(key), key_path(key),
                 "expected " + expected + ", got an array of " + std::to_string(a->size()) +
                     (a->size() == 1 ? " element" : " elements"));
      return std::nullopt;
    }
    std::array<double, N> out{};
    bool good = true;
    for (std::size_t i = 0; i < N; ++i) {
      const toml::node& e = *a->get(i);
      const std::string epath = key_path(key) + "[" + std::to_string(i) + "]";
      Pos epos = pos_of(e.source());
      if (epos.line <= 0) epos = key_pos(key);
      const auto v = number_of(e);
      if (!v) {
        ctx_.error(epos, epath, "expected a number, got " + type_name(e));
        good = false;
        continue;
      }
      const auto c = checked(epos, epath, *v, check);
      if (!c) {
        good = false;
        continue;
      }
      out[i] = *c;
    }
    if (!good) return std::nullopt;
    return out;
  }

  /// One of `names` (maps to the same index of `values`); reports the allowed values otherwise.
  template <typename E, std::size_t N>
  std::optional<E> enumeration(std::string_view key, Need need,
                               const std::array<std::string_view, N>& names,
                               const std::array<E, N>& values) {
    const auto s = string(key, need);
    if (!s) return std::nullopt;
    for (std::size_t i = 0; i < N; ++i) {
      if (names[i] == *s) return values[i];
    }
    ctx_.error(key_pos(key), key_path(key),
               "unknown value \"" + *s + "\" (allowed: " + join(names) + ")");
    return std::nullopt;
  }

  /// An array of exactly 3 numbers, or (scalar_ok) a single number applied to all 3 axes.
  std::optional<Vec3> vec3(std::string_view key, Need need, bool scalar_ok, const Check& check) {
    const auto v = numbers<3>(key, need, check, scalar_ok);
    if (!v) return std::nullopt;
    return Vec3((*v)[0], (*v)[1], (*v)[2]);
  }

  /// Reports every key of the table that no get() asked for.
  void finish() {
    for (auto&& [k, v] : table_) {
      (void)v;
      const std::string_view name = k.str();
      if (std::find(known_.begin(), known_.end(), name) != known_.end()) continue;
      const char* noun = v.is_table()             ? "unknown table"
                         : v.is_array_of_tables() ? "unknown array of tables"
                                                  : "unknown key";
      std::string msg = std::string(noun) + " in " + display_name_;
      const std::string* best = nullptr;
      std::size_t best_d = 3;  // suggest only close matches
      for (const auto& cand : known_) {
        std::size_t d = edit_distance(name, cand);
        // A truncated or extended name ("max_iter") is as good a hint as a typo.
        if (name.size() >= 3 && (cand.starts_with(name) || name.starts_with(cand))) d = 1;
        if (d < best_d) {
          best_d = d;
          best = &cand;
        }
      }
      if (best != nullptr) msg += " (did you mean \"" + *best + "\"?)";
      std::vector<std::string_view> allowed(known_.begin(), known_.end());
      msg += "; allowed: " + join(allowed);
      // A table is reported at its header (column 1), anything else at its key.
      Pos p = v.is_table() ? pos_of(v.source()) : pos_of(k.source());
      if (p.line <= 0) p = pos_of(k.source());
      if (p.line <= 0) p = pos_of(v.source());
      ctx_.error(p, key_path(name), msg);
    }
  }

 private:
  static std::optional<double> number_of(const toml::node& n) {
    if (const auto* f = n.as_floating_point()) return f->get();
    if (const auto* i = n.as_integer()) return static_cast<double>(i->get());
    return std::nullopt;
  }

  std::optional<double> checked(Pos p, const std::string& path, double v, const Check& check) {
    std::string msg = check_finite(v);
    if (msg.empty()) msg = check(v);
    if (!msg.empty()) {
      ctx_.error(p, path, msg);
      return std::nullopt;
    }
    return v;
  }

  Context& ctx_;
  const toml::table& table_;
  std::string path_;
  Pos table_pos_;
  std::string display_name_;
  std::vector<std::string> known_;
};

/// Table parsers that live in files of their own.
void parse_can(TableReader& r, Config& cfg);     // can.cpp
void parse_fdir(TableReader& r, Config& cfg);    // fdir.cpp
void parse_filter(TableReader& r, Config& cfg);  // filter.cpp
/// The ADC keys, in [can] (the defaults) or in a [[cluster]] (its overrides; can.cpp).
void parse_adc(TableReader& r, AdcConfig& adc);
/// The [[cluster]] array (cluster.cpp); `cfg.can` holds the ADC defaults, so [can] is parsed
/// first.
void parse_clusters(Context& ctx, const toml::array& array, Pos array_pos, Config& cfg);

}  // namespace gyroless::config_detail
