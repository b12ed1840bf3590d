// LeRobot SO-101 calibration import (boards/so101/lerobot_calibration.hpp,
// parse_lerobot_calibration) on arbitrary text, and LeRobot's unit mapping on what it
// accepts.
//
// Input: the JSON text (no prefix: the seeds are LeRobot's own files).
// Invariants on kOk:
//   - six motors present, ids 0..253 and distinct, drive_mode 0 or 1, |homing_offset| <=
//     2047, 0 <= range_min < range_max <= 4095 (what the parser promises);
//   - round trip: the calibration written back as LeRobot's JSON parses to the same values;
//   - units: every raw count of the range maps to DEGREES / RANGE_0_100 / RANGE_M100_100
//     and back to within one count (LeRobot's int() truncation), and from_lerobot_units
//     inverts to_lerobot_units to within one count;
//   - the board calibration's zero count lies inside the range.
// Every other result is one of the named errors.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "fuzz_util.hpp"
#include "so101/lerobot_calibration.hpp"

using namespace dc::boards::so101;

namespace {

int format_calibration(const LerobotCalibration& cal, char* out, std::size_t cap) {
  int n = std::snprintf(out, cap, "{");
  for (int j = 0; j < kServos; ++j) {
    const LerobotMotor& m = cal.motor[j];
    n += std::snprintf(out + n, cap - static_cast<std::size_t>(n),
                       "%s\n    \"%s\": {\n        \"id\": %d,\n        \"drive_mode\": %d,\n"
                       "        \"homing_offset\": %d,\n        \"range_min\": %d,\n        \"range_max\": %d\n    }",
                       j == 0 ? "" : ",", kLerobotMotorNames[j], m.id, m.drive_mode, m.homing_offset, m.range_min,
                       m.range_max);
  }
  n += std::snprintf(out + n, cap - static_cast<std::size_t>(n), "\n}\n");
  return n;
}

bool within_one(int a, int b) { return std::abs(a - b) <= 1; }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const char* text = reinterpret_cast<const char*>(data);
  LerobotCalibration cal;
  const CalibrationError e = parse_lerobot_calibration(text, size, &cal);
  FUZZ_CHECK(static_cast<int>(e) <= static_cast<int>(CalibrationError::kDuplicateId));
  if (e != CalibrationError::kOk) return 0;

  for (int j = 0; j < kServos; ++j) {
    const LerobotMotor& m = cal.motor[j];
    FUZZ_CHECK(m.present);
    FUZZ_CHECK(m.id >= 0 && m.id <= 253);
    FUZZ_CHECK(m.drive_mode == 0 || m.drive_mode == 1);
    FUZZ_CHECK(m.homing_offset >= -2047 && m.homing_offset <= 2047);
    FUZZ_CHECK(m.range_min >= 0 && m.range_min < m.range_max && m.range_max <= 4095);
    for (int k = 0; k < j; ++k) FUZZ_CHECK(cal.motor[k].id != m.id);
  }

  static char buf[2048];
  const int n = format_calibration(cal, buf, sizeof buf);
  FUZZ_CHECK(n > 0 && static_cast<std::size_t>(n) < sizeof buf);
  LerobotCalibration again;
  FUZZ_CHECK(parse_lerobot_calibration(buf, static_cast<std::size_t>(n), &again) == CalibrationError::kOk);
  for (int j = 0; j < kServos; ++j) {
    const LerobotMotor &a = cal.motor[j], &b = again.motor[j];
    FUZZ_CHECK(a.id == b.id && a.drive_mode == b.drive_mode && a.homing_offset == b.homing_offset &&
               a.range_min == b.range_min && a.range_max == b.range_max);
  }

  // Units: a handful of counts per motor (both ends, the middle, and counts from the text).
  for (int j = 0; j < kServos; ++j) {
    const LerobotMotor& m = cal.motor[j];
    const int span = m.range_max - m.range_min;
    const int probes[] = {m.range_min, m.range_max, (m.range_min + m.range_max) / 2,
                          m.range_min + static_cast<int>(size % static_cast<std::size_t>(span + 1)),
                          m.range_min + static_cast<int>((size * 7919u) % static_cast<std::size_t>(span + 1))};
    for (const int raw : probes) {
      const double deg = lerobot_degrees(m, raw);
      FUZZ_CHECK(std::isfinite(deg));
      FUZZ_CHECK(within_one(lerobot_degrees_to_raw(m, deg), raw));
      const double v100 = lerobot_range_0_100(m, raw);
      FUZZ_CHECK(v100 >= 0.0 && v100 <= 100.0);
      FUZZ_CHECK(within_one(lerobot_range_0_100_to_raw(m, v100), raw));
      const double v200 = lerobot_range_m100_100(m, raw);
      FUZZ_CHECK(v200 >= -100.0 && v200 <= 100.0);
      FUZZ_CHECK(within_one(lerobot_range_m100_100_to_raw(m, v200), raw));
    }
  }
  std::uint16_t raw[kServos], back[kServos];
  double units[kServos];
  for (int j = 0; j < kServos; ++j)
    raw[j] = static_cast<std::uint16_t>(cal.motor[j].range_min +
                                        (size * (j + 3u)) % static_cast<std::size_t>(cal.motor[j].range_max -
                                                                                    cal.motor[j].range_min + 1));
  to_lerobot_units(cal, raw, units);
  from_lerobot_units(cal, units, back);
  for (int j = 0; j < kServos; ++j) FUZZ_CHECK(within_one(raw[j], back[j]));

  const Calibration board = to_board_calibration(cal);
  for (int j = 0; j < kServos; ++j) {
    FUZZ_CHECK(board.ids[j] == cal.motor[j].id);
    FUZZ_CHECK(board.joint[j].zero_count >= board.joint[j].range_min &&
               board.joint[j].zero_count <= board.joint[j].range_max);
  }
  return 0;
}
