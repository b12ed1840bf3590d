// GPTQ weight rounding (sim_host/quant/gptq.hpp): with uncorrelated inputs it is plain
// rounding to the nearest step; with correlated ones its output error on those inputs is
// below nearest rounding's, every integer stays in range, and the moments it reads are
// the inputs' own.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "dreamchunk/rng.hpp"
#include "quant/gptq.hpp"

using namespace dc::quant::detail;

namespace {

double uniform(dc::Pcg32& r) { return static_cast<double>(r.next()) / 4294967296.0 * 2.0 - 1.0; }

struct Layer {
  int out = 16, in = 24;
  std::vector<double> w, step;
  explicit Layer(dc::Pcg32& r, int qmax) : w(static_cast<std::size_t>(out * in)), step(static_cast<std::size_t>(out)) {
    for (double& x : w) x = uniform(r);
    for (int o = 0; o < out; ++o) {
      double mx = 0;
      for (int i = 0; i < in; ++i) mx = std::max(mx, std::fabs(w[static_cast<std::size_t>(o * in + i)]));
      step[static_cast<std::size_t>(o)] = mx / qmax;
    }
  }
  std::vector<long> nearest(int qmax) const {
    std::vector<long> q(w.size());
    for (std::size_t j = 0; j < w.size(); ++j)
      q[j] = std::clamp<long>(std::lround(w[j] / step[j / static_cast<std::size_t>(in)]), -qmax, qmax);
    return q;
  }
  // Mean squared output error of q on the samples xs.
  double output_error(const std::vector<long>& q, const std::vector<std::vector<double>>& xs) const {
    double e = 0;
    for (const auto& x : xs)
      for (int o = 0; o < out; ++o) {
        double d = 0;
        for (int i = 0; i < in; ++i) {
          const auto j = static_cast<std::size_t>(o * in + i);
          d += (w[j] - static_cast<double>(q[j]) * step[static_cast<std::size_t>(o)]) * x[static_cast<std::size_t>(i)];
        }
        e += d * d;
      }
    return e / static_cast<double>(xs.size());
  }
};

}  // namespace

TEST_CASE("gptq: uncorrelated inputs round every weight to its nearest step") {
  dc::Pcg32 r(3);
  const Layer l(r, 127);
  std::vector<double> cov(static_cast<std::size_t>(l.in * l.in), 0.0);
  for (int i = 0; i < l.in; ++i) cov[static_cast<std::size_t>(i * l.in + i)] = 0.5 + 0.1 * i;
  std::vector<long> q;
  CHECK(gptq_round(l.w, l.out, l.in, l.step, 127, cov, 0.01, &q));
  CHECK(q == l.nearest(127));
  // A covariance no dampening makes positive definite (a negative diagonal; inputs never
  // give one): false, and nearest rounding.
  for (int i = 0; i < l.in; ++i) cov[static_cast<std::size_t>(i * l.in + i)] = -1.0;
  CHECK_FALSE(gptq_round(l.w, l.out, l.in, l.step, 127, cov, 0.01, &q));
  CHECK(q == l.nearest(127));
}

TEST_CASE("gptq: correlated inputs, lower output error than nearest rounding, integers in range") {
  dc::Pcg32 r(11);
  for (int qmax : {7, 127}) {
    const Layer l(r, qmax);
    // Inputs x = A u with u uniform: strongly correlated columns.
    std::vector<double> a(static_cast<std::size_t>(l.in * l.in));
    for (double& v : a) v = uniform(r);
    LayerInputs m;
    std::vector<std::vector<double>> xs;
    for (int s = 0; s < 4000; ++s) {
      std::vector<double> u(static_cast<std::size_t>(l.in)), x(static_cast<std::size_t>(l.in), 0.3);  // mean 0.3
      for (double& v : u) v = uniform(r) * (1.0 + 3.0 * (s % 3 == 0));
      for (int i = 0; i < l.in; ++i)
        for (int k = 0; k < l.in; ++k) x[static_cast<std::size_t>(i)] += a[static_cast<std::size_t>(i * l.in + k)] * u[static_cast<std::size_t>(k)];
      m.see(x);
      xs.push_back(x);
    }
    REQUIRE(m.n == 4000);
    CHECK(m.mean(5) == doctest::Approx(0.3).epsilon(0.2));
    std::vector<double> cov(static_cast<std::size_t>(l.in * l.in));
    for (int i = 0; i < l.in; ++i)
      for (int j = 0; j < l.in; ++j) cov[static_cast<std::size_t>(i * l.in + j)] = m.covariance(i, j);
    CHECK(m.covariance(2, 7) == m.covariance(7, 2));
    std::vector<long> q;
    REQUIRE(gptq_round(l.w, l.out, l.in, l.step, qmax, cov, 0.01, &q));
    for (long v : q) CHECK((v >= -qmax && v <= qmax));
    // Centred samples: the error GPTQ minimises (the mean's part goes into the bias).
    std::vector<std::vector<double>> centred = xs;
    for (auto& x : centred)
      for (int i = 0; i < l.in; ++i) x[static_cast<std::size_t>(i)] -= m.mean(i);
    const double e_gptq = l.output_error(q, centred), e_nearest = l.output_error(l.nearest(qmax), centred);
    INFO("qmax " << qmax << ": output MSE gptq " << e_gptq << ", nearest " << e_nearest);
    CHECK(e_gptq < 0.7 * e_nearest);
  }
}
