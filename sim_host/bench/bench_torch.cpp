// libtorch (CPU) on the same model as scripts/bench_int8.sh: the shipped SO-101 LeWM,
// its file's float weights copied into the trainer's JepaNet (sim_host/train/wm_nets),
// which reproduces the core's float inference. encode (batch 1), predict at N = 1, 5, 10,
// 20, 30 and the L2 match at the same N, no autograd, one intra-op thread (as the core).
#include <cstdio>
#include <ctime>
#include <cstring>
#include <string>

#include "train/export.hpp"
#include "train/wm_nets.hpp"

namespace {

// CPU time per call (process CPU clock: one thread, so comparable with Google
// Benchmark's CPU column on a loaded machine).
double us_per_call(int reps, const std::function<void()>& f) {
  f();  // warm-up
  const std::clock_t t0 = std::clock();
  for (int r = 0; r < reps; ++r) f();
  return 1e6 * static_cast<double>(std::clock() - t0) / CLOCKS_PER_SEC / reps;
}

}  // namespace

int main() {
  torch::set_num_threads(1);
  torch::NoGradGuard no_grad;
  dc::train::LoadedModel m;
  std::string error;
  if (!dc::train::load_model_file(std::string(DC_SHIPPED_MODELS_DIR) + "/so101_pick_insert/lewm.dcm", &m, &error)) {
    std::fprintf(stderr, "bench_torch: %s\n", error.c_str());
    return 1;
  }
  dc::train::JepaNet net(m.view.dims, m.view.rms_eps, m.view.ln_eps);
  for (const auto& p : net.params.list()) {
    const float* src = m.view.tensor(p.first);
    if (src == nullptr) return 1;
    std::memcpy(p.second.data_ptr<float>(), src, sizeof(float) * static_cast<std::size_t>(p.second.numel()));
  }
  const auto obs = static_cast<int>(m.view.dims[dc::kDimObs]), act = static_cast<int>(m.view.dims[dc::kDimAction]);
  std::printf("libtorch %s, 1 thread, shipped LeWM (CPU time per call)\n", TORCH_VERSION);
  const torch::Tensor o = torch::rand({1, obs});
  std::printf("encode: %.1f us\n", us_per_call(2000, [&] { net.encode(o); }));
  for (int n : {1, 5, 10, 20, 30}) {
    const torch::Tensor z = net.encode(torch::rand({n, obs}));
    const torch::Tensor a = torch::rand({n, act});
    const double pred = us_per_call(1000, [&] { net.predict(z, a); });
    const torch::Tensor zq = z.slice(0, 0, 1);
    const double match = us_per_call(5000, [&] { (z - zq).pow(2).sum(1).argmin(); });
    std::printf("N = %2d: predict %.1f us, match %.2f us\n", n, pred, match);
  }
  return 0;
}
