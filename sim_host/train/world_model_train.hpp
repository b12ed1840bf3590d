// `dreamchunk train wm`: trains a world model of SPEC section 2 (LeWM, EB-JEPA, RSSM, or
// the frozen-policy-encoder ablation, exported as a JEPA file) on a demonstration file and exports it to the core's model format, with the training
// config as metadata (docs/world-models.md). No libtorch in this header.
#pragma once

#include <CLI/CLI.hpp>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "demos/demo_file.hpp"

namespace dc {
namespace train {

struct WmConfig {
  std::string kind = "lewm";  // lewm | ebjepa | rssm | frozen
  std::string policy;         // frozen: the flow-policy file whose first layer is the encoder
  // Sizes (defaults for 2 CPU cores and a 30 Hz tick; the paper's are 512 / 256).
  int hidden = 256, embed = 128;
  int latent = 128, action_hidden = 128, action_embed = 128, pred_hidden = 256;  // JEPA
  int deter = 128, cats = 16, classes = 16, blocks = 4;                          // RSSM
  int steps = 3000;
  int batch = 0;     // 0: 256 transitions (JEPA), 16 sequences (RSSM)
  int seq_len = 16;  // RSSM training sequences
  int rollout = 1;   // JEPA predictor steps in the loss (1: SPEC's one-step loss)
  double lr = 0.0;   // 0: 1e-3 (JEPA), 3e-4 (RSSM)
  double grad_clip = 10.0;
  std::uint64_t seed = 1;
  int threads = 1;  // 2 is slower while other jobs share the 2 cores (docs/world-models.md)
  double val_fraction = 0.1;  // episodes held out
  double reg_weight = -1;     // JEPA regulariser weight (SIGReg / VICReg); < 0: the kind's default
  int sigreg_dirs = 256;      // SIGReg random unit directions, fixed at the start (1024 in LeWM)
  int log_every = 25;
  int dream_steps = 29;
  std::string csv, png;
  bool progress = true;
  float rms_eps = 1e-6f, ln_eps = 1e-5f;
};

struct WmReport {
  std::vector<std::string> terms;     // loss columns (train terms, then val_ terms)
  std::vector<double> final_terms;    // the last logged row
  double train_pred = 0, val_pred = 0;  // one-step prediction loss on fixed train / val sets
  double seconds = 0, ms_per_1000 = 0;
  // Dream quality on validation episodes: a `dream_steps` dream driven by the recorded
  // actions against the encodings of the recorded observations (L2, the matcher's metric).
  double dream_dist = 0;    // mean over starts and steps 1..dream_steps
  double dream1_dist = 0;   // step 1 only
  double static_dist = 0;   // ||e(o_t) - e(o_t+k)||: a model that predicts no motion
  double random_dist = 0;   // mean ||e(o_i) - e(o_j)|| over random pairs
  double dream_part_dist = 0;  // RSSM: the same over the z part only (encodings have h = 0)
  double pick_rate = 0;     // the recorded-action dream nearest among 8 candidates (see doc)
  std::string metadata;     // the JSON written into the file
  int first_logged_rows = 0;
  double head_loss = 0, tail_loss = 0;  // mean total train loss over the first / last 10 rows
};

struct TrainedWm;  // the torch networks and normalisers (wm_nets.hpp / world_model_train.cpp)

// Trains, evaluates and exports to `out_path` (if not empty). `demo_name` goes into the
// metadata. If `keep` is given it receives the trained networks (tests).
bool train_world_model(const sim::DemoSet& demos, const std::string& demo_name, const WmConfig& cfg,
                       const std::string& out_path, WmReport* report, std::string* error,
                       TrainedWm* keep = nullptr);

// Registers `wm` on the `train` subcommand.
void add_world_model_command(CLI::App* train);

}  // namespace train
}  // namespace dc
