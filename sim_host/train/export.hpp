// Export of trained models to the core's model file (docs/model-format.md): the tensors
// in the kind's file order, plus the training config as the metadata block. No libtorch
// here: trainers hand over a fill callback that copies their parameters.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "dreamchunk/model_format.hpp"

namespace dc {
namespace train {

using FillFn = std::function<void(const TensorSpec& spec, float* dst)>;

// Builds the file in memory. False with *error (the core's error name) on failure.
bool build_model_file(ModelKind kind, const ModelDims& dims, float rms_eps, float ln_eps, const FillFn& fill,
                      const std::string& metadata_json, std::vector<std::uint8_t>* file, std::string* error);

// Builds, parses back (the loader's own validation) and writes `path` atomically
// (a temporary file renamed over it).
bool export_model_file(const std::string& path, ModelKind kind, const ModelDims& dims, float rms_eps, float ln_eps,
                       const FillFn& fill, const std::string& metadata_json, std::string* error);

// Reads a whole model file into 16-byte aligned storage and parses it.
struct LoadedModel {
  std::vector<std::uint8_t> storage;  // over-allocated; `bytes` is the aligned start
  const std::uint8_t* bytes = nullptr;
  std::size_t size = 0;
  ModelView view;
};
bool load_model_file(const std::string& path, LoadedModel* out, std::string* error);

}  // namespace train
}  // namespace dc
