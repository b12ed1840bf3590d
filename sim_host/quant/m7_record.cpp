#include "quant/m7_record.hpp"

#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

#include "dreamchunk/capacity.hpp"
#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/firmware/tick_recording.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"
#include "policy/flow_policy.hpp"

namespace dc {
namespace quant {

namespace {

template <class Model>
bool record(const ModelView& int8_model, const ModelView& policy_view, const sim::DemoSet& demos,
            const RecordOptions& opt, const std::string& path, std::uint32_t* hash, std::string* error) {
  using Caps = Capacity<32, 64, 16, 128, 512, 1024>;
  auto model = std::make_unique<Model>();
  auto cycle = std::make_unique<ExecutionCycle<Caps, Model>>();
  policy::FlowPolicy pol;
  Error e = model->bind(int8_model);
  if (e == Error::kOk) e = pol.bind(policy_view);
  if (e != Error::kOk) {
    *error = error_name(e);
    return false;
  }
  const int o = model->obs_dim(), a = model->action_dim(), h = pol.chunk_length(), n = opt.candidates;
  const auto steps = demos.observations.size() / static_cast<std::size_t>(o);
  if (demos.obs_dim != o || steps < static_cast<std::size_t>(opt.ticks) || n > Caps::kMaxCandidates) {
    *error = "the demonstrations are shorter than the recording or do not match the model";
    return false;
  }
  const int cycles = (opt.ticks + h - 1) / h;
  std::vector<float> chunks(static_cast<std::size_t>(cycles) * n * h * a);
  Pcg32 rng(opt.seed);
  for (int c = 0; c < cycles; ++c)
    pol.sample(demos.observations.data() + static_cast<std::size_t>(c) * h * o, n, rng,
               chunks.data() + static_cast<std::size_t>(c) * n * h * a);
  std::vector<std::uint8_t> bytes(firmware::TickRecording::kHeaderSize);
  std::memcpy(bytes.data(), "DCM7REC1", 8);
  std::uint32_t head[8] = {static_cast<std::uint32_t>(opt.ticks), static_cast<std::uint32_t>(o),
                           static_cast<std::uint32_t>(a), static_cast<std::uint32_t>(n),
                           static_cast<std::uint32_t>(h), static_cast<std::uint32_t>(cycles), 0, 0};
  auto append = [&](const float* f, std::size_t count) {
    const std::size_t at = bytes.size();
    bytes.resize(at + 4 * count);
    std::memcpy(bytes.data() + at, f, 4 * count);
  };
  append(demos.observations.data(), static_cast<std::size_t>(opt.ticks) * o);
  append(chunks.data(), chunks.size());
  std::memcpy(bytes.data() + 8, head, sizeof head);
  firmware::TickRecording rec;
  if (!rec.parse(bytes.data(), bytes.size())) {
    *error = "internal: the recording does not parse back";
    return false;
  }
  CycleConfig cc;
  cc.candidates = n;
  cc.chunk_length = h;
  cc.execution_horizon = h;
  cc.inference_delay = opt.inference_delay;
  e = cycle->configure(cc, model.get());
  if (e != Error::kOk) {
    *error = error_name(e);
    return false;
  }
  std::uint32_t fh = kFnvBasis;
  for (int t = 0; t < opt.ticks; ++t) firmware::replay_tick(*cycle, rec, static_cast<std::uint32_t>(t), model->latent_dim(), &fh);
  head[6] = fh;
  std::memcpy(bytes.data() + 8, head, sizeof head);
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr || std::fwrite(bytes.data(), 1, bytes.size(), f) != bytes.size() || std::fclose(f) != 0) {
    *error = "cannot write " + path;
    return false;
  }
  *hash = fh;
  return true;
}

}  // namespace

bool write_tick_recording(const ModelView& int8_model, const ModelView& policy_view, const sim::DemoSet& demos,
                          const RecordOptions& opt, const std::string& path, std::uint32_t* hash, std::string* error) {
  using Caps = Capacity<32, 64, 16, 128, 512, 1024>;
  const std::int32_t* qp = int8_model.tensor_i32(TensorId::kQParams);
  if (qp != nullptr && qp[kQpLatentBits] == 16)
    return record<JepaInt16LatentModel<Caps>>(int8_model, policy_view, demos, opt, path, hash, error);
  return record<JepaInt8Model<Caps>>(int8_model, policy_view, demos, opt, path, hash, error);
}

}  // namespace quant
}  // namespace dc
