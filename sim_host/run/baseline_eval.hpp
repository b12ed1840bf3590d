// The baselines of `dreamchunk eval` (SPEC section 3): rtc, bid, bid-full, adaptive, and
// naive with d >= s, run through the firmware tick with the chunk queue of
// run/baseline_source.hpp. The DREAM-Chunk methods (and naive with d < s) stay in run/eval.cpp.
#pragma once

#include <string>

#include "run/eval.hpp"

namespace dc {
namespace sim {

// True when the method (at execution horizon `horizon`) runs here rather than through the
// core's execution cycle.
bool runs_as_baseline(const EvalConfig& cfg, int horizon);

// Same contract and result fields as run_eval; dreams are not used (coverage, predictor
// steps 0; switch_rate: adaptive chunking's switches per delivered chunk).
bool run_baseline_eval(const std::string& task, const EvalConfig& config, EvalResult* result, std::string* error);

}  // namespace sim
}  // namespace dc
