// Fault injection into sample logs, expect.toml, the run's checks and the capture reader.
#include "gyroless/can/ids.hpp"
#include "gyroless/can/output.hpp"
#include "gyroless/can/sample.hpp"
#include "gyroless/hil/capture.hpp"
#include "gyroless/hil/fault.hpp"
#include "gyroless/hil/output.hpp"
#include "gyroless/hil/run.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace gyroless::hil {
namespace {

// One instant: a sample frame per cluster 1..m with counter k.
std::vector<can::LogRecord> instant(std::size_t k, int m) {
  std::vector<can::LogRecord> v;
  for (int c = 1; c <= m; ++c) {
    can::SamplePayload p;
    p.counter = static_cast<std::uint16_t>(k);
    p.timestamp_us = static_cast<std::uint32_t>(k * 500);
    can::LogRecord r;
    r.timestamp_us = k * 500;
    r.set_interface("vcan0");
    r.frame = can::make_sample_frame(static_cast<std::uint16_t>(c), p);
    v.push_back(r);
  }
  return v;
}

struct Decoded {
  int cluster;
  int counter;  // -1: bad CRC
};

std::vector<Decoded> decode(const std::vector<can::LogRecord>& v) {
  std::vector<Decoded> out;
  for (const auto& r : v) {
    const can::IdInfo info = can::classify(r.frame);
    if (info.type != can::FrameType::kSample) {
      out.push_back({0, 0});
      continue;
    }
    can::SamplePayload p;
    const bool ok = can::decode_sample_payload(info.source, r.frame.payload(), p) ==
                    can::Reject::kNone;
    out.push_back({info.source, ok ? p.counter : -1});
  }
  return out;
}

std::vector<Decoded> run_injector(FaultKind kind, int count, std::size_t instants,
                                  LogFaultInjector* keep = nullptr) {
  FaultOptions f;
  f.kind = kind;
  f.cluster = 2;
  f.start_s = 0.001;  // instant 2 at 2 kHz
  f.end_s = 0.003;
  f.count = count;
  LogFaultInjector inj(f);
  std::vector<Decoded> all;
  for (std::size_t k = 0; k < instants; ++k) {
    auto v = instant(k, 3);
    inj.apply(static_cast<double>(k) / 2000.0, v);
    for (const auto& d : decode(v)) all.push_back(d);
  }
  if (keep) *keep = inj;
  return all;
}

TEST(FaultInjector, CorruptFlipsExactlyCountFramesOfTheCluster) {
  LogFaultInjector inj({});
  const auto all = run_injector(FaultKind::kCorrupt, 3, 40, &inj);
  int bad = 0;
  for (const auto& d : all) {
    if (d.counter == -1) {
      ++bad;
      EXPECT_EQ(d.cluster, 2);
    }
  }
  EXPECT_EQ(bad, 3);
  EXPECT_EQ(inj.corrupted(), 3u);
  EXPECT_EQ(all.size(), 120u);  // nothing added or lost
}

TEST(FaultInjector, RepeatDuplicatesFramesRightAfterThemselves) {
  LogFaultInjector inj({});
  const auto all = run_injector(FaultKind::kRepeat, 4, 40, &inj);
  EXPECT_EQ(all.size(), 124u);
  int repeats = 0;
  for (std::size_t i = 1; i < all.size(); ++i)
    if (all[i].cluster == 2 && all[i - 1].cluster == 2 && all[i].counter == all[i - 1].counter)
      ++repeats;
  EXPECT_EQ(repeats, 4);
  EXPECT_EQ(inj.repeated(), 4u);
}

TEST(FaultInjector, ReorderSwapsConsecutiveFramesOfTheCluster) {
  LogFaultInjector inj({});
  const auto all = run_injector(FaultKind::kReorder, 2, 40, &inj);
  EXPECT_EQ(all.size(), 120u);
  std::vector<int> c2;
  for (const auto& d : all)
    if (d.cluster == 2) c2.push_back(d.counter);
  int backwards = 0;
  for (std::size_t i = 1; i < c2.size(); ++i)
    if (c2[i] < c2[i - 1]) ++backwards;
  EXPECT_EQ(backwards, 2);  // each swap: one frame older than the one before it
  EXPECT_EQ(inj.reordered(), 2u);
  // The others untouched, in order.
  std::vector<int> c1;
  for (const auto& d : all)
    if (d.cluster == 1) c1.push_back(d.counter);
  for (std::size_t i = 0; i < c1.size(); ++i) EXPECT_EQ(c1[i], static_cast<int>(i));
}

TEST(FaultInjector, BurstFillsTheBusAtSevenThousandFramesPerSecond) {
  FaultOptions f;
  f.kind = FaultKind::kBurst;
  f.start_s = 0.0;
  f.end_s = 0.1;
  LogFaultInjector inj(f);
  std::uint64_t foreign = 0;
  for (std::size_t k = 0; k < 400; ++k) {
    auto v = instant(k, 1);
    inj.apply(static_cast<double>(k) / 2000.0, v);
    for (const auto& r : v)
      if (can::classify(r.frame).type == can::FrameType::kForeign) {
        ++foreign;
        EXPECT_TRUE(r.frame.fd);
        EXPECT_EQ(r.frame.len, 64);
      }
  }
  // 7000 frames/s over the window's instants 0 .. 0.0995 s (the credit accrues between
  // instants): within one instant's share (3.5 frames) of 700.
  EXPECT_NEAR(static_cast<double>(foreign), kFullBusFramesPerSecond * 0.1,
              kFullBusFramesPerSecond / 2000.0 + 1.0);
  EXPECT_EQ(inj.burst_frames(), foreign);
}

TEST(Expectation, TomlRoundTrip) {
  FaultOptions f;
  f.kind = FaultKind::kSilent;
  f.cluster = 1;
  const Expectation e = make_expectation("rocket", f, 3, 0.25, 2000.0, 0, 0, 0, 0, 100, 0.05);
  const auto dir = std::filesystem::temp_directory_path() / "gyroless_fault_test";
  std::filesystem::create_directories(dir);
  const auto path = dir / "expect.toml";
  {
    std::ofstream out(path);
    out << expectation_toml(e);
  }
  const Expectation r = load_expectation(path.string());
  EXPECT_EQ(r.fault.kind, FaultKind::kSilent);
  EXPECT_EQ(r.clusters, 3);
  // 100 silent instants: the counter advances 101 > max_counter_gap, but the timestamp
  // confirms it, so the first frame back is accepted (the silence counted as missing).
  EXPECT_TRUE(r.rejected.empty());
  ASSERT_EQ(r.fused.size(), 3u);
  EXPECT_EQ(r.fused[1].clusters, 2);
  EXPECT_DOUBLE_EQ(r.fused[1].from_s, e.fused[1].from_s);
  ASSERT_EQ(r.accuracy.size(), 1u);
  EXPECT_EQ(r.accuracy[0].max_rms.size(), 3u);
  // Rejections round-trip by kind.
  f.kind = FaultKind::kCorrupt;
  const Expectation c = make_expectation("rocket", f, 3, 0.25, 2000.0, 4, 0, 0, 0, 0, 0.05);
  {
    std::ofstream out(path);
    out << expectation_toml(c);
  }
  const Expectation rc = load_expectation(path.string());
  ASSERT_EQ(rc.rejected.size(), 1u);
  EXPECT_EQ(rc.rejected[0].first, "bad-crc");
  EXPECT_EQ(rc.rejected[0].second, 4u);
}

TEST(Expectation, BadFileNamesTheLine) {
  const auto path = std::filesystem::temp_directory_path() / "gyroless_bad_expect.toml";
  {
    std::ofstream out(path);
    out << "scenario = \"rocket\"\nduration_s = = 1\n";
  }
  try {
    load_expectation(path.string());
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("gyroless_bad_expect.toml:2:"), std::string::npos)
        << e.what();
  }
}

RunObservation steady(int clusters, double err, std::size_t n = 500) {
  RunObservation o;
  for (std::size_t k = 0; k < n; ++k) {
    MatchedRow m;
    m.t = static_cast<double>(k) / 2000.0;
    for (std::size_t i = 0; i < kAxes; ++i) {
      m.truth[i] = 1.0;
      m.estimate[i] = 1.0 + err;
    }
    o.rows.push_back(m);
    o.clusters_fused.push_back(clusters);
  }
  o.have_rejected_by_kind = true;
  o.samples_missing = 0;
  return o;
}

bool all_pass(const std::vector<CheckResult>& c) {
  for (const auto& r : c)
    if (!r.passed) return false;
  return true;
}

TEST(Checks, NominalPassesAndEachCriterionCanFail) {
  const Expectation e = make_expectation("rocket", {}, 2, 0.25, 2000.0, 0, 0, 0, 0, 0, 0.05);
  EXPECT_TRUE(all_pass(check_expectation(e, steady(2, 0.1))));
  // Accuracy: 2.5 rad/s everywhere breaks the p limit of 2.
  EXPECT_FALSE(all_pass(check_expectation(e, steady(2, 2.5))));
  // Fewer clusters fused than configured.
  EXPECT_FALSE(all_pass(check_expectation(e, steady(1, 0.1))));
  // An unexpected rejection.
  RunObservation o = steady(2, 0.1);
  o.rejected_by_kind = {{"bad-crc", 1}};
  EXPECT_FALSE(all_pass(check_expectation(e, o)));
  // Too few estimates.
  EXPECT_FALSE(all_pass(check_expectation(e, steady(2, 0.1, 400))));
}

TEST(Checks, SilentClusterWindow) {
  FaultOptions f;
  f.kind = FaultKind::kSilent;
  const Expectation e = make_expectation("rocket", f, 2, 0.25, 2000.0, 0, 0, 0, 0, 100, 0.05);
  RunObservation o = steady(2, 0.1);
  o.samples_missing = 100;
  EXPECT_FALSE(all_pass(check_expectation(e, o)));  // cluster never went missing
  for (std::size_t k = 0; k < o.rows.size(); ++k)
    if (o.rows[k].t >= 0.1 && o.rows[k].t < 0.15) o.clusters_fused[k] = 1;
  EXPECT_TRUE(all_pass(check_expectation(e, o)));
  o.samples_missing = 99;
  EXPECT_FALSE(all_pass(check_expectation(e, o)));  // every lost sample must be counted
  o.samples_missing.reset();
  EXPECT_FALSE(all_pass(check_expectation(e, o)));  // ... and the log must say so
  o.samples_missing = 100;
  o.rejected_by_kind = {{"counter-jump", 1}};
  EXPECT_FALSE(all_pass(check_expectation(e, o)));  // the first frame back is accepted
}

TEST(Checks, LinkDownGapOnlyJudgedLive) {
  FaultOptions f;
  f.kind = FaultKind::kLinkDown;
  f.start_s = 0.1;
  f.end_s = 0.12;
  const Expectation e = make_expectation("rocket", f, 2, 0.25, 2000.0, 0, 0, 0, 0, 0, 0.05);
  RunObservation o = steady(2, 0.1);
  o.live = true;
  EXPECT_FALSE(all_pass(check_expectation(e, o)));  // estimates while the link was down
  std::vector<MatchedRow> kept;
  std::vector<int> fused;
  for (std::size_t k = 0; k < o.rows.size(); ++k)
    if (o.rows[k].t < 0.1 || o.rows[k].t >= 0.12) {
      kept.push_back(o.rows[k]);
      fused.push_back(2);
    }
  o.rows = kept;
  o.clusters_fused = fused;
  EXPECT_TRUE(all_pass(check_expectation(e, o)));
  o.daemon_exit = 1;  // not a clean stop
  EXPECT_FALSE(all_pass(check_expectation(e, o)));
}

TEST(Capture, RateStateFramesBecomeRatesRows) {
  std::string log;
  can::RateOutput out({});
  for (int k = 0; k < 3; ++k) {
    Estimate e;
    e.t = 0.0005 * k;
    e.w = Vec3(90.0 + k, 0.5, -0.25);
    e.alpha = Vec3(-120.0, 10.0, 5.0);
    e.quality = Quality::kGood;
    e.clusters = 2;
    std::array<can::Frame, can::RateOutput::kMaxFrames> frames;
    const std::size_t n = out.encode(e, frames);
    for (std::size_t i = 0; i < n; ++i) {
      can::LogRecord r;
      r.timestamp_us = 1'700'000'000'000'000ull + 500u * static_cast<unsigned>(k);
      r.set_interface("vcan0");
      r.frame = frames[i];
      append_record(log, r);
    }
  }
  log += "garbage line\n";
  std::istringstream in(log);
  std::vector<std::string> errors;
  const CaptureResult c =
      read_capture(in, "cap.log", {}, [&](const std::string& m) { errors.push_back(m); });
  EXPECT_TRUE(c.used_rate_state);
  EXPECT_EQ(c.rate_state_frames, 3u);
  EXPECT_EQ(c.canas_frames, 18u);
  EXPECT_EQ(c.bad_lines, 1u);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_NE(errors[0].find("cap.log:22:"), std::string::npos) << errors[0];
  ASSERT_EQ(c.clusters_fused.size(), 3u);
  EXPECT_EQ(c.clusters_fused[2], 2);
  std::istringstream rows(c.rates_csv);
  std::string header, row;
  std::getline(rows, header);
  EXPECT_EQ(header.rfind("t,p,q,r,pdot,qdot,rdot,sigma_p", 0), 0u);
  std::getline(rows, row);
  std::getline(rows, row);
  EXPECT_EQ(row.rfind("0.0005,91,0.5,-0.25,-120,10,5,", 0), 0u) << row;
}

TEST(Capture, RollStateFramesAddTheRollColumns) {
  // The forward filter's roll-state frames go to the rate-state row just before them; a row
  // without one (the filter not yet on) gets nan; a corrupt one is reported, an orphan counted.
  std::string log;
  can::RateOutput out({});
  const auto put = [&](const can::Frame& f, unsigned k) {
    can::LogRecord r;
    r.timestamp_us = 1'700'000'000'000'000ull + 500u * k;
    r.set_interface("vcan0");
    r.frame = f;
    append_record(log, r);
  };
  for (unsigned k = 0; k < 3; ++k) {
    Estimate e;
    e.t = 0.0005 * k;
    e.w = Vec3(90.0, 0.5, -0.25);
    e.quality = Quality::kGood;
    e.clusters = 2;
    const can::RollValue roll{1.25 * k, 0.001 * k};
    std::array<can::Frame, can::RateOutput::kMaxFrames> frames;
    const std::size_t n = out.encode(e, frames, k == 0 ? nullptr : &roll);
    for (std::size_t i = 0; i < n; ++i) {
      if (k == 2 && can::classify(frames[i]).type == can::FrameType::kRollState) {
        can::Frame bad = frames[i];
        bad.data[20] ^= 0x10;  // a torn angle: the CRC fails
        put(bad, k);
      }
      put(frames[i], k);
    }
  }
  // A roll state whose rate state is not in the log (its counter is not the last one's).
  Estimate late;
  late.t = 0.01;
  late.quality = Quality::kGood;
  put(can::make_roll_state(1, can::roll_state_from(late, {9.0, 0.1}, 77)), 20);
  std::istringstream in(log);
  std::vector<std::string> errors;
  const CaptureResult c =
      read_capture(in, "cap.log", {}, [&](const std::string& m) { errors.push_back(m); });
  EXPECT_TRUE(c.roll_columns);
  EXPECT_EQ(c.rate_state_frames, 3u);
  EXPECT_EQ(c.roll_state_frames, 3u);  // two paired, one orphan; the corrupt one is not counted
  EXPECT_EQ(c.roll_state_unpaired, 1u);
  EXPECT_EQ(c.bad_frames, 1u);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_NE(errors[0].find("roll-state frame rejected: end-to-end CRC mismatch"), std::string::npos) << errors[0];
  std::istringstream rows(c.rates_csv);
  std::string header, row;
  std::getline(rows, header);
  EXPECT_TRUE(header.ends_with(",flags,roll,sigma_roll")) << header;
  std::getline(rows, row);
  EXPECT_TRUE(row.ends_with(",nan,nan")) << row;
  std::getline(rows, row);
  EXPECT_TRUE(row.ends_with(",1.25,0.0010000000474974513")) << row;  // sigma is a float32
  std::getline(rows, row);
  EXPECT_TRUE(row.rfind("0.001,", 0) == 0 && row.find(",2.5,") != std::string::npos) << row;
}

TEST(Capture, CanaerospaceFallbackGroupsBySampleTime) {
  std::string log;
  can::RateOutputOptions opt;
  opt.send_rate_state = false;
  can::RateOutput out(opt);
  Estimate e;
  e.t = 0.001;
  e.w = Vec3(1.0, 2.0, 3.0);
  e.alpha = Vec3(4.0, 5.0, 6.0);
  e.quality = Quality::kGood;
  std::array<can::Frame, can::RateOutput::kMaxFrames> frames;
  const std::size_t n = out.encode(e, frames);
  ASSERT_EQ(n, 6u);
  for (std::size_t i = 0; i < n; ++i) {
    can::LogRecord r;
    r.timestamp_us = 1000;
    r.set_interface("vcan0");
    r.frame = frames[i];
    append_record(log, r);
  }
  std::istringstream in(log);
  const CaptureResult c = read_capture(in, "x.log", {});
  EXPECT_FALSE(c.used_rate_state);
  std::istringstream rows(c.rates_csv);
  std::string header, row;
  std::getline(rows, header);
  EXPECT_EQ(header, "t,p,q,r,pdot,qdot,rdot");
  std::getline(rows, row);
  // deg/s on the wire as float: back to rad/s within float precision.
  double v[7];
  ASSERT_EQ(std::sscanf(row.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3],
                        &v[4], &v[5], &v[6]),
            7);
  EXPECT_DOUBLE_EQ(v[0], 0.001);
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(v[i + 1], i + 1.0, 1e-6 * (i + 1.0));
}

TEST(Rejections, CountedByKindFromTheDaemonLog) {
  const auto path = std::filesystem::temp_directory_path() / "gyroless_daemon_log.txt";
  {
    std::ofstream out(path);
    out << "x [error] a.log:3: cluster 1: rejected frame: bad-crc (end-to-end CRC mismatch)\n"
           "x [info] nothing\n"
           "x [error] a.log:9: cluster 2: rejected frame: bad-crc (end-to-end CRC mismatch)\n"
           "x [error] a.log:11: cluster 2: rejected frame: counter-jump (sample counter ...)\n";
  }
  bool found = false;
  const auto by = count_rejections(path.string(), &found);
  EXPECT_TRUE(found);
  ASSERT_EQ(by.size(), 2u);
  EXPECT_EQ(by[0].first, "bad-crc");
  EXPECT_EQ(by[0].second, 2u);
  EXPECT_EQ(by[1].first, "counter-jump");
  EXPECT_EQ(by[1].second, 1u);
}

TEST(Rejections, TheLiveDaemonsFinalCountersWin) {
  const auto path = std::filesystem::temp_directory_path() / "gyroless_daemon_live_log.txt";
  {
    std::ofstream out(path);
    out << "x [warning] cluster 1: rejected frame: counter-jump (...); further counter-jump "
           "rejections are counted in the stats\n"
           "x [info] final counters: in 1000 frames (442/s), 990 samples, 0 ignored, rejected 12 "
           "[counter-jump 10, bad-crc 2], 10 missing, 4 late\n";
  }
  bool found = false;
  const auto by = count_rejections(path.string(), &found);
  EXPECT_TRUE(found);
  ASSERT_EQ(by.size(), 2u);
  EXPECT_EQ(by[0].first, "bad-crc");
  EXPECT_EQ(by[0].second, 2u);
  EXPECT_EQ(by[1].first, "counter-jump");
  EXPECT_EQ(by[1].second, 10u);
  {
    std::ofstream out(path);
    out << "x [info] final counters: in 1000 frames (442/s), 1000 samples, 0 ignored, rejected 0, "
           "0 missing\n";
  }
  EXPECT_TRUE(count_rejections(path.string(), &found).empty());
  EXPECT_TRUE(found);
}

TEST(Missing, CountedFromTheLiveOrReplayLog) {
  const auto path = std::filesystem::temp_directory_path() / "gyroless_daemon_missing_log.txt";
  {
    std::ofstream out(path);
    out << "x [info] stats: in 10 frames (5/s), 9 samples, 0 ignored, rejected 0 [none], 3 "
           "missing, 0 late\n"
           "x [info] final counters: in 1000 frames (442/s), 990 samples, 0 ignored, rejected 12 "
           "[counter-jump 10, bad-crc 2], 10 missing, 4 late\n";
  }
  EXPECT_EQ(count_missing(path.string()), std::optional<std::uint64_t>(10));
  {
    std::ofstream out(path, std::ios::app);
    out << "x [info] final counters: in 5 frames (1/s), 5 samples, 0 ignored, rejected 0 [none], "
           "0 missing, 0 late; published 4; out 28 frames (7/s), 0 dropped (ENOBUFS)\n";
  }
  EXPECT_EQ(count_frames_out(path.string()), std::optional<std::uint64_t>(28));
  {
    std::ofstream out(path);
    out << "x [info] candump: 400 frames (0 ignored, not sample frames), 390 samples, 10 "
           "rejected, 7 lost (counter gaps), 0 bad lines\n";
  }
  EXPECT_EQ(count_missing(path.string()), std::optional<std::uint64_t>(7));
  {
    std::ofstream out(path);
    out << "x [info] nothing here\n";
  }
  EXPECT_FALSE(count_missing(path.string()).has_value());
}

}  // namespace
}  // namespace gyroless::hil
