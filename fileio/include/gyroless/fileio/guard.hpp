// No output may destroy an input. Every file a gyroless process reads is registered here (by
// device and inode, so hard links and symbolic links count); every file it is about to create
// or replace is checked first: refused when it is one of those inputs, or when it exists and
// is not a regular file (a FIFO or a device would be deleted and replaced by the rename that
// commits an output: as root, `--output /dev/null` replaced /dev/null).
// Thread-safe; the registry lives for the process.
#pragma once

#include <sys/stat.h>

#include <filesystem>
#include <string>

namespace gyroless::fileio {

/// Registers `path` as an input of this process (nothing happens when it does not exist).
/// read_regular_file() does this itself; streams opened otherwise call it.
void register_input(const std::filesystem::path& path);
void register_input(const std::filesystem::path& path, const struct stat& info);

/// "" when `path` may be written (absent, or a regular file that is no input of this process),
/// else why not, naming the file: "OUT: refusing to write the output: it is the input IN (the
/// same file)" / "OUT: refusing to write the output: it exists and is a FIFO, not a regular
/// file".
std::string output_problem(const std::filesystem::path& path);

/// Clears the registry (tests only).
void forget_inputs_for_tests();

}  // namespace gyroless::fileio
