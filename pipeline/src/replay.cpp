#include "gyroless/pipeline/replay.hpp"

#include "gyroless/fileio/guard.hpp"

#include "gyroless/can/candump.hpp"
#include "gyroless/pipeline/can_log.hpp"
#include "gyroless/pipeline/health.hpp"
#include "gyroless/pipeline/rates_csv.hpp"
#include "gyroless/pipeline/samples_csv.hpp"

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <optional>

namespace gyroless {

const char* to_string(ReplayStatus s) noexcept {
  switch (s) {
    case ReplayStatus::kOk: return "ok";
    case ReplayStatus::kBadData: return "bad input data";
    case ReplayStatus::kCannotOpenInput: return "cannot open input";
    case ReplayStatus::kReadError: return "read error";
    case ReplayStatus::kCannotCreateOutput: return "cannot create output";
    case ReplayStatus::kWriteError: return "write error";
  }
  return "?";
}

namespace {

std::string format_time(double t) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9f", t);
  return buf;
}

class Run {
 public:
  Run(const ReplayOptions& options, ReplayResult& result) : options_(options), result_(result) {}

  void bad_row(std::string message) {
    ++result_.bad_rows;
    if (result_.errors.size() >= options_.max_error_messages) return;
    if (options_.on_error) options_.on_error(message);
    result_.errors.push_back(std::move(message));
  }

 private:
  const ReplayOptions& options_;
  ReplayResult& result_;
};

/// The output: RATES.csv or a candump log of the output frames.
class Output {
 public:
  Output(const Config& config, const std::filesystem::path& path) {
    if (path.extension() == ".log") {
      log_.emplace(path, config);
    } else {
      csv_.emplace(path, config.filter.mode != FilterMode::kOff);
    }
  }
  PartialOutputFile& file() noexcept {
    return log_ ? static_cast<PartialOutputFile&>(*log_) : static_cast<PartialOutputFile&>(*csv_);
  }
  CanLogWriter* log() noexcept { return log_ ? &*log_ : nullptr; }
  /// `roll`: {angle, sigma} of the filter (RATES.csv with the filter's columns only).
  bool write(const Estimate& e, const double* roll = nullptr) noexcept {
    if (!log_) return csv_->write(e, roll);
    if (roll == nullptr) return log_->write(e);
    const can::RollValue r{roll[0], roll[1]};
    return log_->write(e, &r);
  }
  std::uint64_t rows() const noexcept { return log_ ? log_->rows() : csv_->rows(); }

 private:
  std::optional<RatesCsvWriter> csv_;
  std::optional<CanLogWriter> log_;
};

/// A health frame into the output log at the estimate's (sample) time, if one is due.
void maybe_write_health(HealthTracker& health, CanLogWriter& log, const Estimate& e,
                        const Pipeline& pipeline, std::uint64_t frames, std::uint64_t rejected,
                        std::uint64_t missing,
                        std::span<const can::ClusterIntakeCounters> intake) noexcept {
  if (!log.health_due(e.t)) return;
  can::Health h;
  h.state = daemon_state_of(e.quality);
  h.frames_received = static_cast<std::uint32_t>(frames);
  h.frames_rejected = static_cast<std::uint32_t>(rejected);
  h.samples_missing = static_cast<std::uint32_t>(missing);
  h.estimates_published = static_cast<std::uint32_t>(log.rows());
  log.write_health(e.t, h, health.update(e.t, pipeline, intake));
}

}  // namespace

bool is_candump_log(const std::filesystem::path& path) {
  if (path.extension() == ".log") return true;
  std::ifstream in(path, std::ios::binary);
  return in && in.peek() == '(';
}

ReplayResult replay(const Config& config, const std::filesystem::path& samples,
                    const std::filesystem::path& output, const ReplayOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  ReplayResult result;
  Run run(options, result);
  const auto finish = [&](ReplayStatus status, std::string message = {}) {
    result.status = status;
    result.message = std::move(message);
    result.elapsed_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
  };

  Pipeline pipeline(config);
  const auto fill_counters = [&] {
    result.counters = pipeline.counters();
    result.clusters.assign(pipeline.cluster_counters().begin(),
                           pipeline.cluster_counters().end());
  };

  // Input first: no output is created for an input that cannot be opened.
  const std::string name = samples.string();
  std::error_code ec;
  if (std::filesystem::is_directory(samples, ec)) {
    return finish(ReplayStatus::kCannotOpenInput, name + ": cannot open: is a directory");
  }
  auto buffer = std::make_unique<char[]>(std::size_t{1} << 20);
  std::ifstream in;
  in.rdbuf()->pubsetbuf(buffer.get(), std::streamsize{1} << 20);
  in.open(samples, std::ios::binary);
  if (!in.is_open()) {
    const int err = errno;
    return finish(ReplayStatus::kCannotOpenInput, name + ": cannot open: " + std::strerror(err));
  }
  // No output may replace it (nor the configuration or calibration files, registered when
  // they were read).
  fileio::register_input(samples);

  const bool candump = is_candump_log(samples);
  const bool smoothing = config.filter.mode == FilterMode::kSmoother;
  if (smoothing && output.extension() == ".log") {
    return finish(ReplayStatus::kCannotCreateOutput,
                  output.string() + ": [filter] mode = \"smoother\" writes RATES.csv only: its "
                  "estimates exist only once the whole recording is read, so there is no bus "
                  "timing to log them with (use mode = \"forward\" for a candump output)");
  }
  // The smoother's forward pass, kept for the backward one (replay.hpp: memory per instant).
  std::optional<RtsSmoother> smoother;
  if (smoothing) smoother.emplace(config.filter);
  PipelineCounters smoothing_counts;  // its forward pass's filter_* counters
  std::optional<Output> writer;
  try {
    writer.emplace(config, output);
  } catch (const OutputError& e) {
    return finish(ReplayStatus::kCannotCreateOutput, e.what());
  }
  result.written = writer->file().partial();
  result.candump_input = candump;
  result.candump_output = writer->log() != nullptr;
  HealthTracker health(config);
  std::optional<can::SampleIntake> intake;
  if (candump) intake.emplace(config.intake_specs(), config.can.intake);
  std::uint64_t csv_rows_seen = 0;  // the health frame's "frames received" for CSV input
  std::uint64_t csv_bad = 0;

  std::vector<std::uint16_t> ids;
  ids.reserve(config.clusters.size());
  for (const auto& c : config.clusters) ids.push_back(c.id);

  // Where each cluster's sample of the pending instant came from, for duplicate messages.
  std::vector<std::uint64_t> pending_line(config.clusters.size(), 0);
  double last_t = 0.0;
  bool have_t = false;

  const auto emit = [&](const Estimate* e) {
    if (e != nullptr && options.on_event) {
      for (const auto& ev : pipeline.fdir_events()) {
        bool warning = false;
        const std::string text = describe_fdir_event(ev.cluster, ev.event, &warning);
        options.on_event(text, warning);
      }
    }
    // A window estimator still filling its window has no estimate and no time it belongs to
    // yet (Merhav tags its estimates half a window back): such instants get no row, so that
    // RATES.csv time never goes backwards. They are counted.
    if (e != nullptr && e->quality == Quality::kInvalid && (e->flags & kFlagWarmingUp)) {
      ++result.warming_up;
    } else if (e != nullptr) {
      if (CanLogWriter* log = writer->log()) {
        if (intake) {
          const auto& ic = intake->counters();
          maybe_write_health(health, *log, *e, pipeline, ic.frames - ic.ignored,
                             ic.rejected_total(), ic.missing, intake->cluster_counters());
        } else {
          maybe_write_health(health, *log, *e, pipeline, csv_rows_seen, csv_bad, 0, {});
        }
      }
      if (smoother) {
        // Written after the backward pass; what its forward pass did is counted now.
        const FilteredEstimate& forward_pass = smoother->add(*e);
        count_filter_step(smoothing_counts, forward_pass, smoother->last_fused());
      } else if (pipeline.filtering()) {
        const double roll[2] = {pipeline.roll().rad, pipeline.roll().sigma_rad};
        writer->write(*e, roll);
      } else {
        writer->write(*e);
      }
    }
  };

  // One good sample into the pipeline; `where` is "file:line" for messages.
  // `phase`: the frame's (candump), or the configuration's at the row's exact time (CSV).
  const auto push = [&](std::uint16_t cluster, double t, const Channels& y, const Vec3& phase,
                        std::uint32_t excluded, std::uint64_t line, const auto& where) {
    const auto pushed = pipeline.push(cluster, t, y, phase, excluded);
    switch (pushed.status) {
      case PushStatus::kAccepted: {
        ++result.rows;
        emit(pushed.emitted);
        if (pushed.emitted != nullptr) std::fill(pending_line.begin(), pending_line.end(), 0);
        const auto index = static_cast<std::size_t>(pipeline.cluster_index(cluster));
        pending_line[index] = line;
        health.good_sample(index, t);
        last_t = t;
        have_t = true;
        break;
      }
      case PushStatus::kTimeBackwards:
        run.bad_row(where() + ": " + (candump ? "cluster " + std::to_string(cluster) + ": "
                                              : std::string("column t: ")) +
                    "time going backwards: t = " + format_time(t) + " s after t = " +
                    (have_t ? format_time(last_t) : std::string("?")) + " s");
        break;
      case PushStatus::kDuplicate: {
        const auto first =
            pending_line[static_cast<std::size_t>(pipeline.cluster_index(cluster))];
        run.bad_row(where() + ": duplicate sample: cluster " + std::to_string(cluster) +
                    " at t = " + format_time(t) + " s already given at line " +
                    std::to_string(first));
        break;
      }
      case PushStatus::kUnknownCluster:  // (the readers reject these already)
        run.bad_row(where() + ": column cluster: unknown cluster id " + std::to_string(cluster));
        break;
      case PushStatus::kTimeNotFinite:  // (likewise)
        run.bad_row(where() + ": column t: NaN/Inf not allowed");
        break;
    }
  };

  std::optional<ReplayStatus> fatal;
  std::string fatal_message;
  std::string error;
  if (candump) {
    can::CandumpReader reader(in, name);
    can::LogRecord record;
    can::Sample sample;
    const auto where = [&] { return name + ":" + std::to_string(reader.line()); };
    for (;;) {
      const auto status = reader.next(record, error);
      if (status == can::CandumpReader::Status::kEnd) break;
      if (status == can::CandumpReader::Status::kReadError) {
        fatal = ReplayStatus::kReadError;
        fatal_message = error;
        break;
      }
      if (status == can::CandumpReader::Status::kBadLine) {
        ++result.bad_lines;
        run.bad_row(error);
        continue;
      }
      const can::IntakeResult r = intake->push(record.frame, sample);
      if (r.abandoned_partial) {
        run.bad_row(where() + ": cluster " + std::to_string(r.cluster_id) +
                    ": a new segment 0 abandons the partly received sample before it: " +
                    can::reject_name(can::Reject::kSegmentMissing) + " (" +
                    can::to_string(can::Reject::kSegmentMissing) + ")");
      }
      if (r.disposition == can::Disposition::kRejected) {
        run.bad_row(where() + ": cluster " + std::to_string(r.cluster_id) +
                    ": rejected frame: " + can::reject_name(r.reject) + " (" +
                    can::to_string(r.reject) + ")");
      } else if (r.disposition == can::Disposition::kSample) {
        push(sample.cluster_id, sample.t, sample.y, sample.phase_rad, sample.excluded_channels,
             reader.line(), where);
      }
      if (writer->file().failed()) break;
    }
    result.lines = reader.line();
    result.intake = intake->counters();
    result.intake_clusters.assign(intake->cluster_counters().begin(),
                                  intake->cluster_counters().end());
  } else {
    SamplesCsvReader reader(in, name, ids);
    SampleRow row;
    const auto where = [&] { return reader.name() + ":" + std::to_string(row.line); };
    for (;;) {
      const auto status = reader.next(row, error);
      if (status == SamplesCsvReader::Status::kEnd) break;
      if (status == SamplesCsvReader::Status::kFatal) {
        if (reader.read_failed()) {
          fatal = ReplayStatus::kReadError;
          fatal_message = error;
        } else {
          run.bad_row(error);
        }
        break;
      }
      ++csv_rows_seen;
      if (status == SamplesCsvReader::Status::kBadRow) {
        ++csv_bad;
        run.bad_row(error);
        continue;
      }
      // The drive phase from the exact time: 2 pi f t of a double t = 1.7e9 s (an epoch time)
      // would be 1.5e-3 rad off at 1 kHz (core/split_time.hpp).
      const ClusterConfig* c = config.find_cluster(row.cluster);
      if (c == nullptr) {  // (the reader rejects unknown clusters already)
        run.bad_row(where() + ": column cluster: unknown cluster id " + std::to_string(row.cluster));
        continue;
      }
      push(row.cluster, row.t, row.y, c->geometry.phase_at(row.time), 0, row.line, where);
      if (writer->file().failed()) break;
    }
    result.lines = reader.line();
  }

  if (!writer->file().failed()) emit(pipeline.flush());
  if (smoother) {
    for (const FilteredEstimate& f : smoother->smooth()) {
      const double roll[2] = {f.roll_rad, f.roll_sigma_rad};
      if (!writer->write(f.estimate, roll)) break;
    }
  }
  result.outputs = writer->rows();
  if (CanLogWriter* log = writer->log()) {
    result.frames_written = log->frames();
    result.health_frames = log->health_frames();
  }
  fill_counters();
  if (smoother) {
    result.counters.filter_fused = smoothing_counts.filter_fused;
    result.counters.filter_opened = smoothing_counts.filter_opened;
    result.counters.filter_restarts = smoothing_counts.filter_restarts;
  }

  try {
    if (!fatal && !writer->file().failed() && result.bad_rows == 0) {
      writer->file().commit();
      result.written = output;
      return finish(ReplayStatus::kOk);
    }
    writer->file().close_partial();
  } catch (const OutputError& e) {
    return finish(ReplayStatus::kWriteError, e.what());
  }
  if (fatal) return finish(*fatal, fatal_message);
  return finish(ReplayStatus::kBadData);
}

}  // namespace gyroless
