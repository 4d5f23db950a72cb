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

}  // namespace gyroless::hil
