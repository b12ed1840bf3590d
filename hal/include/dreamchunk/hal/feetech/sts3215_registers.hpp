// THE Feetech STS3215 register map (the servo's "memory table"), in one constexpr table.
//
// Sources (facts only): SPEC.md section 5 (addresses, sizes, sign-magnitude bits, baud
// table), the Feetech STS memory table as published with Feetech's SDK and LeRobot's
// `feetech/tables.py` (access, EEPROM/RAM split, units). Multi-byte registers are
// little-endian on STS (SCS servos are big-endian). EEPROM registers (address < 40
// here) keep their value over a power cycle and are writable only while the lock
// register (55) is 0; RAM registers are lost at power-off.
#pragma once

#include <cstdint>

namespace dc {
namespace hal {
namespace feetech {

enum class Area : std::uint8_t { kEeprom, kRam };
enum class Access : std::uint8_t { kReadOnly, kReadWrite };

// How the raw bytes code a value: plain unsigned, or sign-magnitude with the sign in
// bit `sign_bit` (the STS firmware's convention, not two's complement).
enum class Encoding : std::uint8_t { kUnsigned, kSignMagnitude };

struct Register {
  const char* name;
  std::uint8_t address;
  std::uint8_t size;  // bytes: 1 or 2
  Area area;
  Access access;
  Encoding encoding;
  std::uint8_t sign_bit;  // only for kSignMagnitude
  const char* unit;
  std::uint16_t factory_default;  // what a new servo reads (the emulator's power-on value)
};

// Addresses, for code that names a register directly.
namespace reg {
constexpr std::uint8_t kFirmwareMajor = 0;
constexpr std::uint8_t kFirmwareMinor = 1;
constexpr std::uint8_t kModelNumber = 3;
constexpr std::uint8_t kId = 5;
constexpr std::uint8_t kBaudRate = 6;
constexpr std::uint8_t kReturnDelay = 7;
constexpr std::uint8_t kResponseStatusLevel = 8;
constexpr std::uint8_t kMinAngleLimit = 9;
constexpr std::uint8_t kMaxAngleLimit = 11;
constexpr std::uint8_t kMaxTemperatureLimit = 13;
constexpr std::uint8_t kMaxVoltageLimit = 14;
constexpr std::uint8_t kMinVoltageLimit = 15;
constexpr std::uint8_t kMaxTorqueLimit = 16;
constexpr std::uint8_t kPhase = 18;
constexpr std::uint8_t kUnloadingCondition = 19;
constexpr std::uint8_t kLedAlarmCondition = 20;
constexpr std::uint8_t kPCoefficient = 21;
constexpr std::uint8_t kDCoefficient = 22;
constexpr std::uint8_t kICoefficient = 23;
constexpr std::uint8_t kMinimumStartupForce = 24;
constexpr std::uint8_t kCwDeadZone = 26;
constexpr std::uint8_t kCcwDeadZone = 27;
constexpr std::uint8_t kProtectionCurrent = 28;
constexpr std::uint8_t kAngularResolution = 30;
constexpr std::uint8_t kHomingOffset = 31;
constexpr std::uint8_t kOperatingMode = 33;
constexpr std::uint8_t kProtectiveTorque = 34;
constexpr std::uint8_t kProtectionTime = 35;
constexpr std::uint8_t kOverloadTorque = 36;
constexpr std::uint8_t kTorqueEnable = 40;
constexpr std::uint8_t kAcceleration = 41;
constexpr std::uint8_t kGoalPosition = 42;
constexpr std::uint8_t kGoalTime = 44;
constexpr std::uint8_t kGoalSpeed = 46;
constexpr std::uint8_t kTorqueLimit = 48;
constexpr std::uint8_t kLock = 55;
constexpr std::uint8_t kPresentPosition = 56;
constexpr std::uint8_t kPresentSpeed = 58;
constexpr std::uint8_t kPresentLoad = 60;
constexpr std::uint8_t kPresentVoltage = 62;
constexpr std::uint8_t kPresentTemperature = 63;
constexpr std::uint8_t kStatus = 65;
constexpr std::uint8_t kMoving = 66;
constexpr std::uint8_t kPresentCurrent = 69;
}  // namespace reg

constexpr std::uint16_t kSts3215ModelNumber = 777;
constexpr std::uint8_t kFirstRamAddress = 40;
constexpr int kRegisterFileSize = 71;  // addresses 0 .. 70

// clang-format off
constexpr Register kSts3215Registers[] = {
  // name                     addr size area           access               encoding                  bit unit                 default
  {"firmware_major",           0,  1, Area::kEeprom, Access::kReadOnly,  Encoding::kUnsigned,       0, "",                   3},
  {"firmware_minor",           1,  1, Area::kEeprom, Access::kReadOnly,  Encoding::kUnsigned,       0, "",                   9},
  {"model_number",             3,  2, Area::kEeprom, Access::kReadOnly,  Encoding::kUnsigned,       0, "",                   kSts3215ModelNumber},
  {"id",                       5,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "",                   1},
  {"baud_rate",                6,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "table index",        0},
  {"return_delay",             7,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "2 us",               250},
  {"response_status_level",    8,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "0 = reply to read/ping only", 1},
  {"min_angle_limit",          9,  2, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "count",              0},
  {"max_angle_limit",         11,  2, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "count",              4095},
  {"max_temperature_limit",   13,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "deg C",              70},
  {"max_voltage_limit",       14,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "0.1 V",              140},
  {"min_voltage_limit",       15,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "0.1 V",              40},
  {"max_torque_limit",        16,  2, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "0.1 %",              1000},
  {"phase",                   18,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "bit field",          12},
  {"unloading_condition",     19,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "error bit mask",     44},
  {"led_alarm_condition",     20,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "error bit mask",     47},
  {"p_coefficient",           21,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "",                   32},
  {"d_coefficient",           22,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "",                   32},
  {"i_coefficient",           23,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "",                   0},
  {"minimum_startup_force",   24,  2, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "0.1 %",              16},
  {"cw_dead_zone",            26,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "count",              1},
  {"ccw_dead_zone",           27,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "count",              1},
  {"protection_current",      28,  2, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "6.5 mA",             500},
  {"angular_resolution",      30,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "",                   1},
  {"homing_offset",           31,  2, Area::kEeprom, Access::kReadWrite, Encoding::kSignMagnitude, 11, "count",              0},
  {"operating_mode",          33,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "0 = position",       0},
  {"protective_torque",       34,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "1 %",                20},
  {"protection_time",         35,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "10 ms",              200},
  {"overload_torque",         36,  1, Area::kEeprom, Access::kReadWrite, Encoding::kUnsigned,       0, "1 %",                80},
  {"torque_enable",           40,  1, Area::kRam,    Access::kReadWrite, Encoding::kUnsigned,       0, "0/1",                0},
  {"acceleration",            41,  1, Area::kRam,    Access::kReadWrite, Encoding::kUnsigned,       0, "100 count/s^2",      0},
  {"goal_position",           42,  2, Area::kRam,    Access::kReadWrite, Encoding::kSignMagnitude, 15, "count",              0},
  {"goal_time",               44,  2, Area::kRam,    Access::kReadWrite, Encoding::kUnsigned,       0, "ms",                 0},
  {"goal_speed",              46,  2, Area::kRam,    Access::kReadWrite, Encoding::kSignMagnitude, 15, "count/s",            0},
  {"torque_limit",            48,  2, Area::kRam,    Access::kReadWrite, Encoding::kUnsigned,       0, "0.1 %",              1000},
  {"lock",                    55,  1, Area::kRam,    Access::kReadWrite, Encoding::kUnsigned,       0, "0 = EEPROM writable", 1},
  {"present_position",        56,  2, Area::kRam,    Access::kReadOnly,  Encoding::kSignMagnitude, 15, "count",              0},
  {"present_speed",           58,  2, Area::kRam,    Access::kReadOnly,  Encoding::kSignMagnitude, 15, "count/s",            0},
  {"present_load",            60,  2, Area::kRam,    Access::kReadOnly,  Encoding::kSignMagnitude, 10, "0.1 %",              0},
  {"present_voltage",         62,  1, Area::kRam,    Access::kReadOnly,  Encoding::kUnsigned,       0, "0.1 V",              120},
  {"present_temperature",     63,  1, Area::kRam,    Access::kReadOnly,  Encoding::kUnsigned,       0, "deg C",              30},
  {"status",                  65,  1, Area::kRam,    Access::kReadOnly,  Encoding::kUnsigned,       0, "error bits",         0},
  {"moving",                  66,  1, Area::kRam,    Access::kReadOnly,  Encoding::kUnsigned,       0, "0/1",                0},
  {"present_current",         69,  2, Area::kRam,    Access::kReadOnly,  Encoding::kSignMagnitude, 15, "6.5 mA",             0},
};
// clang-format on

constexpr int kSts3215RegisterCount = static_cast<int>(sizeof(kSts3215Registers) / sizeof(kSts3215Registers[0]));

// The register that starts at `address`, or nullptr (a gap or the middle of a word).
constexpr const Register* find_register(std::uint8_t address) {
  for (const Register& r : kSts3215Registers)
    if (r.address == address) return &r;
  return nullptr;
}

// The register that covers `address` (start or second byte), or nullptr.
constexpr const Register* register_covering(std::uint8_t address) {
  for (const Register& r : kSts3215Registers)
    if (address >= r.address && address < r.address + r.size) return &r;
  return nullptr;
}

// Baud register (6) values, official Feetech SDK table (SPEC section 5; LeRobot's
// table differs for 5..7).
constexpr std::uint32_t kBaudTable[] = {1000000, 500000, 250000, 128000, 115200, 76800, 57600, 38400};
constexpr int baud_index(std::uint32_t baud) {
  for (int i = 0; i < 8; ++i)
    if (kBaudTable[i] == baud) return i;
  return -1;
}

}  // namespace feetech
}  // namespace hal
}  // namespace dc
