// `dreamchunk m7-record`: the recording the Cortex-M7 tick image replays
// (firmware/include/dreamchunk/firmware/tick_recording.hpp), with the hash the host
// computes by replaying it through the same int8 execution cycle.
#pragma once

#include <cstdint>
#include <string>

#include "demos/demo_file.hpp"
#include "dreamchunk/model_format.hpp"

namespace dc {
namespace quant {

struct RecordOptions {
  int ticks = 120;
  int candidates = 10;
  int inference_delay = 1;
  std::uint64_t seed = 1;
};

// Observations from the demonstrations (episodes back to back), chunks sampled by the
// policy for each cycle's first observation. Writes `path`; *hash is the replay's.
bool write_tick_recording(const ModelView& int8_model, const ModelView& policy, const sim::DemoSet& demos,
                          const RecordOptions& opt, const std::string& path, std::uint32_t* hash, std::string* error);

}  // namespace quant
}  // namespace dc
