// The model file: round trip, in-place views, and one named error per kind of bad input.
#include <doctest/doctest.h>

#include <cstring>
#include <initializer_list>

#include "dreamchunk/crc32.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/model_format.hpp"
#include "dreamchunk/model_macs.hpp"
#include "dreamchunk/rssm_model.hpp"
#include "test_caps.hpp"
#include "test_models.hpp"

using namespace dc;
using test::TestCaps;

namespace {

constexpr std::size_t kBufSize = 160 * 1024;
alignas(16) std::uint8_t g_file[kBufSize];
alignas(16) std::uint8_t g_copy[kBufSize + 16];

std::size_t make_jepa() {
  return test::make_seeded_model(ModelKind::kJepa, test::small_jepa_dims(), 11, g_file, kBufSize);
}

void put_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}

// Re-seals a deliberately edited file so that only the edit, not the CRC, is wrong.
void reseal(std::uint8_t* p, std::size_t size) { put_u32(p + size - 4, crc32(p, size - 4)); }

Error parse(const std::uint8_t* p, std::size_t n) {
  ModelView v;
  return parse_model(ByteSpan{p, n}, &v);
}

JepaModel<TestCaps> g_jepa;
RssmModel<TestCaps> g_rssm;

}  // namespace

TEST_CASE("crc32 matches the IEEE check value") {
  const char* s = "123456789";
  CHECK(crc32(reinterpret_cast<const std::uint8_t*>(s), 9) == 0xCBF43926u);
  CHECK(crc32_update(crc32(reinterpret_cast<const std::uint8_t*>(s), 4),
                     reinterpret_cast<const std::uint8_t*>(s) + 4, 5) == 0xCBF43926u);
}

TEST_CASE("a written model parses and views its tensors in place") {
  const std::size_t n = make_jepa();
  REQUIRE(n > 0);
  CHECK(n == model_file_size(ModelKind::kJepa, test::small_jepa_dims()));
  CHECK(n % 4 == 0);
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  CHECK(v.kind == ModelKind::kJepa);
  CHECK(v.dims[kDimObs] == 12);
  CHECK(v.rms_eps == doctest::Approx(1e-6f));
  CHECK(v.tensor_count == 27);
  for (int i = 0; i < v.tensor_count; ++i) {
    const auto* p = reinterpret_cast<const std::uint8_t*>(v.data[i]);
    CHECK(p >= g_file + kModelHeaderSize);  // a pointer into the span, no copy
    CHECK(p + v.specs[i].rows * v.specs[i].cols * 4 <= g_file + n - 4);
    CHECK(reinterpret_cast<std::uintptr_t>(p) % kTensorAlign == 0);
  }
  CHECK(v.tensor(TensorId::kEncW0) == v.data[0]);
  CHECK(v.tensor(TensorId::kInHW) == nullptr);  // an RSSM tensor is not in a JEPA file
  CHECK(g_jepa.bind(v) == Error::kOk);
  CHECK(g_jepa.latent_dim() == 16);
  CHECK(std::strcmp(tensor_name(TensorId::kPredLnBias), "pred_ln.bias") == 0);
}

TEST_CASE("jepa_macs counts the encoder's and the predictor's Linear MACs from the layer table") {
  const std::size_t n = make_jepa();
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  // small_jepa_dims(): obs 12, action 3, hidden 32, embed 16, latent 16, action hidden 16,
  // action embed 16, predictor hidden 32 (SPEC section 2's layer shapes).
  const JepaMacs m = jepa_macs(v);
  CHECK(m.encode == 12u * 32 + 32u * 16 + 16u * 32 + 32u * 16);
  CHECK(m.predict == 3u * 16 + 16u * 16 + (16u + 16) * 32 + 32u * 32 + 32u * 16);
  ModelView empty;
  CHECK(jepa_macs(empty).encode == 0);
}

TEST_CASE("an RSSM file parses and binds; kinds cannot be swapped") {
  const std::size_t n = test::make_seeded_model(ModelKind::kRssm, test::small_rssm_dims(), 3, g_file, kBufSize);
  REQUIRE(n > 0);
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  CHECK(g_rssm.bind(v) == Error::kOk);
  CHECK(g_rssm.latent_dim() == 16 + 16);
  CHECK(g_jepa.bind(v) == Error::kWrongModelKind);
}

TEST_CASE("bad magic") {
  const std::size_t n = make_jepa();
  g_file[0] ^= 0xFF;
  CHECK(parse(g_file, n) == Error::kBadMagic);
}

TEST_CASE("unsupported version") {
  const std::size_t n = make_jepa();
  g_file[4] = 2;
  reseal(g_file, n);
  CHECK(parse(g_file, n) == Error::kUnsupportedVersion);
}

TEST_CASE("unknown model kind") {
  const std::size_t n = make_jepa();
  g_file[6] = 9;
  reseal(g_file, n);
  CHECK(parse(g_file, n) == Error::kUnknownModelKind);
}

TEST_CASE("truncation at every length is an error, never a crash") {
  const std::size_t n = make_jepa();
  CHECK(parse(g_file, 0) == Error::kTruncated);
  CHECK(parse(nullptr, n) == Error::kTruncated);
  int truncated = 0;
  for (std::size_t len = 1; len < n; ++len) {
    const Error e = parse(g_file, len);
    CHECK(e != Error::kOk);
    truncated += e == Error::kTruncated;
  }
  // Every cut is reported as truncation: the header states the size.
  CHECK(truncated == static_cast<int>(n - 1));
}

TEST_CASE("CRC mismatch on any flipped payload bit") {
  const std::size_t n = make_jepa();
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  for (std::size_t at : {std::size_t{40}, n / 2, n - 5}) {
    g_file[at] ^= 0x10;
    CHECK(parse(g_file, n) == Error::kCrcMismatch);
    g_file[at] ^= 0x10;
  }
  g_file[n - 1] ^= 0x01;  // the stored CRC itself
  CHECK(parse(g_file, n) == Error::kCrcMismatch);
}

TEST_CASE("sizes over capacity are refused at bind") {
  ModelDims d = test::small_jepa_dims();
  d[kDimObs] = TestCaps::kMaxObs + 1;
  std::size_t n = test::make_seeded_model(ModelKind::kJepa, d, 5, g_file, kBufSize);
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  CHECK(g_jepa.bind(v) == Error::kOverCapacity);

  d = test::small_jepa_dims();
  d[kDimPredHidden] = TestCaps::kMaxWidth + 4;  // a hidden layer wider than the scratch rows
  n = test::make_seeded_model(ModelKind::kJepa, d, 5, g_file, kBufSize);
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  CHECK(g_jepa.bind(v) == Error::kOverCapacity);

  ModelDims r = test::small_rssm_dims();
  r[kDimStochCats] = 8;  // [h; z] = 16 + 32 > kMaxLatent
  n = test::make_seeded_model(ModelKind::kRssm, r, 5, g_file, kBufSize);
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  CHECK(g_rssm.bind(v) == Error::kOverCapacity);
}

// Found by fuzzing (fuzz/fuzz_model_loader.cpp): a bound JEPA / RSSM model stayed bound()
// after a failed re-bind, half re-bound (the refused file's sizes, the old file's weights),
// and ExecutionCycle::configure() took it. Now a failed bind unbinds, as the int8 models
// and the flow policy always did.
TEST_CASE("a failed re-bind leaves the float world models unbound") {
  std::size_t n = make_jepa();
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  REQUIRE(g_jepa.bind(v) == Error::kOk);
  CHECK(g_jepa.bound());
  ModelDims d = test::small_jepa_dims();
  d[kDimObs] = TestCaps::kMaxObs + 1;
  n = test::make_seeded_model(ModelKind::kJepa, d, 5, g_copy, kBufSize);
  ModelView big;
  REQUIRE(parse_model(ByteSpan{g_copy, n}, &big) == Error::kOk);
  CHECK(g_jepa.bind(big) == Error::kOverCapacity);
  CHECK_FALSE(g_jepa.bound());

  REQUIRE(g_jepa.bind(v) == Error::kOk);
  n = test::make_seeded_model(ModelKind::kRssm, test::small_rssm_dims(), 3, g_copy, kBufSize);
  ModelView rssm;
  REQUIRE(parse_model(ByteSpan{g_copy, n}, &rssm) == Error::kOk);
  CHECK(g_jepa.bind(rssm) == Error::kWrongModelKind);
  CHECK_FALSE(g_jepa.bound());
  REQUIRE(g_rssm.bind(rssm) == Error::kOk);
  CHECK(g_rssm.bind(v) == Error::kWrongModelKind);
  CHECK_FALSE(g_rssm.bound());
}

TEST_CASE("layer shape mismatch") {
  const std::size_t n = make_jepa();
  // Entry 0 is enc.w0 (hidden x obs); claim one more row than the header implies.
  std::uint8_t* rows = g_file + kModelHeaderSize + 4;
  put_u32(rows, 33);
  reseal(g_file, n);
  CHECK(parse(g_file, n) == Error::kLayerShapeMismatch);
}

TEST_CASE("bad layer table: wrong tensor order, wrong dtype, overlapping offset, wrong count") {
  std::size_t n = make_jepa();
  std::uint8_t* entry1 = g_file + kModelHeaderSize + kTensorEntrySize;
  entry1[0] = static_cast<std::uint8_t>(TensorId::kEncW1);  // b0 replaced by w1
  reseal(g_file, n);
  CHECK(parse(g_file, n) == Error::kBadLayerTable);

  n = make_jepa();
  entry1[2] = 7;  // dtype
  reseal(g_file, n);
  CHECK(parse(g_file, n) == Error::kBadLayerTable);

  n = make_jepa();
  put_u32(entry1 + 12, static_cast<std::uint32_t>(kModelHeaderSize));  // points into the header
  reseal(g_file, n);
  CHECK(parse(g_file, n) == Error::kBadLayerTable);

  n = make_jepa();
  put_u32(g_file + 12, 26);  // tensor count
  reseal(g_file, n);
  CHECK(parse(g_file, n) == Error::kBadLayerTable);
}

TEST_CASE("bad dimensions: unused slot set, zero size, blocks not dividing the state") {
  std::size_t n = make_jepa();
  put_u32(g_file + 32 + 4 * kDimDeter, 8);  // an RSSM slot in a JEPA file
  reseal(g_file, n);
  CHECK(parse(g_file, n) == Error::kBadDimensions);

  n = make_jepa();
  put_u32(g_file + 32 + 4 * kDimLatent, 0);
  reseal(g_file, n);
  CHECK(parse(g_file, n) == Error::kBadDimensions);

  ModelDims r = test::small_rssm_dims();
  r[kDimBlocks] = 3;  // 16 % 3 != 0
  CHECK(test::make_seeded_model(ModelKind::kRssm, r, 1, g_file, kBufSize) == 0);
}

TEST_CASE("misaligned span is refused, the same bytes aligned are fine") {
  const std::size_t n = make_jepa();
  std::memcpy(g_copy + 1, g_file, n);
  CHECK(parse(g_copy + 1, n) == Error::kMisaligned);
  std::memcpy(g_copy, g_file, n);
  CHECK(parse(g_copy, n) == Error::kOk);
}

TEST_CASE("the writer refuses a buffer that is too small") {
  std::size_t written = 0;
  Pcg32 rng(1);
  CHECK(write_model(ModelKind::kJepa, test::small_jepa_dims(), 1e-6f, 1e-5f, test::fill_seeded, &rng,
                    g_file, 100, &written) == Error::kBufferTooSmall);
}

TEST_CASE("random corruption never parses as a different valid model") {
  const std::size_t n = make_jepa();
  Pcg32 rng(99);
  int errors = 0;
  for (int trial = 0; trial < 300; ++trial) {
    std::memcpy(g_copy, g_file, n);
    const int flips = 1 + static_cast<int>(rng.bounded(4));
    for (int f = 0; f < flips; ++f) g_copy[rng.bounded(static_cast<std::uint32_t>(n))] ^= static_cast<std::uint8_t>(1u + rng.bounded(255));
    errors += parse(g_copy, n) != Error::kOk;
  }
  CHECK(errors == 300);
}

TEST_CASE("a metadata block round-trips and a bad metadata length is refused") {
  const char meta[] = "{\"kind\":\"lewm\",\"steps\":300,\"seed\":1}";
  const std::size_t meta_size = sizeof meta - 1;
  Pcg32 rng(3);
  std::size_t n = 0;
  REQUIRE(write_model(ModelKind::kJepa, test::small_jepa_dims(), 1e-6f, 1e-5f, test::fill_seeded, &rng, g_file,
                      kBufSize, &n, meta, meta_size) == Error::kOk);
  CHECK(n == model_file_size(ModelKind::kJepa, test::small_jepa_dims(), meta_size));
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  REQUIRE(v.metadata != nullptr);
  CHECK(v.metadata_size == meta_size);
  CHECK(std::memcmp(v.metadata, meta, meta_size) == 0);
  // The same tensors as the file without metadata: the block only follows them.
  CHECK(g_jepa.bind(v) == Error::kOk);
  // A length that reaches into the tensors, or zero, is a bad layer table.
  std::memcpy(g_copy, g_file, n);
  put_u32(g_copy + n - 8, static_cast<std::uint32_t>(meta_size + 16));
  reseal(g_copy, n);
  CHECK(parse(g_copy, n) == Error::kBadLayerTable);
  put_u32(g_copy + n - 8, 0);
  reseal(g_copy, n);
  CHECK(parse(g_copy, n) == Error::kBadLayerTable);
  // An unknown flag bit is refused.
  std::memcpy(g_copy, g_file, n);
  put_u32(g_copy + 20, 3u);
  reseal(g_copy, n);
  CHECK(parse(g_copy, n) == Error::kUnsupportedVersion);
  // A file without metadata has none.
  const std::size_t plain = make_jepa();
  REQUIRE(parse_model(ByteSpan{g_file, plain}, &v) == Error::kOk);
  CHECK(v.metadata == nullptr);
  CHECK(v.metadata_size == 0);
}

TEST_CASE("a flow policy file parses with its layer table; the world models refuse it") {
  ModelDims d;
  d[kDimObs] = 5;
  d[kDimAction] = 2;
  d[kDimHidden] = 16;
  d[kDimChunk] = 4;
  d[kDimTimeFeatures] = 6;
  const std::size_t n = test::make_seeded_model(ModelKind::kFlowPolicy, d, 5, g_file, kBufSize);
  REQUIRE(n > 0);
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  CHECK(v.kind == ModelKind::kFlowPolicy);
  CHECK(v.tensor_count == 15);
  CHECK(v.tensor(TensorId::kPolW0) != nullptr);
  bool found = false;
  for (int i = 0; i < v.tensor_count; ++i) {
    if (v.specs[i].id == TensorId::kPolW0) {
      found = true;
      CHECK(v.specs[i].rows == 16);
      CHECK(v.specs[i].cols == 5 + 4 * 2 + 6);
    }
  }
  CHECK(found);
  CHECK(g_jepa.bind(v) == Error::kWrongModelKind);
  CHECK(g_rssm.bind(v) == Error::kWrongModelKind);
  // Odd time features, or a world-model slot set, are bad dimensions.
  d[kDimTimeFeatures] = 5;
  CHECK(model_file_size(ModelKind::kFlowPolicy, d) == 0);
  d[kDimTimeFeatures] = 6;
  // The optional relative slot: up to min(obs, action) actions, the same tensors.
  const std::size_t absolute_size = model_file_size(ModelKind::kFlowPolicy, d);
  d[kDimRelative] = d[kDimAction];
  CHECK(model_file_size(ModelKind::kFlowPolicy, d) == absolute_size);
  d[kDimRelative] = d[kDimAction] + 1;
  CHECK(model_file_size(ModelKind::kFlowPolicy, d) == 0);
  d[kDimRelative] = 0;
  d[kDimLatent] = 8;
  CHECK(model_file_size(ModelKind::kFlowPolicy, d) == 0);
}
