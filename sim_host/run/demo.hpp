// dreamchunk demo (the README's first command): the SO-101 insertion task with 1 deg of
// backlash and executed-action noise sigma = 0.2, run through the firmware tick with the
// shipped models for naive open loop (N = 1), Random Switch and DREAM-Chunk at
// N = 5, 10, 20; prints a table and writes a PNG of success against N with intervals,
// results.json, and results.md (the table in Markdown with the claims checked).
#pragma once

#include <cstdint>
#include <string>

namespace dc {
namespace sim {

struct DemoOptions {
  std::string task = "so101_pick_insert";
  std::string models_dir;          // MODELS/TASK/{policy,WM}.dcm
  std::string wm = "lewm";
  int episodes = 100;              // per setting
  std::uint64_t seed = 1;
  int jobs = 2;
  double sigma = 0.2;
  double backlash_deg = 1.0;
  int delay = 1;
  bool baselines = true;           // false: the DREAM-Chunk rows only (another world model)
  std::string out_dir = "demo_out";  // results.json, success_vs_n.png
};

// 0 on success; prints the table on stdout and the PNG path last.
int run_demo(const DemoOptions& options);

}  // namespace sim
}  // namespace dc
