// The model loader (core/src/model_format.cpp, parse_model) and every model's bind and
// first inference on what it accepted: float kinds 1 (JepaModel), 2 (RssmModel),
// 3 (FlowPolicy), integer kinds 4 (JepaInt8Model / JepaInt16LatentModel) and 5
// (RssmInt8Model).
//
// Input: [ctl][pattern] then the model file.
//   ctl bit 0  fix the CRC: recompute it over the header's file_size (when that fits the
//              input) so mutations reach the layer table, the shapes and the int8
//              validation instead of stopping at crc_mismatch
//   ctl bit 1  after a successful bind: encode, two predict steps, or a policy sample
//   ctl bit 2  parse from a misaligned copy (must be refused: misaligned or earlier)
//   pattern    picks the observation / action values (normal, large, NaN, inf, ...)
// Invariants:
//   - a misaligned file is never accepted;
//   - an accepted file: the tensor count is expected_tensors' for its kind and dims;
//     every tensor lies inside [table end, tensors end), 16-byte aligned, in file order,
//     without overlap; the metadata block lies inside the file, right after the last
//     tensor (aligned); model_file_size() of the view is the header's file_size (with
//     metadata) or the packed, aligned end of the tensors + 4 (without: the CRC may come
//     right after the last tensor or after any padding);
//   - round trip: write_model_raw() of the view's kind, dims, eps, flags, tensors and
//     metadata gives a file of model_file_size() bytes that parses to the same view
//     (shapes, dtypes, tensor bytes, metadata);
//   - bind: every model of another kind answers wrong_model_kind; a failed bind leaves
//     bound() false;
//   - inference (UBSan / ASan watch the integer kernels on the validated parameters):
//     the int8 RSSM's latent z part is one-hot in steps of 32767, the float RSSM's 0/1.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>

#include "dreamchunk/capacity.hpp"
#include "dreamchunk/crc32.hpp"
#include "dreamchunk/flow_policy.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/model_format.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"
#include "dreamchunk/quant/rssm_int8_model.hpp"
#include "dreamchunk/rng.hpp"
#include "dreamchunk/rssm_model.hpp"
#include "fuzz_util.hpp"

using namespace dc;

namespace {

//                        N  H  A   O   Z   W
using Caps = Capacity<2, 8, 4, 16, 32, 96>;

constexpr std::size_t kMaxFile = 1u << 16;  // the seeds are below 10 KB
alignas(16) std::uint8_t g_file[kMaxFile + 16];
alignas(16) std::uint8_t g_copy[kMaxFile + 16];

JepaModel<Caps> g_jepa;
RssmModel<Caps> g_rssm;
FlowPolicy<Caps> g_flow;
JepaInt8Model<Caps> g_jepa8;
JepaInt16LatentModel<Caps> g_jepa16;
RssmInt8Model<Caps> g_rssm8;

std::uint32_t get_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
void put_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}

std::size_t tensor_bytes(const TensorSpec& s) {
  return static_cast<std::size_t>(s.rows) * s.cols * dtype_size(s.dtype);
}

// write_model_raw's fill: the parsed tensor of the same index.
struct CopyFill {
  const ModelView* v;
  int next = 0;
};
void copy_fill(void* ctx, const TensorSpec& spec, void* dst) {
  auto* c = static_cast<CopyFill*>(ctx);
  const int i = c->next++;
  FUZZ_CHECK(i < c->v->tensor_count);
  FUZZ_CHECK(spec.id == c->v->specs[i].id && spec.rows == c->v->specs[i].rows && spec.cols == c->v->specs[i].cols &&
             spec.dtype == c->v->specs[i].dtype);
  std::memcpy(dst, c->v->bytes[i], tensor_bytes(spec));
}

void check_view(const ModelView& v, const std::uint8_t* file, std::uint32_t file_size) {
  TensorSpec specs[kMaxTensors];
  Error err = Error::kOk;
  const int n = expected_tensors(v.kind, v.dims, specs, &err, v.flags & kInt8LayoutFlags);
  FUZZ_CHECK(n == v.tensor_count && n >= 1 && n <= kMaxTensors);
  const std::size_t table_end = kModelHeaderSize + kTensorEntrySize * static_cast<std::size_t>(n);
  std::size_t tensors_end = file_size - 4;
  if (v.metadata != nullptr) {
    FUZZ_CHECK(v.metadata_size > 0);
    const auto* m = reinterpret_cast<const std::uint8_t*>(v.metadata);
    FUZZ_CHECK(m >= file + table_end && m + v.metadata_size + 8 == file + file_size);
    tensors_end = static_cast<std::size_t>(m - file);
  } else {
    FUZZ_CHECK(v.metadata_size == 0);
  }
  std::size_t prev_end = table_end;
  for (int i = 0; i < n; ++i) {
    FUZZ_CHECK(specs[i].id == v.specs[i].id && specs[i].rows == v.specs[i].rows && specs[i].cols == v.specs[i].cols &&
               specs[i].dtype == v.specs[i].dtype);
    const std::size_t off = static_cast<std::size_t>(v.bytes[i] - file);
    FUZZ_CHECK(v.bytes[i] >= file && off % kTensorAlign == 0 && off >= prev_end);
    FUZZ_CHECK(off + tensor_bytes(v.specs[i]) <= tensors_end);
    FUZZ_CHECK((v.data[i] != nullptr) == (v.specs[i].dtype == DType::kF32));
    if (v.data[i] != nullptr) FUZZ_CHECK(reinterpret_cast<const std::uint8_t*>(v.data[i]) == v.bytes[i]);
    prev_end = off + tensor_bytes(v.specs[i]);
  }
  const std::size_t expected_size = model_file_size(v.kind, v.dims, v.metadata_size, v.flags & kInt8LayoutFlags);
  FUZZ_CHECK(expected_size != 0);
  const std::size_t packed_end = (prev_end + kTensorAlign - 1) / kTensorAlign * kTensorAlign;
  if (v.metadata != nullptr) {
    FUZZ_CHECK(expected_size == file_size);
    FUZZ_CHECK(packed_end == tensors_end);
  } else {
    // The CRC may follow the last tensor directly or after padding (any amount).
    FUZZ_CHECK(expected_size == packed_end + 4);
  }

  // Round trip through the writer.
  CopyFill fill{&v};
  std::size_t written = 0;
  const Error we = write_model_raw(v.kind, v.dims, v.rms_eps, v.ln_eps, copy_fill, &fill, g_copy, kMaxFile, &written,
                                   v.metadata, v.metadata_size, v.flags & kInt8LayoutFlags);
  FUZZ_CHECK(we == Error::kOk);
  FUZZ_CHECK(written == expected_size && fill.next == n);
  ModelView r;
  FUZZ_CHECK(parse_model(ByteSpan{g_copy, written}, &r) == Error::kOk);
  FUZZ_CHECK(r.kind == v.kind && r.tensor_count == n && r.flags == v.flags && r.metadata_size == v.metadata_size);
  FUZZ_CHECK(fuzz::same_bits(r.rms_eps, v.rms_eps) && fuzz::same_bits(r.ln_eps, v.ln_eps));
  for (int d = 0; d < kDimCount; ++d) FUZZ_CHECK(r.dims[d] == v.dims[d]);
  for (int i = 0; i < n; ++i) {
    FUZZ_CHECK(r.specs[i].id == v.specs[i].id && r.specs[i].rows == v.specs[i].rows &&
               r.specs[i].cols == v.specs[i].cols && r.specs[i].dtype == v.specs[i].dtype);
    FUZZ_CHECK(std::memcmp(r.bytes[i], v.bytes[i], tensor_bytes(v.specs[i])) == 0);
  }
  if (v.metadata_size > 0) FUZZ_CHECK(std::memcmp(r.metadata, v.metadata, v.metadata_size) == 0);
}

// Observation / action values: ordinary, large, tiny, NaN, infinities.
float pattern_value(std::uint8_t pattern, int i) {
  static const float kValues[] = {0.0f, 0.5f, -1.25f, 3.0f, 1e6f, -1e30f, 1e-30f, 127.9f,
                                  std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                                  -std::numeric_limits<float>::infinity(), -0.75f, 65536.0f, -32768.5f, 2.0f, -3.5f};
  if (pattern < 128) return kValues[(pattern + 5 * i) % 4];  // ordinary values only
  return kValues[(pattern + 7 * i) % 16];
}

template <class Model>
Error bind_checked(Model& m, const ModelView& v, ModelKind kind) {
  const Error e = m.bind(v);
  if (v.kind != kind) FUZZ_CHECK(e == Error::kWrongModelKind);
  if (e != Error::kOk) FUZZ_CHECK(!m.bound());
  return e;
}

template <class Model, class Latent>
void run_world_model(Model& m, std::uint8_t pattern, bool one_hot_tail, bool bounded_h, int deter, int cats,
                     int classes, Latent one) {
  float obs[Caps::kMaxObs], act[Caps::kMaxCandidates * Caps::kMaxAction];
  for (int i = 0; i < Caps::kMaxObs; ++i) obs[i] = pattern_value(pattern, i);
  for (int i = 0; i < Caps::kMaxCandidates * Caps::kMaxAction; ++i) act[i] = pattern_value(pattern, 3 + i);
  static Latent z[Caps::kMaxCandidates * Caps::kMaxLatent], next[Caps::kMaxCandidates * Caps::kMaxLatent];
  const int ld = Caps::kMaxLatent;
  FUZZ_CHECK(m.latent_dim() <= ld);
  m.encode(obs, z);
  for (int i = 0; i < m.latent_dim(); ++i) z[ld + i] = z[i];  // both candidates start at the observation
  auto check_one_hot = [&](const Latent* s) {
    if (!one_hot_tail) return;
    if (bounded_h)
      for (int i = 0; i < deter; ++i) FUZZ_CHECK(s[i] >= -one && s[i] <= one);
    for (int c = 0; c < cats; ++c) {
      int ones = 0;
      for (int k = 0; k < classes; ++k) {
        const Latent x = s[deter + c * classes + k];
        FUZZ_CHECK(x == Latent{0} || x == one);
        ones += x == one ? 1 : 0;
      }
      FUZZ_CHECK(ones == 1);
    }
  };
  check_one_hot(z);
  m.predict(Caps::kMaxCandidates, z, ld, act, Caps::kMaxAction, next, ld);
  check_one_hot(next);
  check_one_hot(next + ld);
  m.predict(Caps::kMaxCandidates, next, ld, act, Caps::kMaxAction, z, ld);
  check_one_hot(z);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2 || size - 2 > kMaxFile) return 0;
  const std::uint8_t ctl = data[0];
  const std::uint8_t pattern = data[1];
  const std::size_t n = size - 2;
  const std::size_t shift = (ctl & 4u) != 0 ? 1 + (pattern & 3u) % 3 : 0;
  std::uint8_t* file = g_file + shift;
  std::memcpy(file, data + 2, n);
  if ((ctl & 1u) != 0 && n >= kModelHeaderSize) {
    const std::uint32_t file_size = get_u32(file + 8);
    if (file_size >= kModelHeaderSize + 4 && file_size <= n) put_u32(file + file_size - 4, crc32(file, file_size - 4));
  }
  ModelView v;
  const Error e = parse_model(ByteSpan{file, n}, &v);
  if (shift != 0) {
    FUZZ_CHECK(e != Error::kOk);
    return 0;
  }
  if (e != Error::kOk) return 0;
  const std::uint32_t file_size = get_u32(file + 8);
  FUZZ_CHECK(file_size <= n);
  check_view(v, file, file_size);

  const bool run = (ctl & 2u) != 0;
  const Error ej = bind_checked(g_jepa, v, ModelKind::kJepa);
  const Error er = bind_checked(g_rssm, v, ModelKind::kRssm);
  const Error ef = bind_checked(g_flow, v, ModelKind::kFlowPolicy);
  const Error e8 = bind_checked(g_jepa8, v, ModelKind::kJepaInt8);
  const Error e16 = bind_checked(g_jepa16, v, ModelKind::kJepaInt8);
  const Error er8 = bind_checked(g_rssm8, v, ModelKind::kRssmInt8);
  if (v.kind == ModelKind::kJepaInt8) FUZZ_CHECK(e8 == Error::kWrongModelKind || e16 == Error::kWrongModelKind);
  if (!run) return 0;
  const int deter = static_cast<int>(v.dims[kDimDeter]);
  if (ej == Error::kOk) run_world_model(g_jepa, pattern, false, false, 0, 0, 0, 1.0f);
  if (er == Error::kOk)
    run_world_model(g_rssm, pattern, true, false, deter, static_cast<int>(v.dims[kDimStochCats]),
                    static_cast<int>(v.dims[kDimStochClasses]), 1.0f);
  if (e8 == Error::kOk) run_world_model(g_jepa8, pattern, false, false, 0, 0, 0, std::int8_t{1});
  if (e16 == Error::kOk) run_world_model(g_jepa16, pattern, false, false, 0, 0, 0, std::int16_t{1});
  if (er8 == Error::kOk)
    run_world_model(g_rssm8, pattern, true, true, deter,
                    static_cast<int>(v.dims[kDimStochCats]), static_cast<int>(v.dims[kDimStochClasses]),
                    std::int16_t{32767});
  if (ef == Error::kOk) {
    float obs[Caps::kMaxObs];
    for (int i = 0; i < Caps::kMaxObs; ++i) obs[i] = pattern_value(pattern, i);
    static float out[Caps::kMaxCandidates * Caps::kMaxChunk * Caps::kMaxAction];
    Pcg32 rng(pattern);
    FUZZ_CHECK(g_flow.sample(obs, Caps::kMaxCandidates, rng, out) == Error::kOk);
  }
  return 0;
}
