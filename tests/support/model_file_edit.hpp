// Helpers of the integer model files' tests (test_quant.cpp, test_quant_rssm.cpp): seeded
// integers, editing a file in place and resealing its CRC, finding a tensor's bytes, and
// the refusals every integer model type shares.
#pragma once

#include <doctest/doctest.h>

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "dreamchunk/crc32.hpp"
#include "dreamchunk/model_format.hpp"
#include "dreamchunk/rng.hpp"
#include "test_models.hpp"

namespace dc {
namespace test {

inline std::int32_t random_i32(Pcg32& rng, std::int32_t lo, std::int32_t hi) {
  return lo + static_cast<std::int32_t>(rng.bounded(static_cast<std::uint32_t>(hi - lo + 1)));
}

// A requantization multiplier in [2^30, 2^31): either end an eighth of the time each (2^30
// makes exact rounding ties), else uniform.
inline std::int32_t random_multiplier(Pcg32& rng) {
  const std::uint32_t k = rng.bounded(8);
  if (k == 0) return std::int32_t{1} << 30;
  if (k == 1) return INT32_MAX;
  return (std::int32_t{1} << 30) + static_cast<std::int32_t>(rng.next() >> 2);
}

inline void put_i32(std::uint8_t* p, std::int32_t v) { std::memcpy(p, &v, 4); }

// A new CRC after an edit, so that the loader reaches the check under test.
inline void reseal(std::uint8_t* p, std::size_t size) {
  const std::uint32_t c = crc32(p, size - 4);
  std::memcpy(p + size - 4, &c, 4);
}

// Byte offset of a tensor in a valid file (its table entry's offset field).
inline std::size_t tensor_offset(const std::uint8_t* file, std::size_t n, TensorId id) {
  ModelView v;
  REQUIRE(parse_model(ByteSpan{file, n}, &v) == Error::kOk);
  for (int i = 0; i < v.tensor_count; ++i)
    if (v.specs[i].id == id) return static_cast<std::size_t>(v.bytes[i] - file);
  return 0;
}

// An integer model refuses a float file of its family, and write_model (the float fill)
// refuses the integer kind.
template <class IntModel>
void check_refuses_float_file(IntModel& model, ModelKind float_kind, ModelKind int_kind, const ModelDims& dims) {
  static std::uint8_t fbuf[64 * 1024];
  const std::size_t fn = make_seeded_model(float_kind, dims, 1, fbuf, sizeof fbuf);
  ModelView fv;
  REQUIRE(parse_model(ByteSpan{fbuf, fn}, &fv) == Error::kOk);
  CHECK(model.bind(fv) == Error::kWrongModelKind);
  CHECK(write_model(int_kind, dims, 1e-6f, 1e-5f, fill_seeded, nullptr, fbuf, sizeof fbuf, nullptr) ==
        Error::kWrongModelKind);
}

}  // namespace test
}  // namespace dc
