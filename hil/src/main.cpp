// gyroless-hil: hardware-in-the-loop and simulation tools. Subcommands: simulate, compare,
// replay, study, run (docs/hil.md).
#include "gyroless/hil/capture.hpp"
#include "gyroless/hil/compare.hpp"
#include "gyroless/hil/replay.hpp"
#include "gyroless/hil/run.hpp"
#include "gyroless/hil/simulate.hpp"
#include "gyroless/hil/study.hpp"

#include "gyroless/core/guarded_main.hpp"

#include <CLI/CLI.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

namespace {

int hil_main(int argc, char** argv) {
  // Logs go to stderr: stdout stays free for data.
  spdlog::set_default_logger(spdlog::stderr_color_mt("gyroless-hil"));
  spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");

  CLI::App app{"gyroless-hil: simulation and hardware-in-the-loop tools for gyroless",
               "gyroless-hil"};
  app.require_subcommand(1);
  bool quiet = false;
  app.add_flag("-q,--quiet", quiet, "Only log warnings and errors");
  gyroless::hil::SimulateOptions simulate;
  CLI::App* simulate_cmd = gyroless::hil::add_simulate_command(app, simulate);
  gyroless::hil::CompareOptions compare;
  CLI::App* compare_cmd = gyroless::hil::add_compare_command(app, compare);
  gyroless::hil::ReplayOptions replay;
  CLI::App* replay_cmd = gyroless::hil::add_replay_command(app, replay);
  std::string decode_path;
  int decode_node = 1;
  CLI::App* decode_cmd = app.add_subcommand(
      "decode", "Print the estimates of a candump log of gyrolessd's output frames as RATES.csv "
                "(rate-state frames, with roll,sigma_roll from roll-state frames, else "
                "CANaerospace); bad lines go to stderr as file:line");
  decode_cmd->footer(R"(
Exit codes: 0 every line decoded; 64 usage; 65 bad lines or frames (on stderr as file:line,
skipped: every good row is printed); 66 the log cannot be opened; 74 reading it failed
part-way. See docs/hil.md.)");
  decode_cmd->add_option("log", decode_path, "candump log")->required();
  decode_cmd->add_option("--node-id", decode_node, "The daemon's [can] node_id")
      ->check(CLI::Range(1, 255))
      ->default_val(1);
  gyroless::hil::RunOptions run;
  CLI::App* run_cmd = gyroless::hil::add_run_command(app, run);
  run.argv.assign(argv, argv + argc);
  gyroless::hil::StudyOptions study;
  CLI::App* study_cmd = gyroless::hil::add_study_command(app, study);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints help, or the error and a hint
    return rc == 0 ? gyroless::hil::kExitOk : gyroless::hil::kExitUsage;
  }
  if (quiet) spdlog::set_level(spdlog::level::warn);
  if (simulate_cmd->parsed()) return gyroless::hil::run_simulate(simulate);
  if (compare_cmd->parsed()) return gyroless::hil::run_compare(compare);
  if (replay_cmd->parsed()) return gyroless::hil::run_replay(replay);
  if (study_cmd->parsed()) return gyroless::hil::run_study(study);
  if (run_cmd->parsed()) return gyroless::hil::run_run(run);
  if (decode_cmd->parsed()) return gyroless::hil::run_decode(decode_path, decode_node);
  return gyroless::hil::kExitUsage;
}

}  // namespace

int main(int argc, char** argv) {
  return gyroless::guarded_main("gyroless-hil", [&] { return hil_main(argc, argv); });
}
