// Exit codes of gyroless-hil (sysexits.h values, plus 1 for a failed acceptance check).
#pragma once

namespace gyroless::hil {

inline constexpr int kExitOk = 0;
inline constexpr int kExitAcceptance = 1;  // compare: an --max-rms threshold was exceeded
inline constexpr int kExitUsage = 64;      // EX_USAGE: bad command line
inline constexpr int kExitDataErr = 65;    // EX_DATAERR: bad input rows or header
inline constexpr int kExitNoInput = 66;    // EX_NOINPUT: an input file cannot be opened
inline constexpr int kExitUnavailable = 69; // EX_UNAVAILABLE: replay/run: no CAN interface
inline constexpr int kExitSoftware = 70;   // EX_SOFTWARE: internal error
inline constexpr int kExitCantCreate = 73; // EX_CANTCREAT: compare: an output cannot be written
inline constexpr int kExitIo = 74;         // EX_IOERR: simulate: cannot write; compare: read error

}  // namespace gyroless::hil
