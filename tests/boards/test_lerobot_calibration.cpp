// LeRobot SO-101 calibration import: the example file, LeRobot's unit mapping worked by
// hand (docs/feetech-bus.md), the board calibration it yields, and named errors.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstring>

#include "so101/lerobot_calibration.hpp"

using namespace dc::boards::so101;

namespace {

std::size_t read_file(const char* path, char* buf, std::size_t cap) {
  std::FILE* f = std::fopen(path, "rb");
  if (f == nullptr) return 0;
  const std::size_t n = std::fread(buf, 1, cap, f);
  std::fclose(f);
  return n;
}

CalibrationError parse(const char* text, LerobotCalibration* cal) {
  return parse_lerobot_calibration(text, std::strlen(text), cal);
}

char g_text[8192];

}  // namespace

TEST_CASE("the example file parses into six SO-101 joints") {
  const std::size_t n = read_file(DC_TEST_DATA_DIR "/so101_lerobot_calibration.json", g_text, sizeof g_text);
  REQUIRE(n > 0);
  LerobotCalibration cal;
  REQUIRE(parse_lerobot_calibration(g_text, n, &cal) == CalibrationError::kOk);
  CHECK(cal.motor[0].id == 1);
  CHECK(cal.motor[0].homing_offset == -1470);
  CHECK(cal.motor[0].range_min == 758);
  CHECK(cal.motor[0].range_max == 3292);
  CHECK(cal.motor[5].id == 6);
  CHECK(cal.motor[5].range_min == 2031);

  // DEGREES about the range middle: shoulder_pan mid = (758 + 3292) / 2 = 2025.
  CHECK(lerobot_degrees(cal.motor[0], 2025) == doctest::Approx(0.0));
  CHECK(lerobot_degrees(cal.motor[0], 3292) == doctest::Approx(1267.0 * 360.0 / 4095.0));  // 111.38 deg
  CHECK(lerobot_degrees(cal.motor[0], 0) == doctest::Approx(-2025.0 * 360.0 / 4095.0));   // not clamped
  CHECK(lerobot_degrees_to_raw(cal.motor[0], 0.0) == 2025);
  CHECK(lerobot_degrees_to_raw(cal.motor[0], 90.0) == 3048);   // int(1023.75 + 2025)
  CHECK(lerobot_degrees_to_raw(cal.motor[0], -90.0) == 1001);  // int(-1023.75 + 2025) = int(1001.25)
  // wrist_flex: an odd range, mid 2047.5, so 0 deg is int(2047.5) = 2047.
  CHECK(lerobot_degrees(cal.motor[3], 2047) == doctest::Approx(-0.5 * 360.0 / 4095.0));
  CHECK(lerobot_degrees_to_raw(cal.motor[3], 0.0) == 2047);

  // Gripper 0..100 over 2031..3476 (1445 counts), clamped.
  CHECK(lerobot_range_0_100(cal.motor[5], 2031) == doctest::Approx(0.0));
  CHECK(lerobot_range_0_100(cal.motor[5], 3476) == doctest::Approx(100.0));
  CHECK(lerobot_range_0_100(cal.motor[5], 4000) == doctest::Approx(100.0));
  CHECK(lerobot_range_0_100(cal.motor[5], 2753) == doctest::Approx(722.0 / 1445.0 * 100.0));
  CHECK(lerobot_range_0_100_to_raw(cal.motor[5], 50.0) == 2753);  // int(722.5 + 2031)
  CHECK(lerobot_range_0_100_to_raw(cal.motor[5], 150.0) == 3476);

  const std::uint16_t raw[6] = {2025, 2055, 1975, 2048, 2059, 3476};
  double units[6];
  to_lerobot_units(cal, raw, units);
  CHECK(units[0] == doctest::Approx(0.0));
  CHECK(units[1] == doctest::Approx(0.0));  // (835 + 3275) / 2 = 2055
  CHECK(units[2] == doctest::Approx(0.0));  // (857 + 3093) / 2 = 1975
  CHECK(units[3] == doctest::Approx(0.5 * 360.0 / 4095.0));
  CHECK(units[4] == doctest::Approx(0.0));  // (134 + 3984) / 2 = 2059
  CHECK(units[5] == doctest::Approx(100.0));
  std::uint16_t back[6];
  from_lerobot_units(cal, units, back);
  for (int j = 0; j < 6; ++j) CHECK(std::abs(back[j] - raw[j]) <= 1);

  // The board: zero at the middle, commands clamped to the calibrated range.
  const Calibration b = to_board_calibration(cal);
  CHECK(b.ids[2] == 3);
  CHECK(b.joint[0].zero_count == 2025);
  CHECK(b.joint[3].zero_count == 2048);
  CHECK(b.joint[5].range_max == 3476);
  bool clamped = false;
  CHECK(So101Board::rad_to_counts(b.joint[0], 10.0f, &clamped) == 3292);
  CHECK(clamped);
  CHECK(So101Board::rad_to_counts(b.joint[0], 0.0f, &clamped) == 2025);
  CHECK_FALSE(clamped);
  // One LeRobot degree is the board's pi/180 rad to within 4096/4095.
  const float rad = So101Board::counts_to_rad(b.joint[0], 3048);
  CHECK(rad * 180.0 / kPi == doctest::Approx(lerobot_degrees(cal.motor[0], 3048)).epsilon(5e-4));
}

TEST_CASE("malformed calibrations are refused with named errors") {
  LerobotCalibration cal;
  const std::size_t n = read_file(DC_TEST_DATA_DIR "/so101_lerobot_calibration.json", g_text, sizeof g_text);
  REQUIRE(n > 0);
  CHECK(parse("", &cal) == CalibrationError::kSyntax);
  CHECK(parse("[]", &cal) == CalibrationError::kSyntax);
  CHECK(parse("{}", &cal) == CalibrationError::kMissingMotor);
  CHECK(parse("{\"elbow\": {\"id\": 3}}", &cal) == CalibrationError::kUnknownMotor);
  CHECK(parse("{\"gripper\": {\"id\": 6, \"drive_mode\": 0}}", &cal) == CalibrationError::kMissingField);
  CHECK(parse("{\"gripper\": {\"id\": 6.5}}", &cal) == CalibrationError::kSyntax);
  CHECK(std::strcmp(calibration_error_name(CalibrationError::kEmptyRange), "empty_range") == 0);

  // Edits of the example file: each breaks one rule.
  auto edited = [&](const char* from, const char* to) {
    static char buf[8192];
    std::memcpy(buf, g_text, n);
    buf[n] = '\0';
    char* at = std::strstr(buf, from);
    REQUIRE(at != nullptr);
    char tail[8192];
    std::strcpy(tail, at + std::strlen(from));
    std::strcpy(at, to);
    std::strcat(buf, tail);
    return parse(buf, &cal);
  };
  CHECK(edited("\"homing_offset\": -1470", "\"homing_offset\": -2500") == CalibrationError::kBadValue);
  CHECK(edited("\"range_max\": 3292", "\"range_max\": 700") == CalibrationError::kEmptyRange);
  CHECK(edited("\"range_max\": 3292", "\"range_max\": 5000") == CalibrationError::kBadValue);
  CHECK(edited("\"id\": 2,", "\"id\": 1,") == CalibrationError::kDuplicateId);
  CHECK(edited("\"drive_mode\": 0,\n        \"homing_offset\": 1423", "\"drive_mode\": 3,\n        \"homing_offset\": 1423") ==
        CalibrationError::kBadValue);
  CHECK(edited("    }\n}", "    },\n}") == CalibrationError::kSyntax);  // trailing comma is not JSON

  // drive_mode inverts the range modes (LeRobot), not DEGREES.
  LerobotMotor m;
  m.range_min = 1000;
  m.range_max = 3000;
  m.drive_mode = 1;
  CHECK(lerobot_range_0_100(m, 1500) == doctest::Approx(75.0));
  CHECK(lerobot_range_m100_100(m, 1500) == doctest::Approx(50.0));
  CHECK(lerobot_range_m100_100_to_raw(m, 50.0) == 1500);
  CHECK(lerobot_degrees(m, 2000) == doctest::Approx(0.0));
}
