// PNG plots through Debian's gnuplot (gnuplot-nox): whitespace-separated data files and one
// script per set of plots. 1000x600 pixels, pngcairo when gnuplot has it, else png.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace gyroless::hil {

struct PlotSeries {
  std::string title;  // legend entry
  int column{2};      // data column (1-based, gnuplot's using)
  std::string data;   // data file; empty: the plot's
  std::string style{"lines"};
};

struct PlotSpec {
  std::filesystem::path png;
  std::string title;
  std::string xlabel;
  std::string ylabel;
  std::string data;  // default data file of the series
  std::vector<PlotSeries> series;
  bool log_y{false};
};

/// "pngcairo" when this gnuplot has it, else "png"; empty when gnuplot cannot be run.
const std::string& gnuplot_terminal();

/// The gnuplot script that draws every spec (text, for tests and for users who want to edit it).
std::string gnuplot_script(const std::vector<PlotSpec>& specs, const std::string& terminal);

/// Writes `script_path` and runs gnuplot on it. Returns "" on success, else what went wrong.
std::string render_plots(const std::vector<PlotSpec>& specs,
                         const std::filesystem::path& script_path);

}  // namespace gyroless::hil
