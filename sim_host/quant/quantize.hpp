// Post-training quantization of a float JEPA world model (kind 1) into the int8 model
// (kind 4, docs/quantization.md), calibrated on demonstrations. Host only: the
// calibration and the choice of steps use double; the file it writes is integer.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dreamchunk/model_format.hpp"
#include "demos/demo_file.hpp"

namespace dc {
namespace quant {

struct QuantizeOptions {
  int rollout_length = 30;   // calibration dreams follow the demonstrated actions this far
  int rollout_stride = 15;   // a calibration dream starts every this many steps
  // Latent step = headroom x (largest |z| seen) / 127; below 1 clips the rare outliers
  // of the LayerNorm output in exchange for a finer step (docs/quantization.md).
  double latent_headroom = 1.0;
  // Hidden activations (SiLU outputs): 8 (int8) or 16 (int16 steps into the int8
  // weights, the "16x8" scheme). Observations and actions enter as int16, the latent
  // is int8, in both.
  int activation_bits = 8;
  // The latent (pools, matcher, the predictor's input) and the action embedding: 8 or 16.
  int latent_bits = 8;
  // Weights: 8 (int8, int32 accumulators) or 16 (int16 per output channel, int64
  // accumulators; the file's weight tensors are int16, kFlagInt16Weights).
  int weight_bits = 8;
  // Activation domains' steps from this percentile of |value| over the calibration
  // samples (100: the maximum). The latent keeps its maximum (one grid for every dream).
  double calib_percentile = 100.0;
  // A layout option's setting: kAuto takes it where it pays (see each option).
  enum class Choice { kAuto, kOn, kOff };
  // Per-element input steps (kFlagElementInputs): each observation and action element
  // gets its own offset (the middle of its calibrated range) and step (3 x its half range
  // / 32767), folded into the first Linear's columns and bias; else one step per tensor.
  bool element_inputs = true;
  // Norms in Q15 with a 64-bit n x gamma (kFlagNormQ15); else Q11 in 32 bits. Auto: with
  // int16 activations or an int16 latent (int8 outputs gain nothing from it, and Q15
  // norms run the reference kernels).
  Choice norm_q15 = Choice::kAuto;
  // The predictor's output in its own int16 step and pred(.) + z in int32, 4x finer, into
  // the LayerNorm (kFlagWideResidual) where the sum fits (2^18 of those steps); else both
  // rounded to the LayerNorm's int16 input. Auto: with an int16 latent.
  Choice wide_residual = Choice::kAuto;
  // The input layers (is_input_layer: enc.w0 and act.w0, the RSSM's enc.w0 and
  // gru.in_a.w) in int16 with int8 weights elsewhere (kFlagInt16InputLayers; with few
  // columns their int8 rounding cannot average out). Auto: with int8 weights and an int16
  // latent (the RSSM's latent is always int16).
  Choice wide_input_layers = Choice::kAuto;
  // How the weights become integers: each to its nearest step, or GPTQ on the
  // calibration inputs with bias correction (quant/gptq.hpp). Auto: GPTQ with
  // int8 weights (measured: docs/quantization.md), nearest with int16 ones.
  enum class Rounding { kAuto, kNearest, kGptq };
  Rounding weight_rounding = Rounding::kAuto;
  bool gptq() const {
    return weight_rounding == Rounding::kGptq || (weight_rounding == Rounding::kAuto && weight_bits == 8);
  }
  double gptq_damp = 0.01;  // GPTQ's dampening, x the input covariance's mean diagonal
};

struct QuantizeReport {
  std::size_t encode_samples = 0;
  std::size_t predict_samples = 0;
  double latent_scale = 0.0;   // the one latent step s_z
  int saturated_multipliers = 0;  // ratios outside the representable shift range
  int coarsened_channels = 0;     // weight steps widened so that the int32 bias fits
  bool wide_residual = false;     // kFlagWideResidual set (asked for, and the sum fits)
  bool wide_residual_refused = false;  // asked for (or auto), but the sum would not fit
  bool gptq = false;                  // the weights were GPTQ-rounded
  int gptq_refused = 0;               // of them, layer blocks left at nearest rounding (see gptq_round)
  bool int16_input_layers = false;    // kFlagInt16InputLayers set
};

// float model view (kind 1) + demonstrations -> int8 model file bytes (kind 4).
bool quantize_jepa(const ModelView& float_model, const sim::DemoSet& calib, const QuantizeOptions& opt,
                   const std::string& metadata_json, std::vector<std::uint8_t>* file, QuantizeReport* report,
                   std::string* error);

// float RSSM view (kind 2) + demonstrations -> integer RSSM file bytes (kind 5,
// quantize_rssm.cpp). Uses activation_bits, weight_bits, weight_rounding, gptq_damp,
// calib_percentile and the
// calibration dreams' length and stride; the latent is always int16 with step 1 / 32767
// (latent_bits and latent_headroom do not apply).
bool quantize_rssm(const ModelView& float_model, const sim::DemoSet& calib, const QuantizeOptions& opt,
                   const std::string& metadata_json, std::vector<std::uint8_t>* file, QuantizeReport* report,
                   std::string* error);

// Agreement of the int8 model with the float one on demonstrations: latents, dreams and
// the matcher's choice. Every `chunk` steps of an episode the flow policy samples N
// chunks for the demonstrated observation; both models build their pools and, at phases
// 1 .. chunk - 1, match the demonstrated observations of those steps (d = 1, s = H).
struct AgreementReport {
  std::size_t ticks = 0;         // matched ticks
  std::size_t agreeing = 0;      // float and int8 chose the same candidate
  std::size_t grid_agreeing = 0;  // float and float-with-latents-on-the-int8-grid agree (the ceiling)
  std::size_t clear_ticks = 0;   // ticks whose float best-vs-second margin > 1 latent step
  std::size_t clear_agreeing = 0;
  double encode_rel_error = 0.0;  // ||z_q s_z - z|| / ||z|| over observations (mean)
  double dream_rel_error = 0.0;   // same over all dreams of the pools (mean)
  int chunk = 0;
  double dream_rel_error_first = 0.0;  // dreams one step ahead (phase 1)
  double dream_rel_error_last = 0.0;   // dreams chunk - 1 steps ahead
  // Per tick: the float model's best-vs-second margin relative to the best distance,
  // (d_2nd - d_best) / d_best, and whether the two models agreed (gap_histogram()).
  std::vector<float> gap_rel;
  std::vector<std::uint8_t> agree;
};
// int8_model may also be a float JEPA (kind 1): then it is compared as it is (no grid).
// A float RSSM (kind 2) is compared with its integer twin (kind 5) the same way.
bool measure_agreement(const ModelView& float_model, const ModelView& int8_model, const ModelView& policy,
                       const sim::DemoSet& demos, int candidates, std::uint64_t seed, AgreementReport* report,
                       std::string* error);

// The distribution of the float model's relative margin on all ticks and on the
// disagreeing ones, as text (one line per bin).
std::string gap_histogram(const AgreementReport& r);

// Diagnostic (host only): a float JEPA file (kind 1) whose Linear weights in `layers`
// (comma-separated: enc0,enc1,proj0,proj1,act0,act1,pred0,pred1,pred2 or "all") are
// rounded per output channel to a `bits`-bit symmetric grid, everything else float:
// measure_agreement() of this file against the original isolates the weights' share.
bool round_weights(const ModelView& float_model, int bits, const std::string& layers,
                   std::vector<std::uint8_t>* file, std::string* error);

}  // namespace quant
}  // namespace dc
