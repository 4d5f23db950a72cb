// `gyroless-hil compare`'s outputs: the Markdown report, the JSON summary and the terminal
// summary of a CompareResult, with the side-by-side section when a baseline is given.
#include "gyroless/hil/compare.hpp"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>

namespace gyroless::hil {

namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

/// "%.4g", or an en dash for a missing value.
std::string g4(double x) { return std::isnan(x) ? std::string("–") : fmt::format("{:.4g}", x); }
/// A share in per cent, "%.4g".
std::string pct(double fraction) {
  return std::isnan(fraction) ? std::string("–") : fmt::format("{:.4g} %", 100.0 * fraction);
}
std::string share(std::uint64_t n, std::uint64_t total) {
  return total ? pct(static_cast<double>(n) / static_cast<double>(total)) : std::string("–");
}

std::string span_text(double first, double last) {
  if (std::isnan(first)) return "–";
  return g4(first) + " … " + g4(last);
}

std::uint64_t usable_count(const CompareResult& r) { return r.axes[0].count; }

std::string json_number(double x) {
  if (!std::isfinite(x)) return "null";
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof buf, x);
  return std::string(buf, res.ptr);
}

std::string json_string(std::string_view s) {
  std::string out = "\"";
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += ch;
    } else if (c < 0x20) {
      out += fmt::format("\\u{:04x}", static_cast<unsigned>(c));
    } else {
      out += ch;
    }
  }
  out += '"';
  return out;
}

std::string json_input(const InputSummary& in) {
  return fmt::format("{{\"file\": {}, \"rows\": {}, \"bad_rows\": {}, \"t_first\": {}, "
                     "\"t_last\": {}}}",
                     json_string(in.name), in.rows, in.bad_rows, json_number(in.t_first),
                     json_number(in.t_last));
}

std::string json_out_of_span(const OutOfSpan& o) {
  return fmt::format("{{\"count\": {}, \"t_first\": {}, \"t_last\": {}}}", o.count,
                     json_number(o.t_first), json_number(o.t_last));
}

/// The side-by-side section of the report.
std::string side_by_side_report(const CompareResult& r, const SideBySide& side) {
  const CompareResult& b = side.baseline;
  std::string o = fmt::format("## Side by side: {} and {}\n\n", side.label, side.baseline_label);
  o += fmt::format("The same truth, two estimate streams: **{}** (`{}`, the rest of this report) "
                   "and **{}** (`{}`). Each is compared over its own usable estimates inside the "
                   "truth's span; *ratio* is RMS({}) / RMS({}), below 1 where {} is closer to "
                   "the truth.\n\n",
                   side.label, r.rates.name, side.baseline_label, b.rates.name, side.label,
                   side.baseline_label, side.label);
  o += fmt::format("| axis | unit | n ({0}) | n ({1}) | RMS ({0}) | RMS ({1}) | ratio | ≤ 1σ ({0}) "
                   "| ≤ 1σ ({1}) |\n",
                   side.label, side.baseline_label);
  o += "| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
  for (std::size_t i = 0; i < kAxes; ++i) {
    o += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} | {} |\n", kAxisNames[i],
                     kAxisUnits[i], r.axes[i].count, b.axes[i].count, g4(r.axes[i].rms()),
                     g4(b.axes[i].rms()), g4(side.ratio(r, i)), pct(r.axes[i].coverage(1)),
                     pct(b.axes[i].coverage(1)));
  }
  if (b.bad_rows() > 0)
    o += fmt::format("\n**{} bad row(s) of the baseline were skipped** (the log names each file "
                     "and line).\n",
                     b.bad_rows());
  o += '\n';
  return o;
}

}  // namespace

double SideBySide::ratio(const CompareResult& compared, std::size_t axis) const noexcept {
  const double a = compared.axes.at(axis).rms();
  const double b = baseline.axes.at(axis).rms();
  return std::isfinite(a) && std::isfinite(b) && b > 0.0 ? a / b : kNan;
}

std::string format_report(const CompareResult& r, std::span<const Threshold> thresholds,
                          std::span<const AcceptanceFailure> failures,
                          const ReportExtras* extras) {
  std::string o;
  o += fmt::format("# Rate estimates vs truth: `{}`\n\n", r.rates.name);
  o += "Written by `gyroless-hil compare` (docs/hil.md). Errors are estimate − truth, in the "
       "body frame.\n\n";
  o += "## Inputs\n\n| input | file | rows | bad rows | t (s) |\n| --- | --- | --- | --- | --- |\n";
  o += fmt::format("| truth | `{}` | {} | {} | {} |\n", r.truth.name, r.truth.rows,
                   r.truth.bad_rows, span_text(r.truth.t_first, r.truth.t_last));
  o += fmt::format("| estimates | `{}` | {} | {} | {} |\n\n", r.rates.name, r.rates.rows,
                   r.rates.bad_rows, span_text(r.rates.t_first, r.rates.t_last));
  o += fmt::format("Each estimate is compared with the truth at its own t, interpolated linearly "
                   "between the two truth rows around it. {} of {} estimates lie inside the "
                   "truth's time span",
                   r.matched, r.rates.rows);
  if (r.before.count + r.after.count == 0) {
    o += ".\n\n";
  } else {
    o += fmt::format("; excluded from every statistic: {} before it (t = {}) and {} after it "
                     "(t = {}).\n\n",
                     r.before.count, span_text(r.before.t_first, r.before.t_last), r.after.count,
                     span_text(r.after.t_first, r.after.t_last));
  }
  if (r.bad_rows() > 0)
    o += fmt::format("**{} bad input row(s) were skipped** ({} in the truth, {} in the "
                     "estimates; the log names each file and line). Every good row was used, "
                     "but the exit status is 65.\n\n",
                     r.bad_rows(), r.truth.bad_rows, r.rates.bad_rows);

  o += "## Estimates by quality\n\n| quality | rows | share |\n| --- | --- | --- |\n";
  static constexpr const char* kQualityNames[] = {"good (0)", "degraded (1)", "invalid (2)"};
  for (std::size_t q = 0; q < 3; ++q)
    o += fmt::format("| {} | {} | {} |\n", kQualityNames[q], r.quality[q],
                     share(r.quality[q], r.rates.rows));
  o += r.has_quality ? "\n" : "\nThe estimates have no `quality` column: rows with a value are "
                              "counted as good, rows with `nan` as invalid.\n";
  o += "Invalid estimates hold no value: they are counted here and excluded from the error "
       "statistics.\n\n";
  if (r.has_flags) {
    if (r.sensor_isolated.count == 0)
      o += "No estimate carries `sensor-isolated` (flag bit 11): every sensor of every "
           "contributing cluster was used.\n\n";
    else
      o += fmt::format("**{} estimates ({}) carry `sensor-isolated`** (flag bit 11, t = {}): "
                       "FDIR left a sensor of a contributing cluster out of them (the daemon's "
                       "log names the sensor, the reason and the time).\n\n",
                       r.sensor_isolated.count, share(r.sensor_isolated.count, r.rates.rows),
                       span_text(r.sensor_isolated.t_first, r.sensor_isolated.t_last));
  }

  o += fmt::format("## Error per axis\n\nOver the {} usable (good or degraded) estimates inside "
                   "the truth's span.\n\n",
                   usable_count(r));
  o += "| axis | unit | n | RMS | bias | mean \\|error\\| | max \\|error\\| | at t (s) | sign "
       "errors | ≤ 1σ | ≤ 2σ | ≤ 3σ |\n";
  o += "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
  for (std::size_t i = 0; i < kAxes; ++i) {
    const AxisStats& s = r.axes[i];
    o += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} | {} of {} | {} | {} | {} |\n",
                     kAxisNames[i], kAxisUnits[i], s.count, g4(s.rms()), g4(s.bias()),
                     g4(s.mae()), g4(s.max_abs), g4(s.max_abs_t), s.sign_errors, s.sign_checked,
                     pct(s.coverage(1)), pct(s.coverage(2)), pct(s.coverage(3)));
  }
  o += fmt::format("\n*Sign errors*: estimate and truth of opposite sign, counted over the rows "
                   "where the truth's sign is clear, |truth| > {} (\"of\" gives how many rows "
                   "that is).\n",
                   r.has_sigma ? fmt::format("max(3σ, {:.4g})", r.settings.sign_floor)
                               : fmt::format("{:.4g}", r.settings.sign_floor));
  o += r.has_sigma
           ? "*≤ kσ*: the share of estimates whose |error| is within k times their own σ (the "
             "`sigma_*` columns); a calibrated estimator gives about 68.3 %, 95.4 % and "
             "99.7 %.\n\n"
           : "*≤ kσ*: the estimates have no `sigma_*` columns, so there is no coverage.\n\n";

  if (extras != nullptr && extras->side_by_side) o += side_by_side_report(r, *extras->side_by_side);

  o += fmt::format("## RMS error per {:.4g} s window\n\n", r.settings.window_s);
  o += "| from t (s) | to t (s) | estimates | invalid |";
  for (std::size_t i = 0; i < kAxes; ++i)
    o += fmt::format(" {} ({}) |", kAxisNames[i], kAxisUnits[i]);
  o += "\n| --- | --- | --- | --- |";
  for (std::size_t i = 0; i < kAxes; ++i) o += " --- |";
  o += '\n';
  for (const WindowStats& w : r.windows) {
    const double from = static_cast<double>(w.index) * r.settings.window_s;
    const double to = static_cast<double>(w.index + 1) * r.settings.window_s;
    o += fmt::format("| {} | {} | {} | {} |", g4(from), g4(to), w.rows, w.invalid);
    for (std::size_t i = 0; i < kAxes; ++i) o += " " + g4(w.rms(i)) + " |";
    o += '\n';
  }
  if (r.windows.empty()) o += "| – | – | 0 | 0 | – | – | – | – | – | – |\n";
  o += "\nOnly windows that hold an estimate are listed.\n\n";

  if (extras != nullptr && !extras->bus.empty()) {
    o += "## Bus and daemon\n\n| what | value |\n| --- | --- |\n";
    for (const auto& [k, v] : extras->bus) o += fmt::format("| {} | {} |\n", k, v);
    o += '\n';
    for (const std::string& n : extras->notes) o += n + "\n\n";
  }
  if (extras != nullptr && !extras->latency.empty()) {
    o += "## Latency\n\n| what | value |\n| --- | --- |\n";
    for (const auto& [k, v] : extras->latency) o += fmt::format("| {} | {} |\n", k, v);
    o += '\n';
  }
  if (extras != nullptr && !extras->plots.empty()) {
    o += "## Plots\n\n";
    for (const auto& [title, path] : extras->plots)
      o += fmt::format("- [{}]({})\n", title, path);
    o += '\n';
  }

  o += "## Acceptance\n\n";
  if (thresholds.empty()) {
    o += "No thresholds were given (`--max-rms`).\n";
  } else {
    o += "| axis | RMS | limit | result |\n| --- | --- | --- | --- |\n";
    for (const Threshold& t : thresholds) {
      const bool failed = std::any_of(failures.begin(), failures.end(),
                                      [&](const AcceptanceFailure& f) { return f.axis == t.axis; });
      o += fmt::format("| {} | {} {} | {} {} | {} |\n", kAxisNames[t.axis],
                       g4(r.axes[t.axis].rms()), kAxisUnits[t.axis], g4(t.max_rms),
                       kAxisUnits[t.axis], failed ? "**FAIL**" : "pass");
    }
    o += failures.empty() ? "\n**Passed**: every RMS is within its limit.\n"
                          : fmt::format("\n**Failed**: {} of {} limits exceeded.\n",
                                        failures.size(), thresholds.size());
  }
  return o;
}

std::string format_json(const CompareResult& r, std::span<const Threshold> thresholds,
                        std::span<const AcceptanceFailure> failures, const SideBySide* side) {
  std::string o = "{\n  \"format\": \"gyroless-compare 1\",\n";
  o += "  \"truth\": " + json_input(r.truth) + ",\n";
  o += "  \"rates\": " + json_input(r.rates) + ",\n";
  o += fmt::format("  \"settings\": {{\"window_s\": {}, \"sign_floor\": {}, "
                   "\"time_tolerance_s\": {}}},\n",
                   json_number(r.settings.window_s), json_number(r.settings.sign_floor),
                   json_number(r.settings.time_tolerance_s));
  o += fmt::format("  \"has_sigma\": {},\n  \"has_quality\": {},\n", r.has_sigma, r.has_quality);
  o += fmt::format("  \"quality\": {{\"good\": {}, \"degraded\": {}, \"invalid\": {}}},\n",
                   r.quality[0], r.quality[1], r.quality[2]);
  o += "  \"sensor_isolated\": " +
       (r.has_flags ? json_out_of_span(r.sensor_isolated) : std::string("null")) + ",\n";
  o += fmt::format("  \"matched\": {},\n  \"usable\": {},\n", r.matched, usable_count(r));
  o += "  \"before_truth\": " + json_out_of_span(r.before) + ",\n";
  o += "  \"after_truth\": " + json_out_of_span(r.after) + ",\n";
  o += "  \"axes\": {\n";
  for (std::size_t i = 0; i < kAxes; ++i) {
    const AxisStats& s = r.axes[i];
    std::string coverage = "null";
    if (s.sigma_count > 0)
      coverage = fmt::format("{{\"count\": {}, \"1sigma\": {}, \"2sigma\": {}, \"3sigma\": {}}}",
                             s.sigma_count, json_number(s.coverage(1)),
                             json_number(s.coverage(2)), json_number(s.coverage(3)));
    o += fmt::format("    {}: {{\"unit\": {}, \"count\": {}, \"rms\": {}, \"bias\": {}, "
                     "\"mean_abs\": {}, \"max_abs\": {}, \"max_abs_t\": {}, \"sign_checked\": {}, "
                     "\"sign_errors\": {}, \"coverage\": {}}}{}\n",
                     json_string(kAxisNames[i]), json_string(kAxisUnits[i]), s.count,
                     json_number(s.rms()), json_number(s.bias()), json_number(s.mae()),
                     json_number(s.max_abs), json_number(s.max_abs_t), s.sign_checked,
                     s.sign_errors, coverage, i + 1 < kAxes ? "," : "");
  }
  o += "  },\n  \"windows\": [";
  for (std::size_t k = 0; k < r.windows.size(); ++k) {
    const WindowStats& w = r.windows[k];
    o += fmt::format("{}\n    {{\"t_from\": {}, \"t_to\": {}, \"rows\": {}, \"invalid\": {}, "
                     "\"rms\": {{",
                     k ? "," : "", json_number(static_cast<double>(w.index) * r.settings.window_s),
                     json_number(static_cast<double>(w.index + 1) * r.settings.window_s), w.rows,
                     w.invalid);
    for (std::size_t i = 0; i < kAxes; ++i)
      o += fmt::format("{}{}: {}", i ? ", " : "", json_string(kAxisNames[i]),
                       json_number(w.rms(i)));
    o += "}}";
  }
  o += r.windows.empty() ? "],\n" : "\n  ],\n";
  if (side != nullptr) {
    const CompareResult& b = side->baseline;
    o += fmt::format("  \"baseline\": {{\"label\": {}, \"compared_label\": {}, \"input\": {}, "
                     "\"usable\": {}, \"axes\": {{",
                     json_string(side->baseline_label), json_string(side->label),
                     json_input(b.rates), usable_count(b));
    for (std::size_t i = 0; i < kAxes; ++i)
      o += fmt::format("{}{}: {{\"count\": {}, \"rms\": {}, \"ratio\": {}}}", i ? ", " : "",
                       json_string(kAxisNames[i]), b.axes[i].count, json_number(b.axes[i].rms()),
                       json_number(side->ratio(r, i)));
    o += "}},\n";
  }
  o += "  \"acceptance\": {\"thresholds\": {";
  for (std::size_t k = 0; k < thresholds.size(); ++k)
    o += fmt::format("{}{}: {}", k ? ", " : "", json_string(kAxisNames[thresholds[k].axis]),
                     json_number(thresholds[k].max_rms));
  o += "}, \"failures\": [";
  for (std::size_t k = 0; k < failures.size(); ++k)
    o += fmt::format("{}{{\"axis\": {}, \"rms\": {}, \"max_rms\": {}}}", k ? ", " : "",
                     json_string(kAxisNames[failures[k].axis]), json_number(failures[k].rms),
                     json_number(failures[k].max_rms));
  o += fmt::format("], \"passed\": {}}},\n", failures.empty());
  o += fmt::format("  \"exit_code\": {}\n}}\n", compare_exit_code(r, failures));
  return o;
}

std::string format_summary(const CompareResult& r, std::span<const Threshold> thresholds,
                           std::span<const AcceptanceFailure> failures, const SideBySide* side) {
  std::string o = fmt::format(
      "compare: {} vs {}: {} estimates (good {}, degraded {}, invalid {}{}), {} inside the "
      "truth's span, {} outside; {} bad input rows\n",
      r.rates.name, r.truth.name, r.rates.rows, r.quality[0], r.quality[1], r.quality[2],
      r.has_flags ? fmt::format("; {} sensor-isolated", r.sensor_isolated.count) : std::string(),
      r.matched, r.before.count + r.after.count, r.bad_rows());
  o += fmt::format("{:<5} {:<8} {:>7} {:>10} {:>10} {:>10} {:>12} {:>7} {:>7} {:>7}\n", "axis",
                   "unit", "n", "RMS", "bias", "max|err|", "sign err", "1σ %", "2σ %", "3σ %");
  const auto pc = [](double f) {
    return std::isnan(f) ? std::string("-") : fmt::format("{:.4g}", 100.0 * f);
  };
  const auto g = [](double x) {
    return std::isnan(x) ? std::string("-") : fmt::format("{:.4g}", x);
  };
  for (std::size_t i = 0; i < kAxes; ++i) {
    const AxisStats& s = r.axes[i];
    // Plain ASCII units: the columns line up in any terminal.
    o += fmt::format("{:<5} {:<8} {:>7} {:>10} {:>10} {:>10} {:>12} {:>7} {:>7} {:>7}\n",
                     kAxisNames[i], i < 3 ? "rad/s" : "rad/s^2", s.count, g(s.rms()),
                     g(s.bias()), g(s.max_abs),
                     fmt::format("{}/{}", s.sign_errors, s.sign_checked), pc(s.coverage(1)),
                     pc(s.coverage(2)), pc(s.coverage(3)));
  }
  if (side != nullptr) {
    o += fmt::format("side by side: RMS of {} / RMS of {} ({}):\n", side->label,
                     side->baseline_label, side->baseline.rates.name);
    for (std::size_t i = 0; i < kAxes; ++i)
      o += fmt::format("{:<5} {:<8} {:>10} / {:>10} = {}\n", kAxisNames[i],
                       i < 3 ? "rad/s" : "rad/s^2", g(r.axes[i].rms()),
                       g(side->baseline.axes[i].rms()), g(side->ratio(r, i)));
  }
  if (!thresholds.empty()) {
    if (failures.empty()) {
      o += "acceptance: passed (";
      for (std::size_t k = 0; k < thresholds.size(); ++k)
        o += fmt::format("{}{} RMS <= {:.4g}", k ? ", " : "", kAxisNames[thresholds[k].axis],
                         thresholds[k].max_rms);
      o += ")\n";
    } else {
      for (const AcceptanceFailure& f : failures)
        o += fmt::format("acceptance: FAILED: {} RMS {} {} > limit {:.4g}\n", kAxisNames[f.axis],
                         std::isnan(f.rms) ? std::string("(no usable estimate)") : g(f.rms),
                         f.axis < 3 ? "rad/s" : "rad/s^2", f.max_rms);
    }
  }
  if (r.bad_rows() > 0)
    o += fmt::format("input: {} bad row(s) skipped (see the log)\n", r.bad_rows());
  return o;
}

}  // namespace gyroless::hil
