// Flow-matching chunk policy trainer (SPEC section 4) on demonstration files, exported
// as a model file of kind 3 that sim_host/policy/flow_policy.hpp runs with the core's
// kernels. Interpolant x_tau = (1 - tau) eps + tau A, velocity target A - eps,
// tau ~ U[0, 1]; AdamW. Chunks are the next H recorded actions, the last one repeated
// past the end of an episode.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "demos/demo_file.hpp"

namespace dc {
namespace train {

struct PolicyTrainConfig {
  int chunk = 0;            // H; 0 = the task's chunk length
  int hidden = 512;
  int time_features = 16;
  int steps = 4000;
  int batch = 256;
  double lr = 3e-4;
  int relative_dims = 0;      // first R actions relative to the first R observations (-1: all but the last, the gripper)
  bool cosine = true;         // linear warm-up (min(500, steps/10)) then cosine decay to 0
  double ema = 0.999;         // weight moving average exported (0: the last weights)
  double weight_decay = 1e-2;
  double val_fraction = 0.1;  // last episodes held out
  bool successful_only = true;
  std::uint64_t seed = 1;
  int threads = 1;  // more fight each other on a loaded 2-core machine (7x slower measured)
  int log_every = 50;
  bool progress = true;
  // An early checkpoint, written as a second model file (BID's weak policy, SPEC section 3):
  // after early_steps optimiser steps, the weights that would be exported then (the moving
  // average when ema > 0), to early_out. early_only: stop there, write nothing else (the
  // same weak file a full run writes, when the run's schedule is the same up to that step).
  int early_steps = 0;
  std::string early_out;
  bool early_only = false;
};

struct PolicyTrainReport {
  double first_loss = 0.0;  // mean of the first logged rows
  double last_loss = 0.0;
  double val_loss = 0.0;    // final validation loss (same estimator)
  int train_samples = 0;
  int val_samples = 0;
  double seconds = 0.0;
  double export_max_abs_diff = 0.0;  // core kernels vs libtorch on held-out rows
  double early_val_loss = 0.0;       // the early checkpoint's validation loss (when written)
  double early_seconds = 0.0;        // time from the start to the early checkpoint
};

// Trains and writes `out_path`; curves to csv/png when not empty.
bool train_policy(const sim::DemoSet& demos, const PolicyTrainConfig& config, const std::string& out_path,
                  const std::string& csv, const std::string& png, PolicyTrainReport* report, std::string* error);

}  // namespace train
}  // namespace dc
