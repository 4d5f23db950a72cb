// gyrolessd: command line, logging and exit codes (the logic behind daemon/src/main.cpp).
#pragma once

#include "gyroless/pipeline/replay.hpp"

namespace gyroless {

/// Process exit codes (sysexits.h values), documented in docs/file-formats.md.
enum ExitCode : int {
  kExitOk = 0,
  kExitUsage = 64,       // EX_USAGE: bad command line
  kExitDataErr = 65,     // EX_DATAERR: bad rows / header in the samples file
  kExitNoInput = 66,     // EX_NOINPUT: config or samples file cannot be opened
  kExitUnavailable = 69, // EX_UNAVAILABLE: live mode: a CAN interface cannot be opened
  kExitSoftware = 70,    // EX_SOFTWARE: internal error (a bug)
  kExitOsErr = 71,       // EX_OSERR: live mode: epoll / timerfd / signalfd cannot be created
  kExitCantCreate = 73,  // EX_CANTCREAT: the output cannot be created
  kExitIoErr = 74,       // EX_IOERR: reading the input or writing the output failed part-way
  kExitNoPerm = 77,      // EX_NOPERM: live mode: a [daemon] real-time option is not permitted
  kExitConfig = 78,      // EX_CONFIG: the configuration file is invalid
};

/// The exit code for a replay outcome.
int exit_code(ReplayStatus status) noexcept;

/// Runs gyrolessd with this command line; returns the process exit code. Logs to stderr (in
/// the journal's format when stderr is the journal).
int gyrolessd_main(int argc, char** argv);

}  // namespace gyroless
