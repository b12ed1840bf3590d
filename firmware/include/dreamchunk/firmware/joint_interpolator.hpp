// The firmware's name for the core's joint interpolator (core/include/dreamchunk/
// joint_interpolator.hpp): the 500 Hz setpoint stream of the CAN boards, the safety
// filter's motion profile.
#pragma once

#include "dreamchunk/joint_interpolator.hpp"

namespace dc {
namespace firmware {

using ::dc::interpolator_error_name;
using ::dc::InterpolatorCounters;
using ::dc::InterpolatorError;
using ::dc::InterpolatorJointLimits;
using ::dc::JointInterpolator;
using ::dc::JointSetpoint;

}  // namespace firmware
}  // namespace dc
