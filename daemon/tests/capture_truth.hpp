// The simulation's truth.csv for gyrolessd_capture_check: rows by their time in µs (modulo
// 2^32, as the output frames carry it), interpolated linearly between rows, and the true roll
// angle: the exact integral of that piecewise-linear p.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <sstream>
#include <string>

namespace capture {

class Truth {
 public:
  /// Reads t,p,q,r,pdot,qdot,rdot rows (header first); exits 2 when the file cannot be read.
  explicit Truth(const std::string& path) {
    std::ifstream in(path);
    if (!in) {
      std::fprintf(stderr, "capture_check: cannot open %s\n", path.c_str());
      std::exit(2);
    }
    std::string line;
    std::getline(in, line);  // header t,p,q,r,pdot,qdot,rdot
    while (std::getline(in, line)) {
      std::array<double, 7> v{};
      std::istringstream ls(line);
      std::string field;
      std::size_t n = 0;
      while (n < 7 && std::getline(ls, field, ',')) v[n++] = std::strtod(field.c_str(), nullptr);
      if (n != 7) continue;
      const auto us = static_cast<std::uint64_t>(std::llround(v[0] * 1e6));
      rows_[static_cast<std::uint32_t>(us & 0xFFFFFFFFu)].v = {v[1], v[2], v[3], v[4], v[5], v[6]};
    }
    // Cumulative integral of p over the rows (trapezoids: exact for piecewise-linear p).
    double sum = 0.0;
    for (auto it = rows_.begin(); it != rows_.end(); ++it) {
      if (it != rows_.begin()) {
        const auto lo = std::prev(it);
        sum += 0.5 * (lo->second.v[0] + it->second.v[0]) * (it->first - lo->first) * 1e-6;
      }
      it->second.roll = sum;
    }
  }

  /// p q r p' q' r' at a time: the row at that microsecond, else linear between its
  /// neighbours; nothing outside the rows.
  std::optional<std::array<double, 6>> at(std::uint32_t us) const {
    const auto b = bracket(us);
    if (!b) return std::nullopt;
    std::array<double, 6> x{};
    for (std::size_t k = 0; k < 6; ++k) x[k] = b->lo.v[k] + b->f * (b->hi.v[k] - b->lo.v[k]);
    return x;
  }

  /// ∫ p dt from the first row to `us` (linear p between rows); nothing outside the rows.
  std::optional<double> roll_at(std::uint32_t us) const {
    const auto b = bracket(us);
    if (!b) return std::nullopt;
    const double tau = b->f * b->span_s;
    const double p0 = b->lo.v[0], p1 = b->hi.v[0];
    return b->lo.roll + p0 * tau + (p1 - p0) * b->f * tau / 2.0;
  }

 private:
  struct Row {
    std::array<double, 6> v{};
    double roll{0.0};  // ∫ p dt from the first row
  };
  struct Bracket {
    const Row& lo;
    const Row& hi;
    double f;       // (us - lo) / (hi - lo), 0 at a row
    double span_s;  // hi - lo, s
  };
  /// The rows around `us` (the row itself twice at a row's microsecond).
  std::optional<Bracket> bracket(std::uint32_t us) const {
    const auto it = rows_.lower_bound(us);
    if (it == rows_.end()) return std::nullopt;
    if (it->first == us) return Bracket{it->second, it->second, 0.0, 0.0};
    if (it == rows_.begin()) return std::nullopt;
    const auto lo = std::prev(it);
    const double span = static_cast<double>(it->first - lo->first);
    return Bracket{lo->second, it->second, static_cast<double>(us - lo->first) / span, span * 1e-6};
  }

  std::map<std::uint32_t, Row> rows_;
};

}  // namespace capture
