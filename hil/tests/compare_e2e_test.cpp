// End to end: runs the built `gyroless-hil compare` (and, for the whole offline chain,
// `gyroless-hil simulate` and `gyrolessd --replay`) and checks exit codes, stdout and files.
#include <gtest/gtest.h>

#include <sys/stat.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <cmath>
#include <string>
#include <vector>

#include <sys/wait.h>
#include <unistd.h>

#ifndef GYROLESS_HIL_EXE
#error "GYROLESS_HIL_EXE must name the gyroless-hil executable"
#endif
#ifndef GYROLESSD_EXE
#error "GYROLESSD_EXE must name the gyrolessd executable"
#endif

namespace {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name)
      : path(fs::temp_directory_path() /
             ("gyroless-compare-e2e-" + name + "-" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
  std::string write(const std::string& name, const std::string& text) const {
    std::ofstream(path / name, std::ios::binary) << text;
    return file(name);
  }
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Result {
  int code{-1};
  std::string out;  // stdout
  std::string err;  // stderr
};

Result run(const std::string& exe, const std::string& args, const TempDir& d) {
  const std::string out = d.file("stdout.txt");
  const std::string err = d.file("stderr.txt");
  const std::string cmd = "'" + exe + "' " + args + " > '" + out + "' 2> '" + err + "'";
  const int status = std::system(cmd.c_str());
  Result r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

Result hil(const std::string& args, const TempDir& d) { return run(GYROLESS_HIL_EXE, args, d); }

constexpr const char* kTruth =
    "t,p,q,r,pdot,qdot,rdot\n"
    "0,1,2,3,4,5,6\n"
    "0.001,1,2,3,4,5,6\n"
    "0.002,1,2,3,4,5,6\n";
constexpr const char* kRates =
    "t,p,q,r,pdot,qdot,rdot,sigma_p,sigma_q,sigma_r,sigma_pdot,sigma_qdot,sigma_rdot,clusters,"
    "quality,flags\n"
    "0.000000000,1.1,2,3,4,5,6,0.1,0.1,0.1,1,1,1,2,0,0\n"
    "0.001000000,1.1,2,3,4,5,6,0.1,0.1,0.1,1,1,1,2,1,256\n"
    "0.002000000,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,0,2,384\n";

TEST(CompareE2E, HelpListsTheExitCodes) {
  const TempDir d("help");
  const Result r = hil("compare --help", d);
  EXPECT_EQ(r.code, 0);
  for (const char* s : {"--truth", "--rates", "--window", "--report", "--json", "--max-rms",
                        "Exit codes:", "73", "acceptance failed"})
    EXPECT_NE(r.out.find(s), std::string::npos) << s << "\n" << r.out;
}

TEST(CompareE2E, UsageErrorsExit64) {
  const TempDir d("usage");
  const std::string t = d.write("truth.csv", kTruth);
  const std::string e = d.write("rates.csv", kRates);
  EXPECT_EQ(hil("compare --rates " + e, d).code, 64);
  EXPECT_EQ(hil("compare --truth " + t, d).code, 64);
  EXPECT_EQ(hil("compare --truth " + t + " --rates " + e + " --max-rms x=1", d).code, 64);
  EXPECT_EQ(hil("compare --truth " + t + " --rates " + e + " --max-rms p=-1", d).code, 64);
  EXPECT_EQ(hil("compare --truth " + t + " --rates " + e + " --window 0", d).code, 64);
  EXPECT_EQ(hil("compare --truth " + t + " --rates " + e + " --bogus", d).code, 64);
}

TEST(CompareE2E, WritesTheReportAndJsonAndPrintsTheSummary) {
  const TempDir d("ok");
  const std::string args = "compare --truth " + d.write("truth.csv", kTruth) + " --rates " +
                           d.write("rates.csv", kRates) + " --report " + d.file("report.md") +
                           " --json " + d.file("summary.json");
  const Result r = hil(args + " --max-rms p=0.11,q=0", d);
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("3 estimates (good 1, degraded 1, invalid 1; 0 sensor-isolated)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("acceptance: passed (p RMS <= 0.11, q RMS <= 0)"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("report: " + d.file("report.md")), std::string::npos);
  const std::string md = slurp(d.file("report.md"));
  // 1.1 - 1 is a little above 0.1 in doubles: 0 % within 1 sigma.
  EXPECT_NE(md.find("| p | rad/s | 2 | 0.1 | 0.1 | 0.1 | 0.1 | 0 | 0 of 2 | 0 % | 100 % |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| invalid (2) | 1 | 33.33 % |"), std::string::npos) << md;
  const std::string js = slurp(d.file("summary.json"));
  EXPECT_EQ(js.rfind("{\n  \"format\": \"gyroless-compare 1\",", 0), 0u) << js;
  EXPECT_NE(js.find("\"exit_code\": 0"), std::string::npos);
  // Nothing but the inputs, the outputs and the captured streams: no temporary left behind.
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(d.path)) {
    ++files;
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  }
  EXPECT_EQ(files, 6u);

  const Result fail = hil(args + " --max-rms p=0.05,q=1", d);
  EXPECT_EQ(fail.code, 1);
  EXPECT_NE(fail.out.find("acceptance: FAILED: p RMS 0.1 rad/s > limit 0.05"), std::string::npos)
      << fail.out;
  EXPECT_NE(slurp(d.file("summary.json")).find("\"passed\": false"), std::string::npos);
}

TEST(CompareE2E, BadInputMissingInputAndUnwritableOutput) {
  const TempDir d("bad");
  const std::string t = d.write("truth.csv", kTruth);
  const std::string bad = d.write("bad.csv", std::string(kRates) + "0.003,1,2\n");
  const Result r = hil("compare --truth " + t + " --rates " + bad + " --report " +
                           d.file("report.md"),
                       d);
  EXPECT_EQ(r.code, 65);
  EXPECT_NE(r.err.find(bad + ":5: wrong column count: expected 16 (as in the header), got 3"),
            std::string::npos)
      << r.err;
  EXPECT_TRUE(fs::exists(d.file("report.md")));  // written from every good row

  EXPECT_EQ(hil("compare --truth " + d.file("missing.csv") + " --rates " + bad, d).code, 66);
  const Result cant = hil("compare --truth " + t + " --rates " + d.write("r.csv", kRates) +
                              " --json " + d.file("no/such/dir/summary.json"),
                          d);
  EXPECT_EQ(cant.code, 73);
  EXPECT_NE(cant.err.find("cannot create"), std::string::npos) << cant.err;
  // A report over an input, or over a FIFO, is refused; the input is untouched.
  const std::string r_csv = d.file("r.csv");
  const Result over = hil("compare --truth " + t + " --rates " + r_csv + " --report " + t, d);
  EXPECT_EQ(over.code, 73);
  EXPECT_NE(over.err.find(t + ": refusing to write the output: it is the input"), std::string::npos)
      << over.err;
  EXPECT_EQ(slurp(t), kTruth);
  const std::string fifo = d.file("report.fifo");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_EQ(hil("compare --truth " + t + " --rates " + r_csv + " --report " + fifo, d).code, 73);
  EXPECT_TRUE(fs::is_fifo(fifo));
}

TEST(RunE2E, AnOutputDirectoryThatIsTheScenarioIsRefused) {
  // `run --out` = `--sim` would replace the scenario's config.toml with the run's.
  const TempDir d("run-over-sim");
  const std::string sim = d.file("sim");
  ASSERT_EQ(hil("-q simulate --scenario static --duration 0.01 --out " + sim, d).code, 0);
  const std::string config_before = slurp(fs::path(sim) / "config.toml");
  const Result r = hil("-q run --offline --no-plots --sim " + sim + " --out " + sim +
                           " --gyrolessd " GYROLESSD_EXE,
                       d);
  EXPECT_EQ(r.code, 73) << r.err;
  EXPECT_NE(r.err.find("refusing to write the output: it is the input"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(fs::path(sim) / "config.toml"), config_before);
}

// The offline chain, exactly as scripts/run-main.sh runs it: without sensor errors GLS recovers
// the truth to the 9 digits RATES.csv prints.
TEST(CompareE2E, SimulateReplayCompareWithoutErrorsIsExact) {
  const TempDir d("chain");
  const std::string sim = d.file("sim");
  ASSERT_EQ(hil("-q simulate --scenario rocket --clusters 2 --duration 0.02 --errors none --out " +
                    sim,
                d)
                .code,
            0);
  const Result replay = run(GYROLESSD_EXE,
                            "--log-level warn --config " + sim + "/config.toml --replay " + sim +
                                "/samples.csv --output " + d.file("rates.csv"),
                            d);
  ASSERT_EQ(replay.code, 0) << replay.err;
  const Result r = hil("compare --truth " + sim + "/truth.csv --rates " + d.file("rates.csv") +
                           " --report " + d.file("report.md") +
                           " --max-rms p=1e-6,q=1e-6,r=1e-6,pdot=1e-5,qdot=1e-5,rdot=1e-5",
                       d);
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("40 estimates (good 40, degraded 0, invalid 0; 0 sensor-isolated), 40 "
                       "inside the truth's span, 0 outside; 0 bad input rows"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("acceptance: passed"), std::string::npos);
}


std::vector<std::vector<double>> rates_rows(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::vector<double>> rows;
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::vector<double> f;
    std::stringstream ss(line);
    std::string field;
    while (std::getline(ss, field, ',')) f.push_back(std::strtod(field.c_str(), nullptr));
    rows.push_back(f);
  }
  return rows;
}

// simulate -> samples.log -> gyrolessd equals the CSV replay. With the paper's errors the
// simulator quantises every output to the ADC grid that config.toml's [can] describes (the same
// lsb, bit for bit), so the log's counts carry exactly the same m/s^2 as samples.csv, and the
// time stamps (k * 500 us) are exact. What differs is the drive phase: the CSV path uses
// 2 pi f t unreduced, the frame a 24-bit fraction of a turn, which at 2000 samples/s of a 1 kHz
// drive is exactly 0 or 1/2. The two agree to the rounding of 2 pi f t (~1e-13 rad), which
// moves a vibrating sensor by n w^2 dtheta ~ 1e-8 m/s^2: far below the ADC step (0.0075
// m/s^2 here, a millionth of it), and its effect on the estimates is below RATES.csv's
// printing resolution, 9 significant digits; it can still flip the last printed digit (one
// unit of it is at most 1e-8 |value|), and that is all this run shows. Tolerance per value:
// 1.01e-8 |value| + 1e-9 (t is printed %.9f: 1e-9 s). Counts, quality and flags are equal.
// The paper's +-25 g ADC cannot carry the rocket (thrust alone is 53 g; the V2/V3 Coriolis
// term reaches 350 g): a 16-bit ADC at 10 mV/g (+-500 g) does.
TEST(CompareE2E, CandumpReplayEqualsTheCsvReplay) {
  const TempDir d("candump");
  const std::string sim = d.file("sim");
  ASSERT_EQ(hil("-q simulate --scenario rocket --clusters 2 --duration 0.05 --adc-bits 16 "
                "--sensitivity-v-per-g 0.01 --can-iface vcan3 --out " + sim,
                d)
                .code,
            0);
  const std::string log = slurp(sim + "/samples.log");
  EXPECT_EQ(log.rfind("(0000000000.000000) vcan3 03200001##1", 0), 0u) << log.substr(0, 80);
  const std::string config = slurp(sim + "/config.toml");
  EXPECT_NE(config.find("[can]"), std::string::npos) << config;
  EXPECT_NE(config.find("adc_bits = 16\nadc_range_v = 10.0\nsensitivity_v_per_g = 0.01"),
            std::string::npos)
      << config;
  const auto replay = [&](const std::string& in, const std::string& out) {
    return run(GYROLESSD_EXE, "--log-level warn --config " + sim + "/config.toml --replay " + in +
                                  " --output " + out, d);
  };
  const Result a = replay(sim + "/samples.log", d.file("rates_can.csv"));
  ASSERT_EQ(a.code, 0) << a.err;
  const Result b = replay(sim + "/samples.csv", d.file("rates_csv.csv"));
  ASSERT_EQ(b.code, 0) << b.err;
  const auto ra = rates_rows(d.file("rates_can.csv"));
  const auto rb = rates_rows(d.file("rates_csv.csv"));
  ASSERT_EQ(ra.size(), 100u);
  ASSERT_EQ(ra.size(), rb.size());
  for (std::size_t i = 0; i < ra.size(); ++i) {
    ASSERT_EQ(ra[i].size(), 16u);
    EXPECT_NEAR(ra[i][0], rb[i][0], 1e-9) << i;
    for (std::size_t c = 1; c < 13; ++c) {
      EXPECT_NEAR(ra[i][c], rb[i][c], 1.01e-8 * std::abs(rb[i][c]) + 1e-9) << i << " col " << c;
    }
    for (std::size_t c = 13; c < 16; ++c) EXPECT_EQ(ra[i][c], rb[i][c]) << i << " col " << c;
  }
}

// With the paper's ADC the rocket saturates: simulate says so, every frame carries the
// saturation bit, and the replay rejects them (exit 65) instead of estimating from clipped data.
TEST(CompareE2E, SaturatedSamplesAreFlaggedAndRejected) {
  const TempDir d("saturated");
  const std::string sim = d.file("sim");
  const Result s = hil("simulate --scenario rocket --clusters 1 --duration 0.005 --out " + sim, d);
  ASSERT_EQ(s.code, 0) << s.err;
  EXPECT_NE(s.err.find("have a saturated sensor"), std::string::npos) << s.err;
  const Result r = run(GYROLESSD_EXE, "--config " + sim + "/config.toml --replay " + sim +
                                          "/samples.log --output " + d.file("rates.csv"), d);
  EXPECT_EQ(r.code, 65) << r.err;
  EXPECT_NE(r.err.find("samples.log:1: cluster 1: rejected frame: saturated"), std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("rejected frames by kind: saturated 10"), std::string::npos) << r.err;
}

}  // namespace
