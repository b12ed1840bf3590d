// The baselines' rules (SPEC section 3) on hand-built cases, and the analytic vector-Jacobian
// product of the exported flow network against central finite differences, on a seeded
// policy and on a shipped trained one.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "policy/flow_policy.hpp"
#include "policy/flow_vjp.hpp"
#include "test_models.hpp"
#include "train/export.hpp"

using namespace dc;

namespace {

alignas(16) std::uint8_t g_file[64 * 1024];

ModelDims small_dims() {
  ModelDims d;
  d[kDimObs] = 5;
  d[kDimAction] = 2;
  d[kDimHidden] = 16;
  d[kDimChunk] = 4;
  d[kDimTimeFeatures] = 6;
  return d;
}

std::size_t make_policy(std::uint64_t seed) {
  Pcg32 rng(seed);
  auto fill = [](void* c, const TensorSpec& spec, float* dst) {
    test::fill_seeded(c, spec, dst);
    if (spec.id == TensorId::kPolObsStd || spec.id == TensorId::kPolActStd)
      for (std::uint32_t i = 0; i < spec.rows; ++i) dst[i] = 0.5f + std::fabs(dst[i]);
  };
  std::size_t written = 0;
  const Error e = write_model(ModelKind::kFlowPolicy, small_dims(), 1e-6f, 1e-5f, fill, &rng, g_file, sizeof g_file, &written);
  return e == Error::kOk ? written : 0;
}

float expw(float c) { return c * (std::exp(c) - 1.0f) / (std::exp(1.0f) - 1.0f); }

double norm(const std::vector<double>& v) {
  double s = 0.0;
  for (double x : v) s += x * x;
  return std::sqrt(s);
}

// Relative error ||J^T u - fd|| / ||fd|| of the analytic VJP against central differences
// of the scalar u . v(x), at a few random points and flow times.
double vjp_relative_error(policy::FlowNet& net, std::uint64_t seed, float h) {
  const int ca = net.chunk_values(), obs = net.obs_dim();
  Pcg32 rng(seed);
  double worst = 0.0;
  for (const float tau : {0.0f, 0.4f, 0.8f}) {
    std::vector<float> o(static_cast<std::size_t>(obs)), x(static_cast<std::size_t>(ca)), u(static_cast<std::size_t>(ca)),
        v(static_cast<std::size_t>(ca)), g(static_cast<std::size_t>(ca));
    for (float& e : o) e = standard_normal(rng);
    for (float& e : x) e = standard_normal(rng);
    for (float& e : u) e = standard_normal(rng);
    net.forward(o.data(), x.data(), tau, v.data());
    net.vjp_x(u.data(), g.data());
    std::vector<double> fd(static_cast<std::size_t>(ca)), diff(static_cast<std::size_t>(ca));
    for (int j = 0; j < ca; ++j) {
      const auto k = static_cast<std::size_t>(j);
      const float x0 = x[k];
      double f[2];
      for (int side = 0; side < 2; ++side) {
        x[k] = x0 + (side == 0 ? h : -h);
        net.forward(o.data(), x.data(), tau, v.data());
        double s = 0.0;
        for (int i = 0; i < ca; ++i) s += static_cast<double>(u[static_cast<std::size_t>(i)]) * v[static_cast<std::size_t>(i)];
        f[side] = s;
      }
      x[k] = x0;
      fd[k] = (f[0] - f[1]) / (2.0 * h);
      diff[k] = fd[k] - g[k];
    }
    worst = std::max(worst, norm(diff) / norm(fd));
  }
  return worst;
}

}  // namespace

TEST_CASE("rtc: prefix weights at the boundaries, the end taking precedence over the start") {
  // H = 10, d = 2, s = 4: start 2, end 6, c_i = (6 - i) / 5.
  float w[10];
  policy::rtc_prefix_weights(10, 2, 4, w);
  CHECK(w[0] == 1.0f);
  CHECK(w[1] == 1.0f);
  CHECK(w[2] == doctest::Approx(expw(0.8f)).epsilon(1e-6));
  CHECK(w[3] == doctest::Approx(expw(0.6f)).epsilon(1e-6));
  CHECK(w[5] == doctest::Approx(expw(0.2f)).epsilon(1e-6));
  CHECK(w[5] > 0.0f);
  for (int i = 6; i < 10; ++i) CHECK(w[i] == 0.0f);
  for (int i = 2; i < 6; ++i) CHECK(w[i] < w[i - 1]);
  // s = H: nothing of the previous chunk overlaps the new one, every weight is 0.
  policy::rtc_prefix_weights(10, 1, 10, w);
  for (float x : w) CHECK(x == 0.0f);
  // d > H - s: the start is pushed down to the end (H = 10, d = 5, s = 7: end 3).
  policy::rtc_prefix_weights(10, 5, 7, w);
  CHECK(w[0] == 1.0f);
  CHECK(w[2] == 1.0f);
  CHECK(w[3] == 0.0f);
  // d = 0: no frozen prefix, the decay starts at index 0 (H = 8, s = 3: end 5, c_0 = 5/6).
  policy::rtc_prefix_weights(8, 0, 3, w);
  CHECK(w[0] == doctest::Approx(expw(5.0f / 6.0f)).epsilon(1e-6));
  CHECK(w[4] == doctest::Approx(expw(1.0f / 6.0f)).epsilon(1e-6));
  CHECK(w[5] == 0.0f);
}

TEST_CASE("rtc: guidance weight min(beta, (1 - tau) / tau (tau^2 + (1 - tau)^2) / (1 - tau)^2)") {
  CHECK(policy::rtc_guidance_weight(0.0f, 5.0f) == 5.0f);
  CHECK(policy::rtc_guidance_weight(0.2f, 5.0f) == doctest::Approx(4.25));          // 0.68 / 0.16
  CHECK(policy::rtc_guidance_weight(0.4f, 5.0f) == doctest::Approx(0.52 / 0.24));   // 2.1667
  CHECK(policy::rtc_guidance_weight(0.6f, 5.0f) == doctest::Approx(0.52 / 0.24));
  CHECK(policy::rtc_guidance_weight(0.8f, 5.0f) == doctest::Approx(4.25));
  CHECK(policy::rtc_guidance_weight(0.2f, 2.0f) == 2.0f);  // clipped at beta
  CHECK(policy::rtc_guidance_weight(0.1f, 5.0f) == 5.0f);  // 9.11 clipped
}

TEST_CASE("rtc: Y is the previous chunk shifted by s, its last action repeated") {
  const float prev[5 * 2] = {0, 0, 1, 1, 2, 2, 3, 3, 4, 4};
  float y[5 * 2];
  policy::shift_chunk(prev, 5, 2, 2, y);
  const float want[5 * 2] = {2, 2, 3, 3, 4, 4, 4, 4, 4, 4};
  for (int i = 0; i < 10; ++i) CHECK(y[i] == want[i]);
}

TEST_CASE("flow vjp: the host network is the core's and its VJP matches central differences (seeded policy)") {
  const std::size_t n = make_policy(11);
  REQUIRE(n > 0);
  ModelView view;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &view) == Error::kOk);
  policy::FlowNet net;
  REQUIRE(net.bind(view) == Error::kOk);
  policy::FlowPolicy core;
  REQUIRE(core.bind(view) == Error::kOk);
  // Same velocity as the core's FlowPolicy.
  const float o[5] = {0.3f, -1.0f, 0.2f, 0.5f, 2.0f};
  float x[8], v1[8], v2[8];
  Pcg32 rng(3);
  for (float& e : x) e = standard_normal(rng);
  for (const float tau : {0.0f, 0.6f}) {
    net.forward(o, x, tau, v1);
    core.velocity(o, x, tau, 1, v2);
    for (int i = 0; i < 8; ++i) CHECK(v1[i] == doctest::Approx(v2[i]).epsilon(1e-5));
  }
  const double err = vjp_relative_error(net, 5, 1e-2f);
  MESSAGE("VJP vs central differences, relative error " << err);
  CHECK(err < 1e-3);
}

TEST_CASE("flow vjp: central differences on the shipped so101_pick_insert policy") {
  const std::string path = std::string(DC_SHIPPED_MODELS_DIR) + "/so101_pick_insert/policy.dcm";
  train::LoadedModel m;
  std::string error;
  REQUIRE_MESSAGE(train::load_model_file(path, &m, &error), error);
  policy::FlowNet net;
  REQUIRE(net.bind(m.view) == Error::kOk);
  CHECK(net.chunk_values() == 180);
  const double err = vjp_relative_error(net, 7, 1e-2f);
  MESSAGE("VJP vs central differences, relative error " << err);
  CHECK(err < 1e-2);
}

TEST_CASE("rtc: guided sampling pulls the prefix towards Y; without weights it is the unguided sampler") {
  const std::size_t n = make_policy(11);
  REQUIRE(n > 0);
  ModelView view;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &view) == Error::kOk);
  policy::FlowNet net;
  REQUIRE(net.bind(view) == Error::kOk);
  policy::FlowPolicy core;
  REQUIRE(core.bind(view) == Error::kOk);
  const float o[5] = {0.3f, -1.0f, 0.2f, 0.5f, 2.0f};
  float zero_w[4] = {0, 0, 0, 0}, y[8] = {2, -2, 2, -2, 2, -2, 2, -2}, a[8], b[8];
  Pcg32 r1(21), r2(21);
  policy::rtc_sample(net, o, y, zero_w, policy::kRtcBeta, r1, a);
  core.sample(o, 1, r2, b);
  for (int i = 0; i < 8; ++i) CHECK(a[i] == doctest::Approx(b[i]).epsilon(1e-4));
  // Y in normalised units; the guided chunk's weighted prefix is nearer to it.
  float w[4];
  policy::rtc_prefix_weights(4, 1, 2, w);  // 1, e(1/2), 0, 0
  float yn[8], an[8], un[8];
  for (int i = 0; i < 8; ++i) yn[i] = y[i];
  Pcg32 r3(21), r4(21);
  policy::rtc_sample(net, o, yn, w, policy::kRtcBeta, r3, a);
  core.sample(o, 1, r4, b);
  net.normalise_chunk(a, o, an);
  net.normalise_chunk(b, o, un);
  const float guided = policy::bid_backward_loss(an, yn, w, 4, 2), free = policy::bid_backward_loss(un, yn, w, 4, 2);
  MESSAGE("weighted prefix distance to Y: guided " << guided << ", unguided " << free);
  CHECK(guided < 0.5f * free);
  // The unweighted tail is left to the policy: step 3 moves much less than step 0.
  const float d0 = std::hypot(an[0] - un[0], an[1] - un[1]), d3 = std::hypot(an[6] - un[6], an[7] - un[7]);
  CHECK(d3 < d0);
}

TEST_CASE("bid: backward coherence picks the hand-computed argmin; the forward contrast moves away from the weak policy") {
  // H = 3, A = 2, Y = 0, W = (1, 0.5, 0): L_B = ||a_0|| + 0.5 ||a_1||.
  const float y[6] = {0, 0, 0, 0, 0, 0}, w[3] = {1.0f, 0.5f, 0.0f};
  const float s[3 * 6] = {
      1, 0, 0, 0, 9, 9,      // L_B = 1 (the far last step is weighted 0)
      0, 0, 0, 3, 0, 0,      // 1.5
      0, 0.8f, 0.6f, 0, 0, 0  // 0.8 + 0.3 = 1.1
  };
  float loss[3];
  CHECK(policy::bid_select(s, 3, y, w, 3, 2, nullptr, 0, loss) == 0);
  CHECK(loss[0] == doctest::Approx(1.0));
  CHECK(loss[1] == doctest::Approx(1.5));
  CHECK(loss[2] == doctest::Approx(1.1));
  CHECK(policy::bid_select(s + 6, 2, y, w, 3, 2, nullptr, 0, nullptr) == 1);  // of {1.5, 1.1}
  // Ties go to the first sample (every weight 0: L_B = 0 for all).
  const float w0[3] = {0, 0, 0};
  CHECK(policy::bid_select(s, 3, y, w0, 3, 2, nullptr, 0, nullptr) == 0);

  // Forward contrast, H = 1, A = 1, no backward term: strong {0, 0.1, 1.0}, weak {0.05};
  // k = 3 / 3 = 1: L_F = nearest other strong - nearest weak = 0.05, 0.05, 0.9 - 0.95.
  const float strong[3] = {0.0f, 0.1f, 1.0f}, weak[1] = {0.05f}, y1[1] = {0.0f}, w1[1] = {0.0f};
  CHECK(policy::bid_forward_loss(strong, 3, 0, weak, 1, 1, 1) == doctest::Approx(0.05));
  CHECK(policy::bid_forward_loss(strong, 3, 2, weak, 1, 1, 1) == doctest::Approx(-0.05));
  CHECK(policy::bid_select(strong, 3, y1, w1, 1, 1, weak, 1, nullptr) == 2);
  // With a backward term against Y = 1 weighted 1: L_B / sum W + L_F = 1.05, 0.95, -0.05.
  const float y2[1] = {1.0f}, w2[1] = {1.0f};
  float l2[3];
  CHECK(policy::bid_select(strong, 3, y2, w2, 1, 1, weak, 1, l2) == 2);
  CHECK(l2[0] == doctest::Approx(1.05));
  CHECK(l2[1] == doctest::Approx(0.95));
}

TEST_CASE("adaptive chunking: keep the queue at cos just above 0.97, switch just below") {
  const float q[2] = {1.0f, 0.0f};
  const float above[2] = {0.971f, std::sqrt(1.0f - 0.971f * 0.971f)};
  const float below[2] = {0.969f, std::sqrt(1.0f - 0.969f * 0.969f)};
  CHECK(policy::cosine_similarity(q, above, 2) == doctest::Approx(0.971).epsilon(1e-5));
  CHECK(policy::ac_keep_queue(q, above, 2));
  CHECK_FALSE(policy::ac_keep_queue(q, below, 2));
  // Scale does not matter, direction does.
  const float scaled[2] = {10.0f * above[0], 10.0f * above[1]};
  CHECK(policy::ac_keep_queue(q, scaled, 2));
  const float opposite[2] = {-1.0f, 0.0f};
  CHECK_FALSE(policy::ac_keep_queue(q, opposite, 2));
}

TEST_CASE("rtc: on the shipped so101_pick_insert policy the guided chunk follows the previous one's overlap") {
  const std::string path = std::string(DC_SHIPPED_MODELS_DIR) + "/so101_pick_insert/policy.dcm";
  train::LoadedModel m;
  std::string error;
  REQUIRE_MESSAGE(train::load_model_file(path, &m, &error), error);
  policy::FlowNet net;
  REQUIRE(net.bind(m.view) == Error::kOk);
  policy::FlowPolicy core;
  REQUIRE(core.bind(m.view) == Error::kOk);
  // The observation the policy was normalised around; the previous chunk a sample of its own.
  std::vector<float> obs(13, 0.0f), prev(180), y(180), yn(180), guided(180), free(180), gn(180), fn(180);
  const float* mean = m.view.tensor(TensorId::kPolObsMean);
  for (int i = 0; i < 13; ++i) obs[static_cast<std::size_t>(i)] = mean[i];
  Pcg32 r0(1);
  core.sample(obs.data(), 1, r0, prev.data());
  float w[30];
  policy::rtc_prefix_weights(30, 1, 15, w);  // d = 1, s = 15: W_0 = 1, decaying to index 14
  policy::shift_chunk(prev.data(), 30, 6, 15, y.data());
  net.normalise_chunk(y.data(), obs.data(), yn.data());
  double sum_guided = 0.0, sum_free = 0.0;
  for (std::uint64_t seed = 2; seed < 10; ++seed) {
    Pcg32 r1(seed), r2(seed);
    policy::rtc_sample(net, obs.data(), yn.data(), w, policy::kRtcBeta, r1, guided.data());
    core.sample(obs.data(), 1, r2, free.data());
    net.normalise_chunk(guided.data(), obs.data(), gn.data());
    net.normalise_chunk(free.data(), obs.data(), fn.data());
    sum_guided += policy::bid_backward_loss(gn.data(), yn.data(), w, 30, 6);
    sum_free += policy::bid_backward_loss(fn.data(), yn.data(), w, 30, 6);
  }
  // A larger beta pulls harder: the guidance is there, beta = 5 keeps it soft.
  double sum_strong = 0.0;
  for (std::uint64_t seed = 2; seed < 10; ++seed) {
    Pcg32 r1(seed);
    policy::rtc_sample(net, obs.data(), yn.data(), w, 50.0f, r1, guided.data());
    net.normalise_chunk(guided.data(), obs.data(), gn.data());
    sum_strong += policy::bid_backward_loss(gn.data(), yn.data(), w, 30, 6);
  }
  MESSAGE("trained policy, weighted prefix distance to Y over 8 samples: unguided " << sum_free << ", guided (beta 5) "
          << sum_guided << ", beta 50 " << sum_strong);
  CHECK(sum_guided < 0.9 * sum_free);
  CHECK(sum_strong < sum_guided);
}
