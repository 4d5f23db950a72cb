#include "gyroless/hil/plot.hpp"

#include "gyroless/hil/output.hpp"
#include "gyroless/hil/process.hpp"

#include <spdlog/fmt/fmt.h>

#include <cstdio>
#include <fstream>
#include <sstream>

namespace gyroless::hil {
namespace {

// gnuplot string in double quotes: escape backslash and double quote.
std::string quoted(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') o += '\\';
    o += c;
  }
  o += '"';
  return o;
}

}  // namespace

const std::string& gnuplot_terminal() {
  static const std::string terminal = [] {
    std::FILE* p = ::popen("gnuplot -e 'set terminal' 2>&1", "r");
    if (!p) return std::string();
    std::string text;
    char buf[4096];
    std::size_t n = 0;
    while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) text.append(buf, n);
    const int rc = ::pclose(p);
    if (rc != 0 || text.find("png") == std::string::npos) return std::string();
    return std::string(text.find("pngcairo") != std::string::npos ? "pngcairo" : "png");
  }();
  return terminal;
}

std::string gnuplot_script(const std::vector<PlotSpec>& specs, const std::string& terminal) {
  std::string o = "# Written by gyroless-hil (docs/hil.md); run: gnuplot THIS_FILE\n";
  if (terminal == "pngcairo")
    o += "set terminal pngcairo size 1000,600 enhanced font 'DejaVu Sans,11' linewidth 1.5\n";
  else
    o += "set terminal png size 1000,600 enhanced\n";
  o += "set grid\nset key inside top right box opaque\nset datafile missing 'nan'\n";
  for (const PlotSpec& s : specs) {
    o += "set output " + quoted(s.png.string()) + "\n";
    o += "set title " + quoted(s.title) + " noenhanced\n";
    o += "set xlabel " + quoted(s.xlabel) + " noenhanced\n";
    o += "set ylabel " + quoted(s.ylabel) + " noenhanced\n";
    o += s.log_y ? "set logscale y\n" : "unset logscale y\n";
    o += "plot ";
    for (std::size_t i = 0; i < s.series.size(); ++i) {
      const PlotSeries& p = s.series[i];
      if (i) o += ", \\\n     ";
      o += fmt::format("{} using 1:{} with {} title {} noenhanced", quoted(p.data.empty() ? s.data : p.data),
                       p.column, p.style, quoted(p.title));
    }
    o += "\n";
  }
  o += "unset output\n";
  return o;
}

std::string render_plots(const std::vector<PlotSpec>& specs,
                         const std::filesystem::path& script_path) {
  const std::string& term = gnuplot_terminal();
  if (term.empty())
    return "gnuplot cannot be run or has no png terminal (install gnuplot-nox: scripts/deps.sh)";
  try {
    // gnuplot writes the PNGs itself: the same rule as for our own outputs, first.
    for (const PlotSpec& s : specs) fileio::check_output(s.png);
    AtomicFile f(script_path);
    f.write(gnuplot_script(specs, term));
    f.commit();
    const std::filesystem::path log = script_path.string() + ".err";
    const int rc = run_process({"gnuplot", script_path.string()}, {"/dev/null", "", log.string()});
    if (rc != 0) {
      std::ifstream in(log);
      std::stringstream ss;
      ss << in.rdbuf();
      return fmt::format("gnuplot {} exited with {}: {}", script_path.string(), rc, ss.str());
    }
    std::error_code ec;
    std::filesystem::remove(log, ec);
  } catch (const std::exception& e) {
    return e.what();
  }
  return {};
}

}  // namespace gyroless::hil
