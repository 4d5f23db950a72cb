// gyroless-cal: command line, logging and exit codes (the logic behind calibration/src/main.cpp).
#pragma once

namespace gyroless::calibration {

/// Process exit codes: the sysexits.h values gyrolessd uses (docs/calibration.md, "Exit codes").
enum CalExitCode : int {
  kCalExitOk = 0,
  kCalExitUsage = 64,       // bad command line
  kCalExitDataErr = 65,     // the recording does not support a calibration; unobservable; no
                            // convergence
  kCalExitNoInput = 66,     // the recording or plan cannot be opened
  kCalExitSoftware = 70,    // internal error
  kCalExitCantCreate = 73,  // the output cannot be created
  kCalExitIoErr = 74,       // reading or writing failed part-way
  kCalExitConfig = 78,      // the plan file is invalid
};

/// Runs gyroless-cal with this command line; returns the exit code. Logs to stderr.
int gyroless_cal_main(int argc, char** argv);

}  // namespace gyroless::calibration
