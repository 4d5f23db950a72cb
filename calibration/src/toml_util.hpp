// Strict TOML reading with file:line messages, shared by the plan and the calibration file.
#pragma once

#include "gyroless/calibration/plan.hpp"

#include <spdlog/fmt/fmt.h>
#include <toml++/toml.h>

#include <cmath>
#include <initializer_list>
#include <string>
#include <string_view>

namespace gyroless::calibration::detail {

inline int line_of(const toml::node& n, int fallback = 0) {
  const int l = static_cast<int>(n.source().begin.line);
  return l > 0 ? l : fallback;
}

/// Line of key `key` in `t` (fallback when absent).
inline int key_line(const toml::table& t, std::string_view key, int fallback) {
  const toml::node* n = t.get(key);
  return n ? line_of(*n, fallback) : fallback;
}

class TomlReader {
 public:
  TomlReader(std::string file, CalibrationError::Kind kind = CalibrationError::Kind::kPlan)
      : file_(std::move(file)), kind_(kind) {}

  [[noreturn]] void fail(int line, const std::string& why) const {
    throw CalibrationError(kind_, fmt::format("{}:{}: {}", file_, line, why));
  }

  toml::table parse(std::string_view text) const {
    try {
      return toml::parse(text, file_);
    } catch (const toml::parse_error& e) {
      fail(static_cast<int>(e.source().begin.line), std::string(e.description()));
    }
  }

  void only_keys(const toml::table& t, std::initializer_list<std::string_view> keys) const {
    for (const auto& [k, v] : t) {
      bool known = false;
      for (const std::string_view key : keys) known = known || k.str() == key;
      if (!known) fail(line_of(v, line_of(t)), fmt::format("unknown key \"{}\"", k.str()));
    }
  }

  const toml::node& need(const toml::table& t, std::string_view key, int line) const {
    const toml::node* n = t.get(key);
    if (n == nullptr) fail(line, fmt::format("missing key \"{}\"", key));
    return *n;
  }

  double number(const toml::table& t, std::string_view key, int line) const {
    const toml::node& n = need(t, key, line);
    double v = 0.0;
    if (const auto* f = n.as_floating_point()) {
      v = f->get();
    } else if (const auto* i = n.as_integer()) {
      v = static_cast<double>(i->get());
    } else {
      fail(line_of(n, line), fmt::format("\"{}\" must be a number", key));
    }
    if (!std::isfinite(v)) fail(line_of(n, line), fmt::format("\"{}\" must be finite", key));
    return v;
  }

  double positive(const toml::table& t, std::string_view key, int line) const {
    const double v = number(t, key, line);
    if (!(v > 0.0)) fail(key_line(t, key, line), fmt::format("\"{}\" must be > 0", key));
    return v;
  }

  std::int64_t integer(const toml::table& t, std::string_view key, int line, std::int64_t lo,
                       std::int64_t hi) const {
    const toml::node& n = need(t, key, line);
    const auto* i = n.as_integer();
    if (i == nullptr) fail(line_of(n, line), fmt::format("\"{}\" must be an integer", key));
    const std::int64_t v = i->get();
    if (v < lo || v > hi)
      fail(line_of(n, line), fmt::format("\"{}\" = {} is outside {} .. {}", key, v, lo, hi));
    return v;
  }

  std::string string(const toml::table& t, std::string_view key, int line) const {
    const toml::node& n = need(t, key, line);
    const auto* s = n.as_string();
    if (s == nullptr) fail(line_of(n, line), fmt::format("\"{}\" must be a string", key));
    return s->get();
  }

  /// An array of `count` finite numbers.
  template <typename Out>
  void numbers(const toml::table& t, std::string_view key, int line, int count, Out&& out) const {
    const toml::node& n = need(t, key, line);
    const auto* a = n.as_array();
    if (a == nullptr || static_cast<int>(a->size()) != count)
      fail(line_of(n, line), fmt::format("\"{}\" must be an array of {} numbers", key, count));
    for (int k = 0; k < count; ++k) {
      const toml::node* ep = a->get(static_cast<std::size_t>(k));
      if (ep == nullptr) fail(line_of(n, line), fmt::format("\"{}\" is too short", key));
      const toml::node& e = *ep;
      double v = 0.0;
      if (const auto* f = e.as_floating_point()) {
        v = f->get();
      } else if (const auto* i = e.as_integer()) {
        v = static_cast<double>(i->get());
      } else {
        fail(line_of(e, line), fmt::format("\"{}\"[{}] must be a number", key, k));
      }
      if (!std::isfinite(v)) fail(line_of(e, line), fmt::format("\"{}\"[{}] must be finite", key, k));
      out(k, v);
    }
  }

  Vec3 vec3(const toml::table& t, std::string_view key, int line) const {
    Vec3 v;
    numbers(t, key, line, 3, [&](int k, double x) { v[k] = x; });
    return v;
  }

  /// Exactly one of two keys with unit factors (e.g. "rate_deg_s" or "rate_rad_s"), in SI.
  double one_of(const toml::table& t, std::string_view a, double fa, std::string_view b,
                double fb, int line, std::string_view what) const {
    const bool ha = t.contains(a);
    const bool hb = t.contains(b);
    if (ha == hb)
      fail(line, fmt::format("give exactly one of \"{}\" or \"{}\" ({})", a, b, what));
    return ha ? number(t, a, line) * fa : number(t, b, line) * fb;
  }

  const toml::table* table(const toml::table& t, std::string_view key) const {
    const toml::node* n = t.get(key);
    if (n == nullptr) return nullptr;
    if (!n->is_table()) fail(line_of(*n, 1), fmt::format("\"{}\" must be a table", key));
    return n->as_table();
  }

  const toml::array* array_of_tables(const toml::table& t, std::string_view key) const {
    const toml::node* n = t.get(key);
    if (n == nullptr) return nullptr;
    if (!n->is_array_of_tables())
      fail(line_of(*n, 1), fmt::format("\"{}\" must be an array of tables ([[{}]])", key, key));
    return n->as_array();
  }

  const std::string& file() const noexcept { return file_; }

 private:
  std::string file_;
  CalibrationError::Kind kind_;
};

}  // namespace gyroless::calibration::detail
