// openpi message codec on msgpack-cxx. Every entry point catches what msgpack (or an
// allocation) throws and turns it into a PolicyStatus.
#include "dreamchunk/hal/openpi/openpi_codec.hpp"

#include <cmath>
#include <cstring>
#include <limits>

#include <msgpack.hpp>

namespace dc {
namespace hal {
namespace openpi {
namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "the ndarray data is copied as is: `<f4` needs a little-endian host");

// msgpack::packer's stream: appends to a byte vector.
struct ByteSink {
  std::vector<std::uint8_t>* v;
  void write(const char* p, std::size_t n) {
    const auto* b = reinterpret_cast<const std::uint8_t*>(p);
    v->insert(v->end(), b, b + n);
  }
};
using Packer = msgpack::packer<ByteSink>;

void pack_str(Packer& pk, const char* s) {
  const std::size_t n = std::strlen(s);
  pk.pack_str(static_cast<std::uint32_t>(n));
  pk.pack_str_body(s, static_cast<std::uint32_t>(n));
}

void pack_bin_key(Packer& pk, const char* s) {
  const std::size_t n = std::strlen(s);
  pk.pack_bin(static_cast<std::uint32_t>(n));
  pk.pack_bin_body(s, static_cast<std::uint32_t>(n));
}

// {b"__ndarray__": True, b"data": ..., b"dtype": "<f4", b"shape": [...]}, the key order
// of openpi's msgpack_numpy.
void pack_ndarray_f4(Packer& pk, const float* data, const std::uint32_t* shape, int ndim) {
  std::size_t count = 1;
  for (int i = 0; i < ndim; ++i) count *= shape[i];
  pk.pack_map(4);
  pack_bin_key(pk, "__ndarray__");
  pk.pack_true();
  pack_bin_key(pk, "data");
  const std::size_t bytes = count * sizeof(float);
  pk.pack_bin(static_cast<std::uint32_t>(bytes));
  pk.pack_bin_body(reinterpret_cast<const char*>(data), static_cast<std::uint32_t>(bytes));
  pack_bin_key(pk, "dtype");
  pack_str(pk, "<f4");
  pack_bin_key(pk, "shape");
  pk.pack_array(static_cast<std::uint32_t>(ndim));
  for (int i = 0; i < ndim; ++i) pk.pack_uint32(shape[i]);
}

// Keys may come as str or bin (openpi packs ndarray keys as bin, dict keys as str).
bool key_is(const msgpack::object& k, const char* s) {
  if (k.type != msgpack::type::STR && k.type != msgpack::type::BIN) return false;
  const std::size_t n = std::strlen(s);
  const std::uint32_t size = k.type == msgpack::type::STR ? k.via.str.size : k.via.bin.size;
  const char* p = k.type == msgpack::type::STR ? k.via.str.ptr : k.via.bin.ptr;
  return size == n && std::memcmp(p, s, n) == 0;
}

const msgpack::object* map_find(const msgpack::object& map, const char* key) {
  for (std::uint32_t i = 0; i < map.via.map.size; ++i) {
    if (key_is(map.via.map.ptr[i].key, key)) return &map.via.map.ptr[i].val;
  }
  return nullptr;
}

bool as_int64(const msgpack::object& o, std::int64_t* v) {
  if (o.type == msgpack::type::POSITIVE_INTEGER) {
    if (o.via.u64 > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) return false;
    *v = static_cast<std::int64_t>(o.via.u64);
    return true;
  }
  if (o.type == msgpack::type::NEGATIVE_INTEGER) {
    *v = o.via.i64;
    return true;
  }
  return false;
}

bool as_int(const msgpack::object& o, int* v) {
  std::int64_t w = 0;
  if (!as_int64(o, &w) || w < std::numeric_limits<int>::min() || w > std::numeric_limits<int>::max()) {
    return false;
  }
  *v = static_cast<int>(w);
  return true;
}

bool as_number(const msgpack::object& o, double* v) {
  if (o.type == msgpack::type::FLOAT32 || o.type == msgpack::type::FLOAT64) {
    *v = o.via.f64;
    return true;
  }
  std::int64_t w = 0;
  if (as_int64(o, &w)) {
    *v = static_cast<double>(w);
    return true;
  }
  return false;
}

bool as_string(const msgpack::object& o, std::string* s) {
  if (o.type == msgpack::type::STR) {
    s->assign(o.via.str.ptr, o.via.str.size);
    return true;
  }
  if (o.type == msgpack::type::BIN) {
    s->assign(o.via.bin.ptr, o.via.bin.size);
    return true;
  }
  return false;
}

enum class Dtype { kF4, kF8 };

struct Ndarray {
  const char* data = nullptr;
  std::size_t bytes = 0;
  Dtype dtype = Dtype::kF4;
  int ndim = 0;
  std::uint64_t shape[8] = {};
  std::uint64_t count = 1;
};

constexpr int kMaxDims = 8;
constexpr std::uint64_t kMaxElements = kMaxMessageBytes / sizeof(float);

// Structure first (kProtocolError), then dtype (kBadDtype), then the shape's integers
// (kBadShape if not integers or zero), then the data size (kProtocolError).
PolicyStatus parse_ndarray(const msgpack::object& o, Ndarray* nd) {
  if (o.type != msgpack::type::MAP) return PolicyStatus::kProtocolError;
  const msgpack::object* flag = map_find(o, "__ndarray__");
  const msgpack::object* data = map_find(o, "data");
  const msgpack::object* dtype = map_find(o, "dtype");
  const msgpack::object* shape = map_find(o, "shape");
  if (flag == nullptr || flag->type != msgpack::type::BOOLEAN || !flag->via.boolean) {
    return PolicyStatus::kProtocolError;
  }
  if (data == nullptr || data->type != msgpack::type::BIN || dtype == nullptr || shape == nullptr ||
      shape->type != msgpack::type::ARRAY) {
    return PolicyStatus::kProtocolError;
  }
  std::string dt;
  if (!as_string(*dtype, &dt)) return PolicyStatus::kProtocolError;
  std::size_t itemsize = 0;
  if (dt == "<f4") {
    nd->dtype = Dtype::kF4;
    itemsize = 4;
  } else if (dt == "<f8") {
    nd->dtype = Dtype::kF8;
    itemsize = 8;
  } else {
    return PolicyStatus::kBadDtype;
  }
  if (shape->via.array.size > static_cast<std::uint32_t>(kMaxDims)) return PolicyStatus::kBadShape;
  nd->ndim = static_cast<int>(shape->via.array.size);
  nd->count = 1;
  for (int i = 0; i < nd->ndim; ++i) {
    const msgpack::object& d = shape->via.array.ptr[i];
    if (d.type != msgpack::type::POSITIVE_INTEGER) return PolicyStatus::kBadShape;  // also 0-size (below)
    if (d.via.u64 == 0 || d.via.u64 > kMaxElements) return PolicyStatus::kBadShape;
    nd->shape[i] = d.via.u64;
    nd->count *= d.via.u64;
    if (nd->count > kMaxElements) return PolicyStatus::kBadShape;
  }
  nd->data = data->via.bin.ptr;
  nd->bytes = data->via.bin.size;
  if (nd->bytes != nd->count * itemsize) return PolicyStatus::kProtocolError;
  return PolicyStatus::kOk;
}

// Little-endian copy with conversion; data need not be aligned.
void copy_values(const Ndarray& nd, float* out) {
  if (nd.dtype == Dtype::kF4) {
    std::memcpy(out, nd.data, nd.count * sizeof(float));
    return;
  }
  for (std::uint64_t i = 0; i < nd.count; ++i) {
    double d = 0.0;
    std::memcpy(&d, nd.data + i * sizeof(double), sizeof(double));
    out[i] = static_cast<float>(d);  // out of float range -> inf, rejected as non-finite
  }
}

// One whole message: trailing bytes are an error too.
bool unpack_all(const std::uint8_t* bytes, std::size_t size, msgpack::object_handle* oh) {
  if (bytes == nullptr || size == 0 || size > kMaxMessageBytes) return false;
  // Limits: maps/arrays/strings/bins as large as one message can hold, nesting 16. msgpack
  // allocates an array's or map's elements when it reads the header, before their bytes:
  // an element takes at least one byte (a pair two), so counts above that are refused
  // there and a few header bytes cannot claim megabytes (5 bytes once took 24 MB).
  const std::size_t elements = size < (1u << 20) ? size : (1u << 20);
  const std::size_t pairs = size / 2 < (1u << 16) ? size / 2 : (1u << 16);
  const msgpack::unpack_limit limit(elements, pairs, kMaxMessageBytes, kMaxMessageBytes, 1u << 16, 16);
  std::size_t off = 0;
  *oh = msgpack::unpack(reinterpret_cast<const char*>(bytes), size, off, nullptr, nullptr, limit);
  return off == size;
}

}  // namespace

PolicyStatus encode_observation(const ObservationMessage& msg, std::vector<std::uint8_t>* out) {
  if (out == nullptr || msg.obs_dim < 0 || (msg.obs_dim > 0 && msg.state == nullptr) ||
      msg.num_samples > kMaxNumSamples) {
    return PolicyStatus::kBadArgument;
  }
  try {
    out->clear();
    ByteSink sink{out};
    Packer pk(sink);
    const bool has_prompt = msg.prompt != nullptr;
    const bool has_n = msg.num_samples > 1;
    const bool has_seed = msg.noise_seed != 0;
    pk.pack_map(1u + (has_prompt ? 1u : 0u) + (has_n ? 1u : 0u) + (has_seed ? 1u : 0u));
    pack_str(pk, kKeyState);
    const std::uint32_t shape[1] = {static_cast<std::uint32_t>(msg.obs_dim)};
    pack_ndarray_f4(pk, msg.state, shape, 1);
    if (has_prompt) {
      pack_str(pk, kKeyPrompt);
      pack_str(pk, msg.prompt);
    }
    if (has_n) {
      pack_str(pk, kKeyNumSamples);
      pk.pack_int(msg.num_samples);
    }
    if (has_seed) {
      pack_str(pk, kKeyNoiseSeed);
      pk.pack_uint64(msg.noise_seed);
    }
    return PolicyStatus::kOk;
  } catch (...) {
    return PolicyStatus::kBufferTooSmall;  // only an allocation can fail here
  }
}

PolicyStatus decode_actions(const std::uint8_t* bytes, std::size_t size, std::vector<float>* values,
                            ActionsInfo* info) {
  if (values == nullptr || info == nullptr) return PolicyStatus::kBadArgument;
  *info = ActionsInfo{};
  try {
    msgpack::object_handle oh;
    if (!unpack_all(bytes, size, &oh)) return PolicyStatus::kProtocolError;
    const msgpack::object& root = oh.get();
    if (root.type != msgpack::type::MAP) return PolicyStatus::kProtocolError;
    const msgpack::object* actions = map_find(root, kKeyActions);
    if (actions == nullptr) return PolicyStatus::kProtocolError;
    Ndarray nd;
    const PolicyStatus st = parse_ndarray(*actions, &nd);
    if (st != PolicyStatus::kOk) return st;
    if (nd.ndim != 2 && nd.ndim != 3) return PolicyStatus::kBadShape;
    if (nd.shape[0] > static_cast<std::uint64_t>(kMaxNumSamples) && nd.ndim == 3) return PolicyStatus::kBadShape;
    info->ndim = nd.ndim;
    info->candidates = nd.ndim == 3 ? static_cast<int>(nd.shape[0]) : 1;
    info->chunk_length = static_cast<int>(nd.shape[nd.ndim - 2]);
    info->action_dim = static_cast<int>(nd.shape[nd.ndim - 1]);
    values->resize(nd.count);
    copy_values(nd, values->data());
    for (const float v : *values) {
      if (!std::isfinite(v)) return PolicyStatus::kNonFiniteAction;
    }
    for (const char* timing_key : {kKeyServerTiming, "policy_timing"}) {
      const msgpack::object* timing = map_find(root, timing_key);
      if (timing == nullptr || timing->type != msgpack::type::MAP) continue;
      const msgpack::object* ms = map_find(*timing, kKeyInferMs);
      double v = 0.0;
      if (ms != nullptr && as_number(*ms, &v)) {
        info->has_infer_ms = true;
        info->infer_ms = v;
        break;
      }
    }
    return PolicyStatus::kOk;
  } catch (...) {
    return PolicyStatus::kProtocolError;
  }
}

PolicyStatus decode_metadata(const std::uint8_t* bytes, std::size_t size, Metadata* out) {
  if (out == nullptr) return PolicyStatus::kBadArgument;
  *out = Metadata{};
  try {
    msgpack::object_handle oh;
    if (!unpack_all(bytes, size, &oh)) return PolicyStatus::kProtocolError;
    const msgpack::object& root = oh.get();
    if (root.type != msgpack::type::MAP) return PolicyStatus::kProtocolError;
    struct IntKey {
      const char* key;
      int* field;
    } ints[] = {{"chunk_length", &out->chunk_length}, {"action_horizon", &out->chunk_length},
                {"action_dim", &out->action_dim},     {"obs_dim", &out->obs_dim},
                {"max_batch", &out->max_batch}};
    for (const IntKey& k : ints) {
      const msgpack::object* v = map_find(root, k.key);
      if (v == nullptr || v->type == msgpack::type::NIL) continue;
      if (!as_int(*v, k.field) || *k.field < 0) return PolicyStatus::kProtocolError;
    }
    if (const msgpack::object* task = map_find(root, "task")) {
      if (task->type != msgpack::type::NIL && !as_string(*task, &out->task)) return PolicyStatus::kProtocolError;
    }
    if (const msgpack::object* seed = map_find(root, kKeyNoiseSeed)) {
      if (seed->type == msgpack::type::BOOLEAN) out->noise_seed = seed->via.boolean;
      else if (seed->type != msgpack::type::NIL) return PolicyStatus::kProtocolError;
    }
    return PolicyStatus::kOk;
  } catch (...) {
    return PolicyStatus::kProtocolError;
  }
}

PolicyStatus decode_request(const std::uint8_t* bytes, std::size_t size, RequestMessage* out) {
  if (out == nullptr) return PolicyStatus::kBadArgument;
  out->state.clear();
  out->prompt.clear();
  out->has_prompt = false;
  out->num_samples = 1;
  out->has_num_samples = false;
  out->noise_seed = 0;
  try {
    msgpack::object_handle oh;
    if (!unpack_all(bytes, size, &oh)) return PolicyStatus::kProtocolError;
    const msgpack::object& root = oh.get();
    if (root.type != msgpack::type::MAP) return PolicyStatus::kProtocolError;
    const msgpack::object* state = map_find(root, kKeyState);
    if (state == nullptr) state = map_find(root, "state");
    if (state == nullptr) return PolicyStatus::kProtocolError;
    Ndarray nd;
    const PolicyStatus st = parse_ndarray(*state, &nd);
    if (st == PolicyStatus::kBadShape) return PolicyStatus::kProtocolError;
    if (st != PolicyStatus::kOk) return st;
    out->state.resize(nd.count);
    copy_values(nd, out->state.data());
    if (const msgpack::object* prompt = map_find(root, kKeyPrompt)) {
      if (prompt->type != msgpack::type::NIL) {
        if (prompt->type != msgpack::type::STR) return PolicyStatus::kProtocolError;
        out->prompt.assign(prompt->via.str.ptr, prompt->via.str.size);
        out->has_prompt = true;
      }
    }
    if (const msgpack::object* n = map_find(root, kKeyNumSamples)) {
      int v = 0;
      if (!as_int(*n, &v) || v < 1 || v > kMaxNumSamples) return PolicyStatus::kProtocolError;
      out->num_samples = v;
      out->has_num_samples = true;
    }
    if (const msgpack::object* seed = map_find(root, kKeyNoiseSeed)) {
      if (seed->type != msgpack::type::POSITIVE_INTEGER) return PolicyStatus::kProtocolError;
      out->noise_seed = seed->via.u64;
    }
    return PolicyStatus::kOk;
  } catch (...) {
    return PolicyStatus::kProtocolError;
  }
}

PolicyStatus encode_actions(const float* actions, int candidates, int chunk_length, int action_dim,
                            bool batch_dim, double infer_ms, std::vector<std::uint8_t>* out) {
  if (out == nullptr || actions == nullptr || candidates < 1 || chunk_length < 1 || action_dim < 1 ||
      (!batch_dim && candidates != 1) || candidates > kMaxNumSamples) {
    return PolicyStatus::kBadArgument;
  }
  try {
    out->clear();
    ByteSink sink{out};
    Packer pk(sink);
    const bool timing = infer_ms >= 0.0;
    pk.pack_map(timing ? 2u : 1u);
    pack_str(pk, kKeyActions);
    const std::uint32_t shape3[3] = {static_cast<std::uint32_t>(candidates), static_cast<std::uint32_t>(chunk_length),
                                     static_cast<std::uint32_t>(action_dim)};
    if (batch_dim) {
      pack_ndarray_f4(pk, actions, shape3, 3);
    } else {
      pack_ndarray_f4(pk, actions, shape3 + 1, 2);
    }
    if (timing) {
      pack_str(pk, kKeyServerTiming);
      pk.pack_map(1);
      pack_str(pk, kKeyInferMs);
      pk.pack_double(infer_ms);
    }
    return PolicyStatus::kOk;
  } catch (...) {
    return PolicyStatus::kBufferTooSmall;
  }
}

PolicyStatus encode_metadata(const Metadata& metadata, std::vector<std::uint8_t>* out) {
  if (out == nullptr) return PolicyStatus::kBadArgument;
  try {
    out->clear();
    ByteSink sink{out};
    Packer pk(sink);
    pk.pack_map(6);
    pack_str(pk, "task");
    // All of the task's bytes (a decoded task may hold a NUL; c_str() would cut it there).
    pk.pack_str(static_cast<std::uint32_t>(metadata.task.size()));
    pk.pack_str_body(metadata.task.data(), static_cast<std::uint32_t>(metadata.task.size()));
    pack_str(pk, "chunk_length");
    pk.pack_int(metadata.chunk_length);
    pack_str(pk, "action_dim");
    pk.pack_int(metadata.action_dim);
    pack_str(pk, "obs_dim");
    pk.pack_int(metadata.obs_dim);
    pack_str(pk, "max_batch");
    pk.pack_int(metadata.max_batch);
    pack_str(pk, kKeyNoiseSeed);
    if (metadata.noise_seed) pk.pack_true();
    else pk.pack_false();
    return PolicyStatus::kOk;
  } catch (...) {
    return PolicyStatus::kBufferTooSmall;
  }
}

}  // namespace openpi
}  // namespace hal
}  // namespace dc
