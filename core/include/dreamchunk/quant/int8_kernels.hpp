// Integer kernels of the int8 world models, batched over candidates
// (docs/quantization.md). Activations live in int16 buffers, row r of X is candidate r,
// rows `ld` elements apart; a value in the int8 range is simply an int16 in
// [-127, 127]. Weights are int8, row-major out x in, as stored in the model file.
// Every kernel is integer-only and exact; linear() may use an optimised twin (SSE4.1 /
// AVX2, NEON, Cortex-M7 SMLAD), linear_reference() is the plain loop it must equal.
#pragma once

#include <cstdint>

namespace dc {
namespace q {

// The per-tensor constants of a norm layer (written by `dreamchunk quantize`).
struct NormParams {
  std::int32_t eps = 0;               // epsilon in the squared input domain (x dim^2 for LayerNorm)
  std::int32_t gamma_multiplier = 0;  // (normalised Q11 x gamma_q) -> output domain
  std::int32_t gamma_shift = 0;
  // SiLU output: int8 (entries x 128, clamp 127) or int16 (entries as is, clamp 32767).
  std::int32_t lut_frac_bits = 7;
  std::int32_t out_max = 127;
  // The normalised value's precision: 11 (Q11, n x gamma in int32) or 15 (kFlagNormQ15:
  // Q15, n x gamma in int64 rounded back to Q11 x gamma, so the gamma multiplier is the
  // same; the reference and the AVX2 twins).
  std::int32_t norm_frac_bits = 11;
};

// Y[r][o] = clamp(MBQM(bias[o] + sum_i W[o][i] X[r][i], requant[2o], requant[2o+1]), lo, hi)
// for r < n, o < out. requant holds (multiplier, shift) per output channel. The caller
// guarantees the int32 accumulator cannot overflow (the loader's bounds on in).
void linear(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out,
            int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
            std::int32_t hi);
void linear_reference(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant,
                      int out, int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy,
                      std::int32_t lo, std::int32_t hi);
// int16 weights (kFlagInt16Weights): the same with an exact int64 accumulator and
// requant rows of three, (multiplier, shift, pre-shift):
// Y[r][o] = clamp(MBQM(rounding_narrow_i64(bias[o] + sum_i W[o][i] X[r][i], pre), M, shift), lo, hi).
void linear(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int out,
            int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
            std::int32_t hi);
void linear_reference(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant,
                      int out, int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy,
                      std::int32_t lo, std::int32_t hi);
// The name of the twin linear() runs on this build ("reference", "sse2", "avx2",
// "avx512-vnni", "neon", "m7-smlad").
const char* linear_variant();
#if defined(__x86_64__)
// x86-64 runs AVX2 where the CPU has it: the SSE2 twin stays reachable for its test.
void linear_sse2(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                 const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi);
// The AVX2 twin where the CPU has it (else the reference): linear() prefers AVX-512 VNNI.
void linear_avx2_twin(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                      const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi);
void linear_avx2_twin(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                      const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi);
void linear_sse2(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                 const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi);
#endif

// SiLU through a 257-entry table over the int16 input range: entry j holds
// round(2^frac_bits * silu(s_t (256 j - 32768)) / s_a); linear interpolation between
// entries, the result rounded and clamped to [-out_max, out_max]. int8 activations use
// frac_bits 7, out_max 127; int16 activations 0 and 32767.
std::int32_t silu_lut(std::int32_t t, const std::int16_t* lut, std::int32_t frac_bits = 7, std::int32_t out_max = 127);
constexpr int kSiluLutSize = 257;

// The RSSM's gate nonlinearities (kind 5) are tables of the same form (frac_bits 0):
// sigmoid entries round(32768 sigmoid(s_in (256 j - 32768))) in [0, 32767] (Q15, the
// top entry clamped), tanh entries round(32767 tanh(.)) (the latent step 1 / 32767).
inline std::int32_t sigmoid_lut(std::int32_t t, const std::int16_t* lut) { return silu_lut(t, lut, 0, 32767); }
inline std::int32_t tanh_lut(std::int32_t t, const std::int16_t* lut) { return silu_lut(t, lut, 0, 32767); }

// The block GRU's gated update of one candidate (RSSM, kind 5; SPEC section 2), per
// element i of h (deter = blocks x block), block g = i / block, j = i % block, the gate
// pre-activations of block g at gates[3 block g + (0, block, 2 block) + j] = (r, c, u):
//   r  = sigmoid_lut(g_r)                                       (Q15)
//   t  = clamp(MBQM(r g_c, reset_multiplier, reset_shift), +-32767) (the tanh table's step)
//   c  = tanh_lut(t)                                            (step 1 / 32767)
//   u  = sigmoid_lut(g_u)                                       (Q15; the "- 1" is in the bias)
//   h' = h + RoundingDivideByPOT(u (c - h), 15)                 (ties away from zero)
// |u (c - h)| <= 32767 x 65534 < 2^31, and h' lies between h and c: no clamp is needed.
// gru_update() may run an optimised twin (AVX2, NEON, Cortex-M7), gru_update_reference()
// is the plain loop it must equal.
struct GruTables {
  const std::int16_t* reset = nullptr;   // sigmoid
  const std::int16_t* candidate = nullptr;  // tanh
  const std::int16_t* update = nullptr;  // sigmoid
  std::int32_t reset_multiplier = 0;
  std::int32_t reset_shift = 0;
};
void gru_update(const std::int16_t* gates, int blocks, int block, const std::int16_t* h, const GruTables& t,
                std::int16_t* h_next);
void gru_update_reference(const std::int16_t* gates, int blocks, int block, const std::int16_t* h,
                          const GruTables& t, std::int16_t* h_next);

// In place, per row: h (int16 domain, |h| <= 32767) -> RMSNorm -> x gamma -> SiLU
// (activation range). rms_norm_silu() may run an optimised twin (x86-64: AVX2 where the
// CPU has it; aarch64: NEON; Cortex-M7: the DSP extension); rms_norm_silu_reference() is
// the plain loop it must equal bit for bit.
void rms_norm_silu(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                   const NormParams& p, const std::int16_t* lut);
void rms_norm_silu_reference(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                             const NormParams& p, const std::int16_t* lut);

// Per row: LayerNorm of X (int16 domain, |x| <= 32767) -> x gamma + beta -> Y, int8
// [-127, 127] or int16 [-32767, 32767] (the latent's type). Twins as rms_norm_silu().
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy);
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy);
void layer_norm_reference(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                          const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy);
void layer_norm_reference(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                          const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy);
// The name of the twin of the norms and the elementwise kernels below on this build
// ("reference", "avx2", "neon", "m7-dsp").
const char* norm_variant();

// The predictor's residual: y[i] = clamp(y[i] + MBQM(z[i], m, shift), -32767, 32767) for
// i < dim (z from the latent step to the LayerNorm's input step). Twins as the norms.
void add_requantized(std::int16_t* y, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift);
void add_requantized(std::int16_t* y, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift);
void add_requantized_reference(std::int16_t* y, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift);
void add_requantized_reference(std::int16_t* y, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift);

// The wide residual (kFlagWideResidual): the predictor's output p (int16 in its own step)
// and z summed in int32 at a step 2^kWideResidualShift finer than p's:
// r[i] = clamp(p[i] 2^kWideResidualShift + MBQM(z[i], m, shift), +-kWideResidualMax), then
// a LayerNorm of the int32 rows (|x| <= kWideResidualMax, dim <= kWideResidualMaxDim keep
// its int64 sums exact). Twins as the norms; *_reference is the plain loop.
constexpr int kWideResidualShift = 2;
constexpr std::int32_t kWideResidualMax = 1 << 18;
constexpr int kWideResidualMaxDim = 256;
void add_residual_wide(const std::int16_t* p, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r);
void add_residual_wide(const std::int16_t* p, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r);
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy);
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy);
void add_residual_wide_reference(const std::int16_t* p, const std::int8_t* z, int dim, std::int32_t m,
                                 std::int32_t shift, std::int32_t* r);
void add_residual_wide_reference(const std::int16_t* p, const std::int16_t* z, int dim, std::int32_t m,
                                 std::int32_t shift, std::int32_t* r);
void layer_norm_wide_reference(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                               const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy);
void layer_norm_wide_reference(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                               const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy);

// Exact squared Euclidean distance and dot product of two int8 vectors (dim <= 32768),
// and of two int16 vectors in int64 (dim <= 2^32).
std::int32_t squared_distance(const std::int8_t* a, const std::int8_t* b, int dim);
std::int32_t dot(const std::int8_t* a, const std::int8_t* b, int dim);
std::int64_t squared_distance(const std::int16_t* a, const std::int16_t* b, int dim);
std::int64_t dot(const std::int16_t* a, const std::int16_t* b, int dim);
// The plain loops squared_distance() and dot() (twins as the norms) must equal.
std::int32_t squared_distance_reference(const std::int8_t* a, const std::int8_t* b, int dim);
std::int64_t squared_distance_reference(const std::int16_t* a, const std::int16_t* b, int dim);
std::int32_t dot_reference(const std::int8_t* a, const std::int8_t* b, int dim);
std::int64_t dot_reference(const std::int16_t* a, const std::int16_t* b, int dim);

}  // namespace q
}  // namespace dc
