#include "train/export.hpp"

#include <cstdio>
#include <cstring>

#include "dreamchunk/error.hpp"

namespace dc {
namespace train {
namespace {

struct FillCtx {
  const FillFn* fill;
};

void fill_thunk(void* ctx, const TensorSpec& spec, float* dst) { (*static_cast<FillCtx*>(ctx)->fill)(spec, dst); }

std::uint8_t* aligned_start(std::vector<std::uint8_t>* v) {
  const auto p = reinterpret_cast<std::uintptr_t>(v->data());
  return v->data() + ((kTensorAlign - p % kTensorAlign) % kTensorAlign);
}

}  // namespace

bool build_model_file(ModelKind kind, const ModelDims& dims, float rms_eps, float ln_eps, const FillFn& fill,
                      const std::string& metadata_json, std::vector<std::uint8_t>* file, std::string* error) {
  const std::size_t size = model_file_size(kind, dims, metadata_json.size());
  if (size == 0) {
    *error = "bad_dimensions";
    return false;
  }
  std::vector<std::uint8_t> buf(size + kTensorAlign);
  std::uint8_t* out = aligned_start(&buf);
  FillCtx ctx{&fill};
  std::size_t written = 0;
  const Error e = write_model(kind, dims, rms_eps, ln_eps, fill_thunk, &ctx, out, size, &written,
                              metadata_json.empty() ? nullptr : metadata_json.data(), metadata_json.size());
  if (e != Error::kOk) {
    *error = error_name(e);
    return false;
  }
  file->assign(out, out + written);
  return true;
}

bool export_model_file(const std::string& path, ModelKind kind, const ModelDims& dims, float rms_eps, float ln_eps,
                       const FillFn& fill, const std::string& metadata_json, std::string* error) {
  std::vector<std::uint8_t> file;
  if (!build_model_file(kind, dims, rms_eps, ln_eps, fill, metadata_json, &file, error)) return false;
  // Parse it back from aligned storage: what we write, the loader accepts.
  std::vector<std::uint8_t> check(file.size() + kTensorAlign);
  std::uint8_t* c = aligned_start(&check);
  std::memcpy(c, file.data(), file.size());
  ModelView v;
  const Error e = parse_model(ByteSpan{c, file.size()}, &v);
  if (e != Error::kOk) {
    *error = std::string("exported file does not parse: ") + error_name(e);
    return false;
  }
  const std::string tmp = path + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) {
    *error = "cannot write " + tmp;
    return false;
  }
  const bool ok = std::fwrite(file.data(), 1, file.size(), f) == file.size();
  if (std::fclose(f) != 0 || !ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    *error = "cannot write " + path;
    return false;
  }
  return true;
}

bool load_model_file(const std::string& path, LoadedModel* out, std::string* error) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    *error = "cannot open " + path;
    return false;
  }
  std::vector<std::uint8_t> raw;
  std::uint8_t chunk[65536];
  std::size_t n;
  while ((n = std::fread(chunk, 1, sizeof chunk, f)) > 0) raw.insert(raw.end(), chunk, chunk + n);
  std::fclose(f);
  out->storage.assign(raw.size() + kTensorAlign, 0);
  std::uint8_t* p = aligned_start(&out->storage);
  std::memcpy(p, raw.data(), raw.size());
  out->bytes = p;
  out->size = raw.size();
  const Error e = parse_model(ByteSpan{p, raw.size()}, &out->view);
  if (e != Error::kOk) {
    *error = path + ": " + error_name(e);
    return false;
  }
  return true;
}

}  // namespace train
}  // namespace dc
