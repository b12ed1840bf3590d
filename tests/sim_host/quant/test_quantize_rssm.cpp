// dreamchunk quantize on the shipped RSSM (SO-101 pick-insert): a valid, smaller kind-5
// file, the same bytes every run, and its agreement with the float model on held-out
// demonstrations. The figures are printed (docs/quantization.md has the 20 + 10-episode
// measurement); the checks are floors that catch a broken scheme.
#include <doctest/doctest.h>

#include <cstdio>
#include <string>

#include "dreamchunk/quant/rssm_int8_model.hpp"
#include "quant/quantize.hpp"
#include "train/export.hpp"

using namespace dc;

namespace {

void check_rssm(int activation_bits, int weight_bits, double agreement_floor) {
  const std::string models = std::string(DC_SHIPPED_MODELS_DIR) + "/so101_pick_insert/";
  train::LoadedModel fm, pm;
  sim::DemoSet calib, held;
  std::string error;
  REQUIRE(train::load_model_file(models + "rssm.dcm", &fm, &error));
  REQUIRE(train::load_model_file(models + "policy.dcm", &pm, &error));
  REQUIRE(sim::read_demos(std::string(DC_TEST_DATA_DIR) + "/so101_pick_insert_calib5.demos", &calib, &error));
  REQUIRE(sim::read_demos(std::string(DC_TEST_DATA_DIR) + "/so101_pick_insert_heldout3.demos", &held, &error));
  std::vector<std::uint8_t> a, b;
  quant::QuantizeReport rep;
  quant::QuantizeOptions opt;
  opt.activation_bits = activation_bits;
  opt.weight_bits = weight_bits;
  REQUIRE(quant::quantize_rssm(fm.view, calib, opt, "{}", &a, &rep, &error));
  REQUIRE(quant::quantize_rssm(fm.view, calib, opt, "{}", &b, &rep, &error));
  CHECK(a == b);  // deterministic
  CHECK(rep.saturated_multipliers == 0);
  // int8 weights: under a third of the float file; int16 weights: under two thirds.
  CHECK(a.size() * 3 < fm.size * (weight_bits == 16 ? 2 : 1));
  ModelView qv;
  REQUIRE(parse_model(ByteSpan{a.data(), a.size()}, &qv) == Error::kOk);
  CHECK(qv.kind == ModelKind::kRssmInt8);
  quant::AgreementReport ar;
  REQUIRE(quant::measure_agreement(fm.view, qv, pm.view, held, 10, 1, &ar, &error));
  const double agree = static_cast<double>(ar.agreeing) / static_cast<double>(ar.ticks);
  std::printf("RSSM integer (activations %d, weights %d bits) vs float, N = 10, %zu held-out ticks: same choice %.1f %% "
              "(float on the latent grid %.1f %%); latent relative error encode %.4f, dreams 1 step %.4f, %d steps %.4f\n",
              activation_bits, weight_bits, ar.ticks, 100.0 * agree,
              100.0 * static_cast<double>(ar.grid_agreeing) / static_cast<double>(ar.ticks), ar.encode_rel_error,
              ar.dream_rel_error_first, ar.chunk - 1, ar.dream_rel_error_last);
  CHECK(ar.ticks > 300);
  CHECK(agree > agreement_floor);
}

}  // namespace

// The variant that agrees (docs/quantization.md).
TEST_CASE("quantize: RSSM, int16 activations and weights") { check_rssm(16, 16, 0.97); }
#ifndef DC_QUANTIZE_TEST_ONE_CASE
TEST_CASE("quantize: RSSM, all int8") { check_rssm(8, 8, 0.4); }
TEST_CASE("quantize: RSSM, int16 activations, int8 weights") { check_rssm(16, 8, 0.7); }
#endif

TEST_CASE("quantize: quantize_rssm refuses a model that is not a float RSSM") {
  const std::string models = std::string(DC_SHIPPED_MODELS_DIR) + "/so101_pick_insert/";
  train::LoadedModel jm;
  sim::DemoSet calib;
  std::string error;
  REQUIRE(train::load_model_file(models + "lewm.dcm", &jm, &error));
  REQUIRE(sim::read_demos(std::string(DC_TEST_DATA_DIR) + "/so101_pick_insert_calib5.demos", &calib, &error));
  std::vector<std::uint8_t> out;
  quant::QuantizeReport rep;
  CHECK_FALSE(quant::quantize_rssm(jm.view, calib, quant::QuantizeOptions{}, "{}", &out, &rep, &error));
  CHECK(error.find("not an RSSM") != std::string::npos);
}
