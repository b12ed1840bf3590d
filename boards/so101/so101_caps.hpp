// SO-101 arm (6 x Feetech STS3215: 5 joints + gripper) running DREAM-Chunk at 30 Hz,
// the paper's hardware setting (SPEC section 1): chunk 30, execution horizon 30.
#pragma once

#include "dreamchunk/capacity.hpp"

namespace dc {
namespace boards {
namespace so101 {

constexpr int kServos = 6;
constexpr int kControlHz = 30;
constexpr int kChunkLength = 30;
constexpr int kExecutionHorizon = 30;
constexpr int kMaxCandidates = 20;  // the paper runs N = 10 on this arm
constexpr int kMaxObservation = 64;  // joint positions plus task features
constexpr int kLatent = 256;         // JEPA latent (SPEC section 2)
constexpr int kWidth = 512;          // widest hidden layer (SPEC section 2)
// The STS3215's motion limits, for the safety filter (core/include/dreamchunk/safety_filter.hpp):
// no-load speed 0.222 s / 60 deg (the servo model's no_load_speed_rad_s), and the profile
// acceleration the firmware configures (register 41 = 254, in units of 100 steps/s^2).
constexpr float kServoMaxSpeedRadS = 4.71f;
constexpr float kServoMaxAccelRadS2 = 254.0f * 100.0f * 6.2831853f / 4096.0f;  // 38.96

using Caps = Capacity<kMaxCandidates, kChunkLength, kServos, kMaxObservation, kLatent, kWidth>;

}  // namespace so101
}  // namespace boards
}  // namespace dc
