// gyrolessd_capture_check: decodes the output frames of a live gyrolessd captured with
// `candump -L` and checks them (the HIL tests of docs/daemon.md):
//   * against truth.csv: every usable rate-state estimate of a complete sample set must lie
//     within K of its own sigmas of the true p q r p' q' r' for at least MIN_COVERAGE of the
//     estimates (the estimator's stated accuracy; K = 3 by default);
//   * against a reference output log (gyrolessd --replay samples.log --output ref.log), if
//     given: every complete live estimate whose sample time is in the reference must agree
//     with it within REF_TOL sigma (same pipeline, same samples);
//   * counts: --min-estimates, --min-degraded / --max-degraded, --expect-stopping (the last
//     health frame says "stopping"), and that rate-state counters never skip or repeat
//     (--allow-gaps to permit lost frames), --expect-fused FROM:TO:N (every estimate with a
//     sample time in [FROM, TO) s fused exactly N clusters; repeatable);
//   * --expect-roll (the forward filter): from the first estimate flagged filter-reset on,
//     every rate-state frame is followed by its roll-state frame (same counter and time) and
//     none comes before; the roll angle lies within K of its sigma of the true ∫ p dt since
//     that estimate for MIN_COVERAGE of the complete estimates, and its wrapped field agrees.
// Truth rows are matched at the estimate's microsecond, or interpolated linearly between the
// neighbouring rows (capture_truth.hpp). Prints one summary line; exit 0 when every check passes, 1 when one fails, 2 on bad usage
// or unreadable input. Optionally writes the estimates as RATES.csv (--rates-out).
#include "capture_truth.hpp"
#include "gyroless/can/candump.hpp"
#include "gyroless/can/ids.hpp"
#include "gyroless/can/output.hpp"

#include <CLI/CLI.hpp>

#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <system_error>
#include <variant>
#include <vector>

namespace {

using gyroless::can::RateState;
using gyroless::can::RollState;

struct Args {
  std::string capture, truth, reference, rates_out;
  int node = 1;
  double k = 3.0;
  double min_coverage = 0.95;
  double ref_tol = 0.01;
  long min_estimates = 1;
  long min_degraded = 0;
  long max_degraded = -1;
  bool expect_stopping = false;
  bool allow_gaps = false;
  bool expect_roll = false;
  struct Fused {
    double from, to;
    int clusters;
  };
  std::vector<Fused> fused;  // --expect-fused FROM:TO:N
};

/// One --expect-fused value FROM_S:TO_S:N into f: an empty string when it is well formed,
/// else what is wrong with it, naming the value (CLI11 prefixes the option name).
std::string parse_fused(const std::string& text, Args::Fused& f) {
  const std::string bad = "value " + text + ": ";
  std::array<std::string, 3> field;
  std::size_t n = 0, start = 0;
  for (;;) {
    const std::size_t colon = text.find(':', start);
    if (n == field.size()) return bad + "wants FROM_S:TO_S:N (three fields separated by ':')";
    field[n++] = text.substr(start, colon == std::string::npos ? colon : colon - start);
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  if (n != field.size()) return bad + "wants FROM_S:TO_S:N (three fields separated by ':')";
  const auto number = [](const std::string& x, auto& v) {
    const char* end = x.data() + x.size();
    const auto r = std::from_chars(x.data(), end, v);
    return !x.empty() && r.ec == std::errc() && r.ptr == end;
  };
  if (!number(field[0], f.from) || !number(field[1], f.to) || !std::isfinite(f.from) ||
      !std::isfinite(f.to)) {
    return bad + "FROM_S and TO_S must be numbers of seconds";
  }
  if (f.from < 0.0 || f.to <= f.from) return bad + "needs 0 <= FROM_S < TO_S";
  if (!number(field[2], f.clusters) || f.clusters < 0 || f.clusters > 255) {
    return bad + "N must be an integer count of clusters, 0..255";
  }
  return {};
}

/// Finite numbers in [lo, hi], or (lo, hi] when lo_open, with a readable message (CLI11's
/// PositiveNumber and NonNegativeNumber print their upper bound, 1.8e308, in full, and its
/// Range lets nan through).
CLI::Validator number_in(double lo, double hi, bool lo_open, const std::string& what) {
  return CLI::Validator(
      [=](std::string& v) {
        double x = 0.0;
        const bool ok = CLI::detail::lexical_cast(v, x) && std::isfinite(x) &&
                        (lo_open ? x > lo : x >= lo) && x <= hi;
        return ok ? std::string{} : "value " + v + " is not " + what;
      },
      "");
}

/// The command line as Args or, when there is nothing to run, the exit status: 0 after
/// --help, 2 after a usage error (CLI11's message printed to stderr).
std::variant<Args, int> parse(int argc, char** argv) {
  constexpr double kMax = std::numeric_limits<double>::max();
  Args a;
  CLI::App app{"gyrolessd_capture_check: decodes the rate-state and health frames of a live "
               "gyrolessd captured with `candump -L` and checks them against truth.csv, "
               "optionally against a reference output log, and the counts below "
               "(docs/daemon.md, \"Tests\"). Prints one summary line.",
               "gyrolessd_capture_check"};
  app.footer("Exit status: 0 when every check passes, 1 when one fails, 2 on bad usage or "
             "unreadable input.");
  app.add_option("--capture", a.capture, "The captured output frames (candump -L log)")
      ->required()
      ->check(CLI::ExistingFile)
      ->type_name("LOG");
  app.add_option("--truth", a.truth, "The simulation's truth.csv (t,p,q,r,pdot,qdot,rdot)")
      ->required()
      ->check(CLI::ExistingFile)
      ->type_name("truth.csv");
  app.add_option("--reference", a.reference,
                 "Reference output log (gyrolessd --replay ... --output REF.log): every "
                 "complete live estimate at a sample time found there must agree within "
                 "--ref-tol sigma, and at least one must be found")
      ->check(CLI::ExistingFile)
      ->type_name("REF.log");
  app.add_option("--node-id", a.node,
                 "The daemon's node id (1..255), whose rate-state and health frames are decoded")
      ->check(CLI::Range(1, 255).description(""))
      ->capture_default_str()
      ->type_name("N");
  app.add_option("--k", a.k,
                 "An estimate is within the truth when |estimate - truth| <= K of its own "
                 "sigma (> 0)")
      ->check(number_in(0.0, kMax, true, "a number > 0"))
      ->capture_default_str()
      ->type_name("K");
  app.add_option("--min-coverage", a.min_coverage,
                 "Fraction of the complete estimates per axis that must be within K sigma "
                 "(0..1)")
      ->check(number_in(0.0, 1.0, false, "a fraction in [0, 1]"))
      ->capture_default_str()
      ->type_name("F");
  app.add_option("--ref-tol", a.ref_tol,
                 "Largest allowed live vs reference difference, in sigmas (> 0; with "
                 "--reference)")
      ->check(number_in(0.0, kMax, true, "a number > 0"))
      ->capture_default_str()
      ->type_name("SIGMAS");
  app.add_option("--min-estimates", a.min_estimates, "Fewest rate-state frames expected (>= 0)")
      ->check(number_in(0.0, kMax, false, "a count >= 0"))
      ->capture_default_str()
      ->type_name("N");
  app.add_option("--min-degraded", a.min_degraded, "Fewest degraded estimates expected (>= 0)")
      ->check(number_in(0.0, kMax, false, "a count >= 0"))
      ->capture_default_str()
      ->type_name("N");
  app.add_option("--max-degraded", a.max_degraded,
                 "Most degraded estimates allowed (>= -1; -1: no limit)")
      ->check(number_in(-1.0, kMax, false, "a count >= -1"))
      ->capture_default_str()
      ->type_name("N");
  app.add_flag("--expect-stopping", a.expect_stopping,
               "The last health frame must say \"stopping\"");
  app.add_flag("--allow-gaps", a.allow_gaps,
               "Allow the rate-state counter to skip or repeat (lost frames)");
  std::vector<std::string> fused;
  app.add_option("--expect-fused", fused,
                 "Every estimate with a sample time in [FROM_S, TO_S) s must have fused "
                 "exactly N clusters; repeatable")
      ->check(CLI::Validator(
          [](std::string& v) {
            Args::Fused f{};
            return parse_fused(v, f);
          },
          ""))
      ->expected(1)
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
      ->type_name("FROM_S:TO_S:N");
  app.add_flag("--expect-roll", a.expect_roll,
               "The forward filter runs from its first filter-reset estimate on: check the "
               "roll-state frames (pairing, within K sigma of the true roll angle)");
  app.add_option("--rates-out", a.rates_out, "Also write the decoded estimates as RATES.csv")
      ->type_name("RATES.csv");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;  // prints the help or the error
  }
  for (const std::string& v : fused) {
    Args::Fused f{};
    (void)parse_fused(v, f);  // validated above
    a.fused.push_back(f);
  }
  return a;
}

struct Decoded {
  std::vector<RateState> rates;
  std::vector<std::optional<RollState>> roll;  // the roll-state frame after rates[i], if any
  long unpaired_roll = 0;                       // roll-state frames after no matching rate state
  std::vector<gyroless::can::Health> health;
  long bad_lines = 0, bad_frames = 0, other = 0;
};

Decoded decode(const std::string& path, int node) {
  Decoded d;
  std::ifstream in(path);
  if (!in) {
    std::fprintf(stderr, "capture_check: cannot open %s\n", path.c_str());
    std::exit(2);
  }
  gyroless::can::CandumpReader reader(in, path);
  gyroless::can::LogRecord rec;
  std::string err;
  const auto node8 = static_cast<std::uint8_t>(node);
  for (;;) {
    const auto st = reader.next(rec, err);
    if (st == gyroless::can::CandumpReader::Status::kEnd) break;
    if (st == gyroless::can::CandumpReader::Status::kReadError) {
      std::fprintf(stderr, "capture_check: %s\n", err.c_str());
      std::exit(2);
    }
    if (st == gyroless::can::CandumpReader::Status::kBadLine) {
      ++d.bad_lines;
      continue;
    }
    const gyroless::can::Frame& f = rec.frame;
    if (f.extended && f.id == gyroless::can::rate_state_id(node8)) {
      RateState s;
      if (gyroless::can::decode_rate_state(f, s) == gyroless::can::Reject::kNone) {
        d.rates.push_back(s);
        d.roll.emplace_back();
      } else {
        ++d.bad_frames;
      }
    } else if (f.extended && f.id == gyroless::can::roll_state_id(node8)) {
      RollState r;
      if (gyroless::can::decode_roll_state(f, r) != gyroless::can::Reject::kNone) {
        ++d.bad_frames;
      } else if (!d.rates.empty() && !d.roll.back() && d.rates.back().counter == r.counter &&
                 d.rates.back().timestamp_us == r.timestamp_us) {
        d.roll.back() = r;
      } else {
        ++d.unpaired_roll;
      }
    } else if (f.extended && f.id == gyroless::can::health_id(node8)) {
      gyroless::can::Health h;
      if (gyroless::can::decode_health(f, h) == gyroless::can::Reject::kNone) {
        d.health.push_back(h);
      } else {
        ++d.bad_frames;
      }
    } else {
      ++d.other;
    }
  }
  return d;
}

std::array<double, 6> values(const RateState& s) {
  return {s.w[0], s.w[1], s.w[2], s.alpha[0], s.alpha[1], s.alpha[2]};
}
std::array<double, 6> sigmas(const RateState& s) {
  return {s.w_sigma[0], s.w_sigma[1], s.w_sigma[2],
          s.alpha_sigma[0], s.alpha_sigma[1], s.alpha_sigma[2]};
}

int check(const Args& a) {
  const Decoded d = decode(a.capture, a.node);
  const capture::Truth truth(a.truth);
  std::map<std::uint32_t, RateState> ref;
  if (!a.reference.empty()) {
    for (const RateState& s : decode(a.reference, a.node).rates) ref[s.timestamp_us] = s;
  }

  bool ok = true;
  std::string why;
  const auto fail = [&](const std::string& m) {
    ok = false;
    why += "  FAIL: " + m + "\n";
  };

  long good = 0, degraded = 0, invalid = 0, complete = 0, gaps = 0, repeats = 0;
  std::array<long, 6> within{}, checked{};
  long ref_matched = 0;
  double ref_worst = 0.0;
  // --expect-roll: the filter's first estimate, and the roll checks from it on. The anchor is
  // the first usable roll after it: an averaged output ([can] output_every) is the roll at
  // its mean time, not 0, so the checks compare roll increments from the anchor with the
  // true ones (the anchor's own error is within its sigma, small that early).
  std::optional<std::size_t> filter_from;
  for (std::size_t i = 0; a.expect_roll && i < d.rates.size() && !filter_from; ++i) {
    if ((d.rates[i].flags & gyroless::kFlagFilterReset) != 0) filter_from = i;
  }
  std::optional<RollState> anchor;
  std::optional<double> anchor_truth;
  for (std::size_t i = filter_from.value_or(d.rates.size()); i < d.rates.size() && !anchor; ++i) {
    if (d.roll[i] && std::isfinite(d.roll[i]->roll)) {
      anchor = d.roll[i];
      anchor_truth = truth.roll_at(d.rates[i].timestamp_us);
    }
  }
  long roll_missing = 0, roll_early = 0, roll_checked = 0, roll_within = 0, roll_wrap_bad = 0;
  std::FILE* csv = a.rates_out.empty() ? nullptr : std::fopen(a.rates_out.c_str(), "w");
  if (!a.rates_out.empty() && csv == nullptr) {
    std::fprintf(stderr, "capture_check: --rates-out %s: %s\n", a.rates_out.c_str(),
                 std::strerror(errno));
    return 2;
  }
  if (csv != nullptr) {
    std::fprintf(csv, "t,p,q,r,pdot,qdot,rdot,sigma_p,sigma_q,sigma_r,sigma_pdot,sigma_qdot,"
                      "sigma_rdot,clusters,quality,flags\n");
  }
  for (std::size_t i = 0; i < d.rates.size(); ++i) {
    const RateState& s = d.rates[i];
    if (a.expect_roll) {
      const bool filtered = filter_from && i >= *filter_from;
      const std::optional<RollState>& r = d.roll[i];
      if (filtered && !r) ++roll_missing;
      if (!filtered && r) ++roll_early;
      if (filtered && r && s.quality != gyroless::Quality::kInvalid &&
          s.clusters_fused == s.clusters_configured) {
        const auto t1 = truth.roll_at(s.timestamp_us);
        if (anchor && anchor_truth && t1 && s.timestamp_us != anchor->timestamp_us) {
          ++roll_checked;
          const double err = (r->roll - anchor->roll) - (*t1 - *anchor_truth);
          const double sigma = std::hypot(static_cast<double>(r->roll_sigma),
                                          static_cast<double>(anchor->roll_sigma));
          if (std::abs(err) <= a.k * sigma) ++roll_within;
        }
        if (!(std::abs(std::remainder(r->roll, 2.0 * std::numbers::pi) - static_cast<double>(r->roll_wrapped)) < 1e-5)) ++roll_wrap_bad;
      }
    }
    if (i > 0) {
      const auto step = static_cast<std::uint16_t>(s.counter - d.rates[i - 1].counter);
      if (step == 0) ++repeats;
      else if (step != 1) ++gaps;
    }
    switch (s.quality) {
      case gyroless::Quality::kGood: ++good; break;
      case gyroless::Quality::kDegraded: ++degraded; break;
      case gyroless::Quality::kInvalid: ++invalid; break;
    }
    if (csv != nullptr) {
      const auto v = values(s);
      const auto sg = sigmas(s);
      std::fprintf(csv, "%.9f", s.timestamp_us * 1e-6);
      for (double x : v) std::fprintf(csv, ",%.9g", x);
      for (double x : sg) std::fprintf(csv, ",%.9g", x);
      std::fprintf(csv, ",%d,%d,%d\n", s.clusters_fused, static_cast<int>(s.quality), s.flags);
    }
    for (const auto& fu : a.fused) {
      const double t = s.timestamp_us * 1e-6;
      if (t >= fu.from && t < fu.to && s.clusters_fused != fu.clusters) {
        fail("estimate at t = " + std::to_string(t) + " s fused " +
             std::to_string(s.clusters_fused) + " clusters, expected " +
             std::to_string(fu.clusters));
      }
    }
    if (s.quality == gyroless::Quality::kInvalid || s.clusters_fused != s.clusters_configured) {
      continue;
    }
    ++complete;
    const auto v = values(s);
    const auto sg = sigmas(s);
    const std::optional<std::array<double, 6>> tv = truth.at(s.timestamp_us);
    if (tv) {
      for (std::size_t k = 0; k < 6; ++k) {
        ++checked[k];
        if (std::abs(v[k] - (*tv)[k]) <= a.k * sg[k]) ++within[k];
      }
    }
    if (const auto it = ref.find(s.timestamp_us); it != ref.end()) {
      ++ref_matched;
      const auto rv = values(it->second);
      for (std::size_t k = 0; k < 6; ++k) {
        const double dev = std::abs(v[k] - rv[k]) / std::max(sg[k], 1e-12);
        ref_worst = std::max(ref_worst, dev);
      }
    }
  }
  if (csv != nullptr && (std::ferror(csv) != 0 || std::fclose(csv) != 0)) {
    std::fprintf(stderr, "capture_check: --rates-out %s: write failed\n", a.rates_out.c_str());
    return 2;
  }

  const long estimates = static_cast<long>(d.rates.size());
  if (estimates < a.min_estimates) {
    fail(std::to_string(estimates) + " rate-state frames, expected >= " +
         std::to_string(a.min_estimates));
  }
  if (degraded < a.min_degraded) {
    fail(std::to_string(degraded) + " degraded estimates, expected >= " +
         std::to_string(a.min_degraded));
  }
  if (a.max_degraded >= 0 && degraded > a.max_degraded) {
    fail(std::to_string(degraded) + " degraded estimates, expected <= " +
         std::to_string(a.max_degraded));
  }
  if (!a.allow_gaps && (gaps > 0 || repeats > 0)) {
    fail("rate-state counter: " + std::to_string(gaps) + " gaps, " + std::to_string(repeats) +
         " repeats");
  }
  static const char* kAxis[6] = {"p", "q", "r", "pdot", "qdot", "rdot"};
  std::string cov;
  for (std::size_t k = 0; k < 6; ++k) {
    const double c = checked[k] > 0 ? static_cast<double>(within[k]) / static_cast<double>(checked[k]) : 0.0;
    char buf[64];
    std::snprintf(buf, sizeof buf, "%s%s %.3f", k ? ", " : "", kAxis[k], c);
    cov += buf;
    if (checked[k] == 0 || c < a.min_coverage) {
      fail(std::string("axis ") + kAxis[k] + ": " + std::to_string(within[k]) + " of " +
           std::to_string(checked[k]) + " complete estimates within " + std::to_string(a.k) +
           " sigma of the truth (need " + std::to_string(a.min_coverage) + ")");
    }
  }
  if (!a.reference.empty()) {
    if (ref_matched == 0) fail("no live estimate has a reference estimate at its time");
    if (ref_worst > a.ref_tol) {
      fail("live vs reference: worst difference " + std::to_string(ref_worst) +
           " sigma > " + std::to_string(a.ref_tol));
    }
  }
  std::string roll_summary;
  if (a.expect_roll) {
    if (!filter_from) fail("--expect-roll: no estimate is flagged filter-reset");
    if (roll_missing > 0 || roll_early > 0 || d.unpaired_roll > 0) {
      fail("roll-state frames: " + std::to_string(roll_missing) + " filtered estimates without " +
           "one, " + std::to_string(roll_early) + " before the filter started, " +
           std::to_string(d.unpaired_roll) + " not after their rate-state frame");
    }
    const double c = roll_checked > 0 ? static_cast<double>(roll_within) / static_cast<double>(roll_checked) : 0.0;
    if (roll_checked == 0 || c < a.min_coverage) {
      fail("roll angle: " + std::to_string(roll_within) + " of " + std::to_string(roll_checked) +
           " within " + std::to_string(a.k) + " sigma of the true roll angle (need " +
           std::to_string(a.min_coverage) + ")");
    }
    if (roll_wrap_bad > 0) {
      fail("roll angle: " + std::to_string(roll_wrap_bad) + " wrapped values disagree with the angle");
    }
    char buf[96];
    std::snprintf(buf, sizeof buf, "; roll %ld checked, %.3f within", roll_checked, c);
    roll_summary = buf;
  }
  const char* last_state = "none";
  if (!d.health.empty()) {
    static const char* kStates[] = {"starting", "running", "degraded", "no-output", "stopping"};
    last_state = kStates[static_cast<int>(d.health.back().state)];
  }
  if (a.expect_stopping &&
      (d.health.empty() || d.health.back().state != gyroless::can::DaemonState::kStopping)) {
    fail(std::string("the last health frame says ") + last_state + ", not stopping");
  }
  std::printf("capture %s: %ld rate-state (%ld good, %ld degraded, %ld invalid; %ld complete), "
              "counter gaps %ld, repeats %ld; within %.1f sigma of truth: %s; reference: %ld "
              "matched, worst %.2g sigma; %zu health frames, last %s; %ld other frames, %ld bad "
              "lines, %ld bad frames%s\n",
              a.capture.c_str(), estimates, good, degraded, invalid, complete, gaps, repeats,
              a.k, cov.c_str(), ref_matched, ref_worst, d.health.size(), last_state, d.other,
              d.bad_lines, d.bad_frames, roll_summary.c_str());
  if (!ok) std::printf("%s", why.c_str());
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  const auto parsed = parse(argc, argv);
  if (const int* status = std::get_if<int>(&parsed)) return *status;
  return check(std::get<Args>(parsed));
}
