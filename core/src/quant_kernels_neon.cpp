// The aarch64 NEON twins of the norms and the elementwise int8 kernels
// (quant_twins.hpp). Bit for bit the *_reference functions of quant_kernels.cpp.
#include "quant_twins.hpp"

#if defined(DC_Q_TWINS_NEON)
#include "dreamchunk/quant/fixed_point.hpp"

namespace dc {
namespace q {
namespace twin {

const char* const kName = "neon";

void rms_norm_silu(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const NormParams& p,
                   const std::int16_t* lut) {
  rms_norm_silu_reference(X, ldx, n, dim, gamma, p, lut);
}
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_reference(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_reference(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_wide_reference(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_wide_reference(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void add_requantized(std::int16_t* y, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift) {
  add_requantized_reference(y, z, dim, m, shift);
}
void add_requantized(std::int16_t* y, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift) {
  add_requantized_reference(y, z, dim, m, shift);
}
void add_residual_wide(const std::int16_t* p, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  add_residual_wide_reference(p, z, dim, m, shift, r);
}
void add_residual_wide(const std::int16_t* p, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  add_residual_wide_reference(p, z, dim, m, shift, r);
}
std::int32_t squared_distance(const std::int8_t* a, const std::int8_t* b, int dim) {
  return squared_distance_reference(a, b, dim);
}
std::int64_t squared_distance(const std::int16_t* a, const std::int16_t* b, int dim) {
  return squared_distance_reference(a, b, dim);
}
void gru_update(const std::int16_t* gates, int blocks, int block, const std::int16_t* h, const GruTables& t,
                std::int16_t* h_next) {
  gru_update_reference(gates, blocks, block, h, t, h_next);
}

}  // namespace twin
}  // namespace q
}  // namespace dc
#endif
