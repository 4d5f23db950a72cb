// The forward filter's activity in the log, in one wording for the live counters and the replay
// summary (docs/daemon.md, "Logging and counters"; docs/file-formats.md, "Log").
#pragma once

#include "gyroless/pipeline/pipeline.hpp"

#include <spdlog/logger.h>

namespace gyroless {

/// Over a stats period (whole_run false): the counts line, or instead the warning where the
/// model explained fewer than half of the estimates. Over a whole replay (whole_run true): the
/// counts line, and the warning after it in that case.
void log_filter_activity(spdlog::logger& log, const FilterActivity& a, bool whole_run);

}  // namespace gyroless
