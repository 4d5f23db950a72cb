#include "gyroless/hil/compare.hpp"

#include "gyroless/hil/csv_table.hpp"

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <system_error>

namespace gyroless::hil {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

// truth.csv: t,p,q,r,pdot,qdot,rdot, all finite.
constexpr ColumnSpec kTruthColumns[] = {
    {"t", ColumnKind::kFinite},    {"p", ColumnKind::kFinite},    {"q", ColumnKind::kFinite},
    {"r", ColumnKind::kFinite},    {"pdot", ColumnKind::kFinite}, {"qdot", ColumnKind::kFinite},
    {"rdot", ColumnKind::kFinite}};
// RATES.csv: the same seven columns (invalid rows hold nan), then optional named columns.
constexpr ColumnSpec kRatesRequired[] = {
    {"t", ColumnKind::kFinite},         {"p", ColumnKind::kNumberOrNan},
    {"q", ColumnKind::kNumberOrNan},    {"r", ColumnKind::kNumberOrNan},
    {"pdot", ColumnKind::kNumberOrNan}, {"qdot", ColumnKind::kNumberOrNan},
    {"rdot", ColumnKind::kNumberOrNan}};
constexpr ColumnSpec kRatesOptional[] = {
    {"sigma_p", ColumnKind::kNumberOrNan},    {"sigma_q", ColumnKind::kNumberOrNan},
    {"sigma_r", ColumnKind::kNumberOrNan},    {"sigma_pdot", ColumnKind::kNumberOrNan},
    {"sigma_qdot", ColumnKind::kNumberOrNan}, {"sigma_rdot", ColumnKind::kNumberOrNan},
    {"clusters", ColumnKind::kCount},         {"quality", ColumnKind::kCount},
    {"flags", ColumnKind::kCount}};
constexpr std::size_t kRequired = 1 + kAxes;
constexpr std::size_t kSigma0 = kRequired;                // values[7..12]: sigma_*
constexpr std::size_t kQualityOpt = 7;                    // index in kRatesOptional
constexpr std::size_t kQuality = kRequired + kQualityOpt;  // values[14]
constexpr std::size_t kFlagsOpt = 8;
constexpr std::size_t kFlags = kRequired + kFlagsOpt;      // values[15]
constexpr std::uint64_t kFlagSensorIsolated = 1u << 11;    // docs/conventions.md
constexpr std::size_t kRatesValues = kRequired + std::size(kRatesOptional);

using TruthRow = std::array<double, kRequired>;

}  // namespace

std::optional<std::size_t> axis_index(std::string_view name) noexcept {
  for (std::size_t i = 0; i < kAxes; ++i)
    if (kAxisNames[i] == name) return i;
  return std::nullopt;
}

// ---- statistics ------------------------------------------------------------------------------

void AxisStats::add(double estimate, double truth, double sigma, double t,
                    double sign_floor) noexcept {
  const double e = estimate - truth;
  const double a = std::abs(e);
  ++count;
  sum += e;
  sum_sq += e * e;
  sum_abs += a;
  if (count == 1 || a > max_abs) {
    max_abs = a;
    max_abs_t = t;
  }
  // Is the truth's sign clear? An infinite sigma says the estimate knows nothing: not checked.
  const double threshold = std::isnan(sigma) ? sign_floor : std::max(sign_floor, 3.0 * sigma);
  if (std::abs(truth) > threshold) {
    ++sign_checked;
    if ((estimate < 0.0 && truth > 0.0) || (estimate > 0.0 && truth < 0.0)) ++sign_errors;
  }
  if (std::isfinite(sigma) && sigma >= 0.0) {
    ++sigma_count;
    for (int k = 1; k <= 3; ++k)
      if (a <= k * sigma) ++within[static_cast<std::size_t>(k - 1)];
  }
}

double AxisStats::rms() const noexcept {
  return count ? std::sqrt(sum_sq / static_cast<double>(count)) : kNan;
}
double AxisStats::bias() const noexcept {
  return count ? sum / static_cast<double>(count) : kNan;
}
double AxisStats::mae() const noexcept {
  return count ? sum_abs / static_cast<double>(count) : kNan;
}
double AxisStats::coverage(int k) const noexcept {
  if (sigma_count == 0 || k < 1 || k > 3) return kNan;
  return static_cast<double>(within[static_cast<std::size_t>(k - 1)]) /
         static_cast<double>(sigma_count);
}

double WindowStats::rms(std::size_t axis) const noexcept {
  return count && axis < kAxes ? std::sqrt(sum_sq[axis] / static_cast<double>(count)) : kNan;
}

// ---- matching --------------------------------------------------------------------------------

CompareResult compare_streams(std::istream& truth, std::string truth_name, std::istream& rates,
                              std::string rates_name, const CompareSettings& settings,
                              const CompareMessageSink& on_error, const MatchSink& on_match) {
  CompareResult r;
  r.settings = settings;
  r.truth.name = truth_name;
  r.rates.name = rates_name;
  const auto report = [&](const std::string& m) {
    if (on_error) on_error(m);
  };
  const auto fail = [&](const CsvTableReader& reader, const std::string& m) {
    r.fatal = true;
    r.read_error = reader.read_failed();
    r.fatal_error = m;
    report(m);
  };

  CsvTableReader tr(truth, std::move(truth_name), kTruthColumns, {}, TimeOrder::kIncreasing);
  CsvTableReader rr(rates, std::move(rates_name), kRatesRequired, kRatesOptional,
                    TimeOrder::kNonDecreasing);
  // A row that claims to be usable must hold an estimate.
  rr.set_row_check([&rr](std::span<const double> v) -> std::string {
    const bool has_quality = rr.has_optional(kQualityOpt);
    const double q = v[kQuality];
    if (has_quality && q > 2.0)
      return fmt::format("column quality: expected 0 (good), 1 (degraded) or 2 (invalid), "
                         "got {}",
                         q);
    if (!has_quality || q == 2.0) return {};
    for (std::size_t i = 0; i < kAxes; ++i)
      if (!std::isfinite(v[1 + i]))
        return fmt::format("column {}: {} in a row of quality {} (only invalid rows, quality "
                           "2, may lack a value)",
                           kAxisNames[i], v[1 + i], q);
    return {};
  });

  // The two good truth rows around the current estimate: a.t < b.t; b is the latest read.
  std::optional<TruthRow> a, b;
  bool truth_done = false;
  std::string error;
  const auto pull_truth = [&]() {
    TruthRow v{};
    for (;;) {
      switch (tr.next(v, error)) {
        case CsvTableReader::Status::kRow:
          a = b;
          b = v;
          if (std::isnan(r.truth.t_first)) r.truth.t_first = v[0];
          r.truth.t_last = v[0];
          return;
        case CsvTableReader::Status::kBadRow: report(error); continue;
        case CsvTableReader::Status::kFatal:
          truth_done = true;
          fail(tr, error);
          return;
        case CsvTableReader::Status::kEnd: truth_done = true; return;
      }
    }
  };
  pull_truth();  // the header and the first row
  if (r.fatal) return r;

  const double tol = settings.time_tolerance_s;
  const double width = settings.window_s;
  std::array<double, kRatesValues> v{};
  bool first = true;
  const auto note_columns = [&] {  // after the header
    r.has_sigma = true;
    for (std::size_t i = 0; i < kAxes; ++i) r.has_sigma = r.has_sigma && rr.has_optional(i);
    r.has_quality = rr.has_optional(kQualityOpt);
    r.has_flags = rr.has_optional(kFlagsOpt);
  };
  for (bool more = true; more;) {
    switch (rr.next(v, error)) {
      case CsvTableReader::Status::kBadRow: report(error); continue;
      case CsvTableReader::Status::kFatal: fail(rr, error); return r;
      case CsvTableReader::Status::kEnd: more = false; continue;
      case CsvTableReader::Status::kRow: break;
    }
    if (first) {
      first = false;
      note_columns();
    }
    const double te = v[0];
    if (std::isnan(r.rates.t_first)) r.rates.t_first = te;
    r.rates.t_last = te;
    bool usable = true;
    for (std::size_t i = 0; i < kAxes; ++i) usable = usable && std::isfinite(v[1 + i]);
    const auto quality = r.has_quality ? static_cast<std::size_t>(v[kQuality]) : (usable ? 0u : 2u);
    usable = quality < 2;
    ++r.quality[quality];
    if (r.has_flags && (static_cast<std::uint64_t>(v[kFlags]) & kFlagSensorIsolated) != 0) {
      if (r.sensor_isolated.count++ == 0) r.sensor_isolated.t_first = te;
      r.sensor_isolated.t_last = te;
    }

    // Advance the truth until it reaches te (or ends).
    while (!truth_done && (!b || (*b)[0] < te)) pull_truth();
    if (r.fatal) return r;
    // The truth at te.
    TruthRow at{};
    OutOfSpan* outside = nullptr;
    if (!b) {
      outside = &r.after;  // no truth at all
    } else if (te > (*b)[0]) {  // the truth has ended before te
      if (te - (*b)[0] <= tol)
        at = *b;
      else
        outside = &r.after;
    } else if ((*b)[0] - te <= tol) {
      at = *b;
    } else if (!a) {  // b is the truth's first row
      outside = &r.before;
    } else if (te - (*a)[0] <= tol) {
      at = *a;
    } else {
      const double f = (te - (*a)[0]) / ((*b)[0] - (*a)[0]);
      at[0] = te;
      for (std::size_t i = 1; i < kRequired; ++i) at[i] = (*a)[i] + ((*b)[i] - (*a)[i]) * f;
    }
    if (outside) {
      if (outside->count++ == 0) outside->t_first = te;
      outside->t_last = te;
      continue;
    }
    ++r.matched;
    if (on_match)
      on_match(te, std::span<const double>(v.data() + 1, kAxes),
               std::span<const double>(at.data() + 1, kAxes), usable);

    // Its window: [k width, (k+1) width), with a boundary within tol counting as reached.
    constexpr double kMaxIndex = 4.0e18;  // keeps the conversion defined for absurd times
    auto k = static_cast<std::int64_t>(std::clamp(std::floor(te / width), -kMaxIndex, kMaxIndex));
    if (static_cast<double>(k + 1) * width - te <= tol) ++k;
    if (r.windows.empty() || r.windows.back().index != k) r.windows.push_back(WindowStats{k});
    WindowStats& w = r.windows.back();
    ++w.rows;
    if (!usable) {
      ++w.invalid;
      continue;
    }
    ++w.count;
    for (std::size_t i = 0; i < kAxes; ++i) {
      const double est = v[1 + i];
      const double sigma = r.has_sigma ? v[kSigma0 + i] : kNan;
      r.axes[i].add(est, at[1 + i], sigma, te, settings.sign_floor);
      const double e = est - at[1 + i];
      w.sum_sq[i] += e * e;
    }
  }
  note_columns();  // also for a RATES.csv with a header only
  // Read (and check) the rest of the truth.
  while (!truth_done) pull_truth();
  r.truth.rows = tr.good_rows();
  r.truth.bad_rows = tr.bad_rows();
  r.rates.rows = rr.good_rows();
  r.rates.bad_rows = rr.bad_rows();
  return r;
}

// ---- acceptance ------------------------------------------------------------------------------

std::optional<std::vector<Threshold>> parse_thresholds(std::string_view spec, std::string* error) {
  const auto bad = [&](std::string why) -> std::optional<std::vector<Threshold>> {
    if (error) *error = std::move(why);
    return std::nullopt;
  };
  std::vector<Threshold> out;
  if (spec.empty()) return bad("empty list (expected axis=value,..., e.g. p=0.5,q=0.3)");
  std::string_view rest = spec;
  for (;;) {
    const std::size_t comma = rest.find(',');
    const std::string_view item = rest.substr(0, comma);
    const std::size_t eq = item.find('=');
    if (eq == std::string_view::npos)
      return bad("'" + std::string(item) + "' is not axis=value");
    const std::string_view name = item.substr(0, eq);
    const std::string_view value = item.substr(eq + 1);
    const auto axis = axis_index(name);
    if (!axis)
      return bad("unknown axis '" + std::string(name) + "' (expected p, q, r, pdot, qdot, rdot)");
    double x = 0.0;
    const auto [ptr, ec] = std::from_chars(value.data(), value.data() + value.size(), x);
    if (value.empty() || ec != std::errc{} || ptr != value.data() + value.size() ||
        !std::isfinite(x) || x < 0.0)
      return bad("'" + std::string(value) + "' for " + std::string(name) +
                 " is not a number >= 0");
    for (const Threshold& t : out)
      if (t.axis == *axis) return bad("axis '" + std::string(name) + "' given twice");
    out.push_back({*axis, x});
    if (comma == std::string_view::npos) break;
    rest.remove_prefix(comma + 1);
  }
  return out;
}

std::vector<AcceptanceFailure> check_acceptance(const CompareResult& result,
                                                std::span<const Threshold> thresholds) {
  std::vector<AcceptanceFailure> out;
  for (const Threshold& t : thresholds) {
    const double rms = result.axes.at(t.axis).rms();
    if (!(rms <= t.max_rms)) out.push_back({t.axis, rms, t.max_rms});  // NaN fails too
  }
  return out;
}

int compare_exit_code(const CompareResult& result,
                      std::span<const AcceptanceFailure> failures) noexcept {
  if (result.read_error) return kExitIo;
  if (result.fatal || result.bad_rows() > 0) return kExitDataErr;
  if (!failures.empty()) return kExitAcceptance;
  return kExitOk;
}

// ---- formatting ------------------------------------------------------------------------------

namespace {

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

}  // namespace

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
                        std::span<const AcceptanceFailure> failures) {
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
                           std::span<const AcceptanceFailure> failures) {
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
