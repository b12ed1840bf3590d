// LeRobot SO-101 calibration import: the JSON file LeRobot's `lerobot-calibrate` writes
// (one object per motor name: id, drive_mode, homing_offset, range_min, range_max), and
// raw counts <-> LeRobot joint units computed the way LeRobot's motors bus does
// (docs/feetech-bus.md, "LeRobot calibration"):
//
//   DEGREES        deg = (raw - mid) * 360 / 4095,  mid = (range_min + range_max) / 2
//                  raw = int(deg * 4095 / 360 + mid)          (no clamp, no drive_mode)
//   RANGE_0_100    v = (clamp(raw) - min) / (max - min) * 100, drive_mode: 100 - v
//   RANGE_M100_100 v = (clamp(raw) - min) / (max - min) * 200 - 100, drive_mode: -v
//
// SO-101 follower with use_degrees: joints 1..5 in DEGREES, the gripper in RANGE_0_100.
// The counts are what the servo reports *after* its homing offset (register 31,
// present = actual - offset), which is why the offset must be written to the servos.
//
// Pure and heap-free: the parser reads the file's text from a caller buffer, so a
// bare-metal board can take the same file from flash.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "so101/so101_board.hpp"

namespace dc {
namespace boards {
namespace so101 {

constexpr double kLerobotMaxRes = 4095.0;  // LeRobot: model resolution (4096) - 1

// Joint order of the SO-101 (ids 1..6 on a standard arm).
constexpr const char* kLerobotMotorNames[kServos] = {"shoulder_pan", "shoulder_lift", "elbow_flex",
                                                      "wrist_flex",   "wrist_roll",    "gripper"};
constexpr int kGripperJoint = 5;

struct LerobotMotor {
  int id = 0;
  int drive_mode = 0;
  int homing_offset = 0;
  int range_min = 0;
  int range_max = 4095;
  bool present = false;
};

struct LerobotCalibration {
  LerobotMotor motor[kServos];  // in kLerobotMotorNames order
};

enum class CalibrationError : std::uint8_t {
  kOk = 0,
  kSyntax,          // not the JSON shape LeRobot writes
  kUnknownMotor,    // a motor name that is not an SO-101 joint
  kMissingMotor,    // one of the six joints is absent
  kMissingField,    // id, drive_mode, homing_offset, range_min or range_max absent
  kBadValue,        // id not 0..253, drive_mode not 0/1, |homing_offset| > 2047, ranges outside 0..4095
  kEmptyRange,      // range_min >= range_max
  kDuplicateId,
};

inline const char* calibration_error_name(CalibrationError e) {
  switch (e) {
    case CalibrationError::kOk: return "ok";
    case CalibrationError::kSyntax: return "syntax";
    case CalibrationError::kUnknownMotor: return "unknown_motor";
    case CalibrationError::kMissingMotor: return "missing_motor";
    case CalibrationError::kMissingField: return "missing_field";
    case CalibrationError::kBadValue: return "bad_value";
    case CalibrationError::kEmptyRange: return "empty_range";
    case CalibrationError::kDuplicateId: return "duplicate_id";
  }
  return "unknown_calibration_error";
}

namespace detail {

struct Cursor {
  const char* p;
  const char* end;
  void skip_ws() {
    while (p < end && (*p == ' ' || *p == '\n' || *p == '\r' || *p == '\t')) ++p;
  }
  bool take(char c) {
    skip_ws();
    if (p < end && *p == c) {
      ++p;
      return true;
    }
    return false;
  }
  bool peek(char c) {
    skip_ws();
    return p < end && *p == c;
  }
  // A string without escapes (LeRobot's keys never have any), copied NUL-terminated.
  bool string(char* out, std::size_t cap) {
    if (!take('"')) return false;
    std::size_t n = 0;
    while (p < end && *p != '"') {
      if (*p == '\\' || n + 1 >= cap) return false;
      out[n++] = *p++;
    }
    if (p >= end) return false;
    ++p;
    out[n] = '\0';
    return true;
  }
  bool integer(long* v) {
    skip_ws();
    bool neg = false;
    if (p < end && *p == '-') {
      neg = true;
      ++p;
    }
    if (p >= end || *p < '0' || *p > '9') return false;
    long x = 0;
    int digits = 0;
    while (p < end && *p >= '0' && *p <= '9') {
      if (++digits > 9) return false;
      x = x * 10 + (*p++ - '0');
    }
    if (p < end && (*p == '.' || *p == 'e' || *p == 'E')) return false;  // LeRobot writes integers
    *v = neg ? -x : x;
    return true;
  }
};

}  // namespace detail

// Parses LeRobot's calibration JSON. Unknown integer fields inside a motor are ignored.
inline CalibrationError parse_lerobot_calibration(const char* text, std::size_t size, LerobotCalibration* out) {
  *out = LerobotCalibration{};
  detail::Cursor c{text, text + size};
  if (!c.take('{')) return CalibrationError::kSyntax;
  bool first = true;
  while (!c.take('}')) {
    if (!first && !c.take(',')) return CalibrationError::kSyntax;
    first = false;
    char name[32];
    if (!c.string(name, sizeof name) || !c.take(':') || !c.take('{')) return CalibrationError::kSyntax;
    int joint = -1;
    for (int j = 0; j < kServos; ++j)
      if (std::strcmp(name, kLerobotMotorNames[j]) == 0) joint = j;
    if (joint < 0) return CalibrationError::kUnknownMotor;
    LerobotMotor& m = out->motor[joint];
    if (m.present) return CalibrationError::kSyntax;  // the same motor twice
    unsigned seen = 0;
    bool first_field = true;
    while (!c.take('}')) {
      if (!first_field && !c.take(',')) return CalibrationError::kSyntax;
      first_field = false;
      char key[32];
      long v = 0;
      if (!c.string(key, sizeof key) || !c.take(':') || !c.integer(&v)) return CalibrationError::kSyntax;
      if (v < -100000 || v > 100000) return CalibrationError::kBadValue;
      const int iv = static_cast<int>(v);
      if (std::strcmp(key, "id") == 0) { m.id = iv; seen |= 1u; }
      else if (std::strcmp(key, "drive_mode") == 0) { m.drive_mode = iv; seen |= 2u; }
      else if (std::strcmp(key, "homing_offset") == 0) { m.homing_offset = iv; seen |= 4u; }
      else if (std::strcmp(key, "range_min") == 0) { m.range_min = iv; seen |= 8u; }
      else if (std::strcmp(key, "range_max") == 0) { m.range_max = iv; seen |= 16u; }
    }
    if (seen != 31u) return CalibrationError::kMissingField;
    m.present = true;
  }
  c.skip_ws();
  if (c.p != c.end) return CalibrationError::kSyntax;
  for (int j = 0; j < kServos; ++j) {
    const LerobotMotor& m = out->motor[j];
    if (!m.present) return CalibrationError::kMissingMotor;
    if (m.id < 0 || m.id > 253 || (m.drive_mode != 0 && m.drive_mode != 1) || m.homing_offset < -2047 ||
        m.homing_offset > 2047 || m.range_min < 0 || m.range_max > 4095)
      return CalibrationError::kBadValue;
    if (m.range_min >= m.range_max) return CalibrationError::kEmptyRange;
    for (int k = 0; k < j; ++k)
      if (out->motor[k].id == m.id) return CalibrationError::kDuplicateId;
  }
  return CalibrationError::kOk;
}

// ---- LeRobot's units ------------------------------------------------------------------

inline double lerobot_mid(const LerobotMotor& m) { return (m.range_min + m.range_max) / 2.0; }

inline double lerobot_clamp(const LerobotMotor& m, double raw) {
  return raw < m.range_min ? m.range_min : (raw > m.range_max ? m.range_max : raw);
}

inline double lerobot_degrees(const LerobotMotor& m, int raw) {
  return (raw - lerobot_mid(m)) * 360.0 / kLerobotMaxRes;
}
inline int lerobot_degrees_to_raw(const LerobotMotor& m, double deg) {
  return static_cast<int>(deg * kLerobotMaxRes / 360.0 + lerobot_mid(m));  // Python int(): toward zero
}

inline double lerobot_range_0_100(const LerobotMotor& m, int raw) {
  const double v = (lerobot_clamp(m, raw) - m.range_min) / (m.range_max - m.range_min) * 100.0;
  return m.drive_mode ? 100.0 - v : v;
}
inline int lerobot_range_0_100_to_raw(const LerobotMotor& m, double v) {
  if (m.drive_mode) v = 100.0 - v;
  v = v < 0.0 ? 0.0 : (v > 100.0 ? 100.0 : v);
  return static_cast<int>(v / 100.0 * (m.range_max - m.range_min) + m.range_min);
}

inline double lerobot_range_m100_100(const LerobotMotor& m, int raw) {
  const double v = (lerobot_clamp(m, raw) - m.range_min) / (m.range_max - m.range_min) * 200.0 - 100.0;
  return m.drive_mode ? -v : v;
}
inline int lerobot_range_m100_100_to_raw(const LerobotMotor& m, double v) {
  if (m.drive_mode) v = -v;
  v = v < -100.0 ? -100.0 : (v > 100.0 ? 100.0 : v);
  return static_cast<int>((v + 100.0) / 200.0 * (m.range_max - m.range_min) + m.range_min);
}

// SO-101 follower (use_degrees = true): degrees for joints 1..5, 0..100 for the gripper.
inline void to_lerobot_units(const LerobotCalibration& cal, const std::uint16_t* raw, double* out) {
  for (int j = 0; j < kServos; ++j)
    out[j] = j == kGripperJoint ? lerobot_range_0_100(cal.motor[j], raw[j]) : lerobot_degrees(cal.motor[j], raw[j]);
}
inline void from_lerobot_units(const LerobotCalibration& cal, const double* units, std::uint16_t* raw) {
  for (int j = 0; j < kServos; ++j) {
    const LerobotMotor& m = cal.motor[j];
    int r = j == kGripperJoint ? lerobot_range_0_100_to_raw(m, units[j]) : lerobot_degrees_to_raw(m, units[j]);
    r = r < 0 ? 0 : (r > 4095 ? 4095 : r);
    raw[j] = static_cast<std::uint16_t>(r);
  }
}

// The board's calibration (radians about the range middle, commands clamped to
// [range_min, range_max]). Its radian is LeRobot's degree x pi/180 up to the 4096/4095
// scale (0.024 %) and the rounding of an odd range's half-count middle.
inline Calibration to_board_calibration(const LerobotCalibration& cal) {
  Calibration b;
  for (int j = 0; j < kServos; ++j) {
    const LerobotMotor& m = cal.motor[j];
    b.ids[j] = static_cast<std::uint8_t>(m.id);
    b.joint[j].zero_count = static_cast<std::uint16_t>((m.range_min + m.range_max + 1) / 2);
    b.joint[j].direction = 1;  // LeRobot's DEGREES ignores drive_mode (SO-101 files have 0)
    b.joint[j].range_min = static_cast<std::uint16_t>(m.range_min);
    b.joint[j].range_max = static_cast<std::uint16_t>(m.range_max);
  }
  return b;
}

}  // namespace so101
}  // namespace boards
}  // namespace dc
