// The flow policy's float inference: binding checks, determinism, the Euler integration
// and the de-normalisation, on a small seeded file (no libtorch needed).
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "policy/flow_policy.hpp"
#include "test_models.hpp"

using namespace dc;

namespace {

alignas(16) std::uint8_t g_file[64 * 1024];

ModelDims small_dims(std::uint32_t relative = 0) {
  ModelDims d;
  d[kDimRelative] = relative;
  d[kDimObs] = 5;
  d[kDimAction] = 2;
  d[kDimHidden] = 16;
  d[kDimChunk] = 4;
  d[kDimTimeFeatures] = 6;
  return d;
}

// Seeded weights (test_models.hpp) with positive normalisation scales, as a trainer writes.
std::size_t make_policy(std::uint64_t seed, std::uint32_t relative = 0) {
  Pcg32 rng(seed);
  struct Ctx {
    Pcg32* rng;
  } ctx{&rng};
  auto fill = [](void* c, const TensorSpec& spec, float* dst) {
    test::fill_seeded(static_cast<Ctx*>(c)->rng, spec, dst);
    if (spec.id == TensorId::kPolObsStd || spec.id == TensorId::kPolActStd)
      for (std::uint32_t i = 0; i < spec.rows; ++i) dst[i] = 0.5f + std::fabs(dst[i]);
  };
  std::size_t written = 0;
  const Error e = write_model(ModelKind::kFlowPolicy, small_dims(relative), 1e-6f, 1e-5f, fill, &ctx, g_file, sizeof g_file, &written);
  return e == Error::kOk ? written : 0;
}

}  // namespace

TEST_CASE("flow policy: binds a kind-3 file, refuses a world model, samples deterministic finite chunks") {
  const std::size_t n = make_policy(4);
  REQUIRE(n > 0);
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  policy::FlowPolicy p;
  REQUIRE(p.bind(v) == Error::kOk);
  CHECK(p.chunk_length() == 4);
  CHECK(p.action_dim() == 2);
  const float obs[5] = {0.1f, -0.2f, 0.3f, 0.0f, 1.0f};
  std::vector<float> a(3 * 4 * 2), b(3 * 4 * 2);
  Pcg32 r1(9), r2(9), r3(10);
  p.sample(obs, 3, r1, a.data());
  p.sample(obs, 3, r2, b.data());
  CHECK(a == b);
  for (float x : a) CHECK(std::isfinite(x));
  p.sample(obs, 3, r3, b.data());
  CHECK(a != b);
  // Candidates differ: each has its own noise.
  bool differ = false;
  for (int i = 0; i < 8; ++i) differ = differ || a[static_cast<std::size_t>(i)] != a[static_cast<std::size_t>(8 + i)];
  CHECK(differ);

  // A non-positive scale is refused.
  {
    ModelView bad = v;
    std::vector<float> neg(5, -1.0f);
    for (int i = 0; i < bad.tensor_count; ++i)
      if (bad.specs[i].id == TensorId::kPolObsStd) bad.data[i] = neg.data();
    policy::FlowPolicy q;
    CHECK(q.bind(bad) == Error::kBadDimensions);
  }
  const std::size_t wm = test::make_seeded_model(ModelKind::kJepa, test::small_jepa_dims(), 4, g_file, sizeof g_file);
  REQUIRE(wm > 0);
  REQUIRE(parse_model(ByteSpan{g_file, wm}, &v) == Error::kOk);
  policy::FlowPolicy q;
  CHECK(q.bind(v) == Error::kWrongModelKind);
}

TEST_CASE("flow policy: the sample is x0 + 5 Euler steps of the velocity, de-normalised") {
  const std::size_t n = make_policy(6);
  REQUIRE(n > 0);
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  policy::FlowPolicy p;
  REQUIRE(p.bind(v) == Error::kOk);
  const float obs[5] = {0.5f, 0.2f, -0.3f, 0.1f, 0.0f};
  std::vector<float> out(8);
  Pcg32 rng(3);
  p.sample(obs, 1, rng, out.data());
  // The same by hand from the public pieces.
  Pcg32 again(3);
  std::vector<float> x(8), vel(8), on(5);
  for (float& e : x) e = policy::standard_normal(again);
  p.normalise_obs(obs, on.data());
  for (int s = 0; s < 5; ++s) {
    p.velocity(on.data(), x.data(), static_cast<float>(s) * 0.2f, 1, vel.data());
    for (int i = 0; i < 8; ++i) x[static_cast<std::size_t>(i)] += 0.2f * vel[static_cast<std::size_t>(i)];
  }
  const float* mean = v.tensor(TensorId::kPolActMean);
  const float* sd = v.tensor(TensorId::kPolActStd);
  for (int k = 0; k < 4; ++k)
    for (int a = 0; a < 2; ++a) {
      const std::size_t i = static_cast<std::size_t>(k * 2 + a);
      CHECK(out[i] == doctest::Approx(x[i] * sd[a] + mean[a]).epsilon(1e-6));
    }
  // phi(0) = (0, 1, 0, 1, 0, 1).
  float phi[6];
  policy::FlowPolicy::time_features(0.0f, 6, phi);
  for (int j = 0; j < 3; ++j) {
    CHECK(phi[2 * j] == doctest::Approx(0.0f));
    CHECK(phi[2 * j + 1] == doctest::Approx(1.0f));
  }
}

TEST_CASE("flow policy: relative actions are offsets from the measured joints") {
  // The same weights, read once as absolute and once with the first action relative.
  std::vector<float> abs_out(8), rel_out(8);
  const float obs[5] = {0.7f, -0.4f, 0.2f, 0.1f, 0.0f};
  for (std::uint32_t relative : {0u, 1u}) {
    const std::size_t n = make_policy(8, relative);
    REQUIRE(n > 0);
    ModelView v;
    REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
    policy::FlowPolicy p;
    REQUIRE(p.bind(v) == Error::kOk);
    CHECK(p.relative_dims() == static_cast<int>(relative));
    Pcg32 rng(5);
    p.sample(obs, 1, rng, relative ? rel_out.data() : abs_out.data());
  }
  for (int k = 0; k < 4; ++k) {
    // Action 0 moves with the measured joint 0; action 1 (the gripper) stays absolute.
    CHECK(rel_out[static_cast<std::size_t>(2 * k)] == doctest::Approx(abs_out[static_cast<std::size_t>(2 * k)] + obs[0]).epsilon(1e-6));
    CHECK(rel_out[static_cast<std::size_t>(2 * k + 1)] == abs_out[static_cast<std::size_t>(2 * k + 1)]);
  }
  // More relative actions than actions is refused by the loader.
  CHECK(make_policy(8, 3) == 0);
}
