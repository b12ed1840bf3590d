// The optimised twins of q::linear_reference(), chosen at compile time; each must give
// the reference's bits (tests/core/test_quant_kernels.cpp).
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"

namespace dc {
namespace q {

const char* linear_variant() { return "reference"; }

void linear(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out,
            int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
            std::int32_t hi) {
  linear_reference(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
}

}  // namespace q
}  // namespace dc
