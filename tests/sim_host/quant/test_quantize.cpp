// dreamchunk quantize on the shipped LeWM, EB-JEPA and RSSM models (SO-101 pick-insert):
// a valid, smaller kind-4 (JEPA) or kind-5 (RSSM) file, the same bytes every run, and its agreement with the
// float model on held-out demonstrations. The agreement figures are printed (they are
// the measurement, docs/quantization.md); the checks are floors that catch a broken
// scheme, not the figures themselves.
#include <doctest/doctest.h>

#include <cstdio>
#include <string>

#include "dreamchunk/quant/jepa_int8_model.hpp"
#include "quant/quantize.hpp"
#include "train/export.hpp"

using namespace dc;

namespace {

// A shipped model (path under models/) and a checked-in demonstration file (tests/data),
// or the test stops here.
void load_shipped(const std::string& path, train::LoadedModel* m) {
  std::string error;
  REQUIRE_MESSAGE(train::load_model_file(std::string(DC_SHIPPED_MODELS_DIR) + "/" + path, m, &error), error);
}
void load_test_demos(const char* name, sim::DemoSet* d) {
  std::string error;
  REQUIRE_MESSAGE(sim::read_demos(std::string(DC_TEST_DATA_DIR) + "/" + name, d, &error), error);
}

// wm "rssm": quantize_rssm (kind 5; latent_bits does not apply), else quantize_jepa.
void check_model(const char* wm, int latent_bits = 8, int activation_bits = 8, double agreement_floor = 0.5,
                 int weight_bits = 8, double max_rel_error = 0.1, bool element_inputs = true,
                 bool int16_input_layers = false, bool gptq = false) {
  const bool rssm = std::string(wm) == "rssm";
  train::LoadedModel fm, pm;
  sim::DemoSet calib, held;
  std::string error;
  load_shipped(std::string("so101_pick_insert/") + wm + ".dcm", &fm);
  load_shipped("so101_pick_insert/policy.dcm", &pm);
  load_test_demos("so101_pick_insert_calib5.demos", &calib);
  load_test_demos("so101_pick_insert_heldout3.demos", &held);
  std::vector<std::uint8_t> a, b;
  quant::QuantizeReport rep;
  quant::QuantizeOptions opt;
  opt.latent_bits = latent_bits;
  opt.activation_bits = activation_bits;
  opt.weight_bits = weight_bits;
  using Choice = quant::QuantizeOptions::Choice;
  opt.element_inputs = element_inputs;  // kind 4 only, as the two below
  opt.norm_q15 = opt.wide_residual = element_inputs ? Choice::kAuto : Choice::kOff;
  opt.wide_input_layers = int16_input_layers ? Choice::kOn : Choice::kOff;
  opt.weight_rounding = gptq ? quant::QuantizeOptions::Rounding::kGptq : quant::QuantizeOptions::Rounding::kNearest;
  const auto quantize = rssm ? quant::quantize_rssm : quant::quantize_jepa;
  INFO(error);
  REQUIRE(quantize(fm.view, calib, opt, "{}", &a, &rep, &error));
  REQUIRE(quantize(fm.view, calib, opt, "{}", &b, &rep, &error));
  CHECK(a == b);  // deterministic
  CHECK(rep.saturated_multipliers == 0);
  CHECK(rep.gptq_refused == 0);
  CHECK(rep.gptq == gptq);
  // int8 weights: under a third of the float file; int16 weights: under two thirds.
  CHECK(a.size() * 3 < fm.size * (weight_bits == 16 ? 2 : 1));
  ModelView qv;
  REQUIRE(parse_model(ByteSpan{a.data(), a.size()}, &qv) == Error::kOk);
  CHECK(qv.kind == (rssm ? ModelKind::kRssmInt8 : ModelKind::kJepaInt8));
  quant::AgreementReport ar;
  REQUIRE(quant::measure_agreement(fm.view, qv, pm.view, held, 10, 1, &ar, &error));
  const double agree = static_cast<double>(ar.agreeing) / static_cast<double>(ar.ticks);
  // Layout flags: kind 4's per the options, kind 5 only the weight width.
  // Auto: Q15 norms with 16-bit activations or latent, the wide residual with a 16-bit latent.
  const bool q15 = element_inputs && (activation_bits == 16 || latent_bits == 16);
  const std::uint32_t jepa_flags = (element_inputs ? kFlagElementInputs : 0u) | (q15 ? kFlagNormQ15 : 0u) |
                                   (rep.wide_residual ? kFlagWideResidual : 0u);
  const bool input_layers = int16_input_layers && weight_bits == 8;
  // kFlagInt16InputLayers: the input layers int16 (enc.w0 and act.w0; the RSSM's enc.w0
  // and gru.in_a.w), every other weight int8.
  if (input_layers) {
    CHECK(qv.tensor_i16(TensorId::kEncW0) != nullptr);
    CHECK(qv.tensor_i16(rssm ? TensorId::kInAW : TensorId::kActW0) != nullptr);
    CHECK(qv.tensor_i8(TensorId::kEncW1) != nullptr);
    CHECK(qv.tensor_i8(rssm ? TensorId::kBlockW : TensorId::kPredW0) != nullptr);
  }
  CHECK((qv.flags & kInt8LayoutFlags) == ((weight_bits == 16 ? kFlagInt16Weights : 0u) |
                                          (input_layers ? kFlagInt16InputLayers : 0u) | (rssm ? 0u : jepa_flags)));
  // The wide residual fits the LeWM (and is taken); EB-JEPA's small predictor output does not.
  CHECK(rep.wide_residual == (element_inputs && latent_bits == 16 && std::string(wm) == "lewm"));
  std::printf("%s int8 (latent %d, activations %d, weights %d bits%s, %s rounding, %s inputs, Q%d norms) vs float, N = 10, %zu held-out ticks: same choice %.1f %% (float on the latent grid %.1f %%; clear-margin ticks %.1f %%); "
              "latent relative error encode %.4f, dreams 1 step %.4f, %d steps %.4f\n",
              wm, latent_bits, activation_bits, weight_bits, int16_input_layers ? " (input layers 16)" : "",
              gptq ? "GPTQ" : "nearest", rssm ? "tensor" : (element_inputs ? "element" : "tensor"),
              !rssm && q15 ? 15 : 11, ar.ticks, 100.0 * agree, 100.0 * static_cast<double>(ar.grid_agreeing) / static_cast<double>(ar.ticks),
              100.0 * static_cast<double>(ar.clear_agreeing) / static_cast<double>(ar.clear_ticks),
              ar.encode_rel_error, ar.dream_rel_error_first, ar.chunk - 1, ar.dream_rel_error_last);
  CHECK(ar.ticks > 300);
  CHECK(ar.encode_rel_error < max_rel_error);
  CHECK(ar.dream_rel_error_first < max_rel_error);
  CHECK(agree > agreement_floor);
}

}  // namespace

TEST_CASE("quantize: LeWM") { check_model("lewm"); }
// The RSSM variant that agrees (docs/quantization.md): int16 activations and weights.
TEST_CASE("quantize: RSSM, int16 activations and weights") { check_model("rssm", 16, 16, 0.97, 16); }
#ifndef DC_QUANTIZE_TEST_ONE_CASE
TEST_CASE("quantize: EB-JEPA") { check_model("ebjepa"); }
TEST_CASE("quantize: LeWM, int16 latent and activations") { check_model("lewm", 16, 16, 0.85); }
// The shipped variant (models/so101_pick_insert/lewm.int8.dcm, scripts/quantize_models.sh).
TEST_CASE("quantize: LeWM, int16 latent, activations and weights") { check_model("lewm", 16, 16, 0.98, 16); }
// int8 weights but the input layers', GPTQ-rounded: the variant with int8 weights that
// agrees (docs/quantization.md).
TEST_CASE("quantize: LeWM, 16 / 16 / 8 bits, int16 input layers, GPTQ") {
  check_model("lewm", 16, 16, 0.98, 8, 0.1, /*element_inputs=*/true, /*int16_input_layers=*/true, /*gptq=*/true);
}
// The layout before per-element inputs and Q15 norms (flags 0 / kFlagInt16Weights only).
TEST_CASE("quantize: LeWM, 16 / 16 / 16 bits, per-tensor inputs and Q11 norms") {
  check_model("lewm", 16, 16, 0.97, 16, 0.1, false);
}
// All-int8 RSSM: a one-hot category flips wherever a logit margin is below the int8
// error, hence the large latent errors (docs/quantization.md).
TEST_CASE("quantize: RSSM, all int8") { check_model("rssm", 16, 8, 0.4, 8, 0.5); }
// int8 weights with int16 activations, GPTQ-rounded, the input layers int16 (the RSSM's
// defaults with --weight-bits 8).
TEST_CASE("quantize: RSSM, int16 activations, int8 weights, int16 input layers, GPTQ") {
  check_model("rssm", 16, 16, 0.85, 8, 0.1, /*element_inputs=*/true, /*int16_input_layers=*/true, /*gptq=*/true);
}
#endif

TEST_CASE("quantize: refuses a model of the other family") {
  train::LoadedModel rm;
  sim::DemoSet calib;
  std::string error;
  load_shipped("so101_pick_insert/rssm.dcm", &rm);
  load_test_demos("so101_pick_insert_calib5.demos", &calib);
  std::vector<std::uint8_t> out;
  quant::QuantizeReport rep;
  CHECK_FALSE(quant::quantize_jepa(rm.view, calib, quant::QuantizeOptions{}, "{}", &out, &rep, &error));
  CHECK(error.find("not a JEPA") != std::string::npos);
  train::LoadedModel jm;
  load_shipped("so101_pick_insert/lewm.dcm", &jm);
  CHECK_FALSE(quant::quantize_rssm(jm.view, calib, quant::QuantizeOptions{}, "{}", &out, &rep, &error));
  CHECK(error.find("not an RSSM") != std::string::npos);
}

TEST_CASE("quantize: the agreement check refuses a policy of another task") {
  // The Panda policy (14 observations, 8 actions) against the SO-101 LeWM: a named
  // error, not chunks read past the policy's action rows.
  train::LoadedModel fm, pm;
  sim::DemoSet calib, held;
  std::string error;
  load_shipped("so101_pick_insert/lewm.dcm", &fm);
  load_shipped("panda_insert_perturbed/policy.dcm", &pm);
  load_test_demos("so101_pick_insert_calib5.demos", &calib);
  load_test_demos("so101_pick_insert_heldout3.demos", &held);
  std::vector<std::uint8_t> q;
  quant::QuantizeReport rep;
  REQUIRE(quant::quantize_jepa(fm.view, calib, quant::QuantizeOptions{}, "{}", &q, &rep, &error));
  ModelView qv;
  REQUIRE(parse_model(ByteSpan{q.data(), q.size()}, &qv) == Error::kOk);
  quant::AgreementReport ar;
  CHECK_FALSE(quant::measure_agreement(fm.view, qv, pm.view, held, 10, 1, &ar, &error));
  CHECK(error.find("do not match the world model") != std::string::npos);
}

TEST_CASE("quantize: per-element inputs refuse calibration data beyond their Q8.24 range") {
  // An observation element at 200 (|x| < 128 is Q8.24's range): a named error with the
  // way out; per-tensor inputs (Q16.16) take the same data.
  train::LoadedModel fm;
  sim::DemoSet calib;
  std::string error;
  load_shipped("so101_pick_insert/lewm.dcm", &fm);
  load_test_demos("so101_pick_insert_calib5.demos", &calib);
  calib.observations[3] = 200.0f;
  std::vector<std::uint8_t> q;
  quant::QuantizeReport rep;
  quant::QuantizeOptions opt;
  CHECK_FALSE(quant::quantize_jepa(fm.view, calib, opt, "{}", &q, &rep, &error));
  CHECK(error.find("Q8.24") != std::string::npos);
  opt.element_inputs = false;
  CHECK(quant::quantize_jepa(fm.view, calib, opt, "{}", &q, &rep, &error));
}
