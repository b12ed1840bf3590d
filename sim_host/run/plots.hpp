// Trajectory plots of a traced episode: the commanded vs measured angle of one servo
// (backlash and quantisation visible) and the end-effector path vs its target.
// Writes DIR/trace.csv and renders PNGs with gnuplot (pngcairo or png terminal).
#pragma once

#include <string>
#include <vector>

#include "run/episode.hpp"

namespace dc {
namespace sim {

// Runs `gnuplot SCRIPT` (its stderr kept unless quiet); false with a named error when
// gnuplot is missing or fails. The one place the host tools call gnuplot.
bool run_gnuplot(const std::string& script, bool quiet, std::string* error);

bool write_plots(const std::string& dir, const TaskSpec& spec, const EpisodeResult& traced,
                 std::vector<std::string>* files, std::string* error);

}  // namespace sim
}  // namespace dc
