// Damiao MIT-mode protocol decoders (hal/src/damiao/damiao_protocol.cpp): the host's
// decode_state_reply and decode_param_reply, the emulated motor's decode_host_frame.
//
// Input: [motor type][send id][receive id: 2][CAN id: 4][len][flags] then data bytes.
// Invariants:
//   - state reply kOk: CAN id = receive id, 8 bytes, D0's low nibble = send id's; every
//     field inside its range; encode_state_reply() of the state gives the same D0, D6,
//     D7 and position / velocity / torque within one count (the truncating packing of
//     SPEC section 7 does not invert its own decoding exactly: about 14 % of the
//     position codes come back one lower);
//   - parameter reply kOk: encode_param_reply() gives the same 8 bytes;
//   - host frame kOk: the mode is the one of the id range; specials, refresh, parameter
//     read / write re-encode (the host encoders) to the same bytes; MIT commands within
//     one count per field; position-velocity and velocity (finite) bit for bit;
//     position-force within one unit of its velocity and current fields;
//   - error frames are never decoded; decoders write nothing unless kOk.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/damiao/damiao_protocol.hpp"
#include "fuzz_util.hpp"

using namespace dc::hal;
using namespace dc::hal::can;
using namespace dc::hal::damiao;
using dc::fuzz::FuzzInput;

namespace {

std::uint32_t be_field(const std::uint8_t* d, int which) {
  // MIT command fields: p (16), v (12), kp (12), kd (12), t (12).
  switch (which) {
    case 0: return (static_cast<std::uint32_t>(d[0]) << 8) | d[1];
    case 1: return (static_cast<std::uint32_t>(d[2]) << 4) | (d[3] >> 4);
    case 2: return (static_cast<std::uint32_t>(d[3] & 0x0F) << 8) | d[4];
    case 3: return (static_cast<std::uint32_t>(d[5]) << 4) | (d[6] >> 4);
    default: return (static_cast<std::uint32_t>(d[6] & 0x0F) << 8) | d[7];
  }
}
std::uint32_t reply_field(const std::uint8_t* d, int which) {
  // State reply fields: p (16), v (12), t (12).
  switch (which) {
    case 0: return (static_cast<std::uint32_t>(d[1]) << 8) | d[2];
    case 1: return (static_cast<std::uint32_t>(d[3]) << 4) | (d[4] >> 4);
    default: return (static_cast<std::uint32_t>(d[4] & 0x0F) << 8) | d[5];
  }
}
bool within_one(std::uint32_t a, std::uint32_t b) { return (a > b ? a - b : b - a) <= 1; }
std::uint16_t le16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }

void check_state(const MotorLimits& lim, std::uint16_t send_id, std::uint16_t receive_id, const CanFrame& f) {
  MotorState s;
  s.motor_id = 0xAB;
  const DamiaoError e = decode_state_reply(lim, send_id, receive_id, f, &s);
  if (e != DamiaoError::kOk) {
    FUZZ_CHECK(s.motor_id == 0xAB);
    FUZZ_CHECK(e == DamiaoError::kUnknownFrame || e == DamiaoError::kWrongId || e == DamiaoError::kBadLength);
    return;
  }
  FUZZ_CHECK((f.flags & (kErrorFrame | kExtendedId | kRemote)) == 0 && f.id == receive_id && f.len == 8);
  FUZZ_CHECK(s.motor_id == (send_id & 0x0F) && s.code < 16);
  FUZZ_CHECK(s.position >= -lim.p_max && s.position <= lim.p_max);
  FUZZ_CHECK(s.velocity >= -lim.v_max && s.velocity <= lim.v_max);
  FUZZ_CHECK(s.torque >= -lim.t_max && s.torque <= lim.t_max);
  if (send_id < 1 || send_id > kMaxMotorId || receive_id > 0x7FF) return;  // the encoder's argument range
  CanFrame g;
  FUZZ_CHECK(encode_state_reply(lim, send_id, receive_id, s, &g) == DamiaoError::kOk);
  FUZZ_CHECK(g.id == f.id && g.len == 8 && g.flags == 0);
  FUZZ_CHECK(g.data[0] == f.data[0] && g.data[6] == f.data[6] && g.data[7] == f.data[7]);
  for (int k = 0; k < 3; ++k) FUZZ_CHECK(within_one(reply_field(g.data, k), reply_field(f.data, k)));
}

void check_param(std::uint16_t send_id, std::uint16_t receive_id, const CanFrame& f) {
  ParamReply r;
  r.rid = 0xEE;
  const DamiaoError e = decode_param_reply(send_id, receive_id, f, &r);
  if (e != DamiaoError::kOk) {
    FUZZ_CHECK(r.rid == 0xEE);
    return;
  }
  FUZZ_CHECK(f.id == receive_id && f.len == 8 && r.motor_id == send_id);
  FUZZ_CHECK(r.command == kCmdParamRead || r.command == kCmdParamWrite);
  if (send_id < 1 || send_id > kMaxMotorId || receive_id > 0x7FF) return;
  CanFrame g;
  FUZZ_CHECK(encode_param_reply(send_id, receive_id, r.command, r.rid, r.value, &g) == DamiaoError::kOk);
  FUZZ_CHECK(g.id == f.id && g.len == 8 && std::memcmp(g.data, f.data, 8) == 0);
}

void check_host(const MotorLimits& lim, std::uint16_t send_id, const CanFrame& f) {
  HostFrame h;
  h.rid = 0xEE;
  const DamiaoError e = decode_host_frame(lim, send_id, f, &h);
  if (e != DamiaoError::kOk) {
    FUZZ_CHECK(h.rid == 0xEE);
    if (send_id < 1 || send_id > kMaxMotorId) FUZZ_CHECK(e == DamiaoError::kBadArgument);
    return;
  }
  FUZZ_CHECK((f.flags & (kErrorFrame | kExtendedId | kRemote)) == 0);
  CanFrame g;
  const std::uint8_t* d = f.data;
  switch (h.kind) {
    case HostFrameKind::kRefresh:
      FUZZ_CHECK(f.id == kManagementId && le16(d) == send_id);
      FUZZ_CHECK(encode_refresh(send_id, &g) == DamiaoError::kOk);
      FUZZ_CHECK(g.id == f.id && std::memcmp(g.data, d, 3) == 0);
      return;
    case HostFrameKind::kParamRead:
      FUZZ_CHECK(encode_param_read(send_id, h.rid, &g) == DamiaoError::kOk);
      FUZZ_CHECK(g.id == f.id && std::memcmp(g.data, d, 4) == 0);
      return;
    case HostFrameKind::kParamWrite: {
      const DamiaoError we = encode_param_write(send_id, h.rid, h.value, &g);
      if (param_type(h.rid) == ParamType::kFloat && !std::isfinite(h.value.as_float())) {
        FUZZ_CHECK(we == DamiaoError::kNonFinite);  // the host never sends it; the motor decodes the bytes
        return;
      }
      FUZZ_CHECK(we == DamiaoError::kOk && g.id == f.id && std::memcmp(g.data, d, 8) == 0);
      return;
    }
    case HostFrameKind::kParamSave:
      FUZZ_CHECK(f.id == kManagementId && d[2] == kCmdParamSave);
      return;
    default: break;
  }
  FUZZ_CHECK(f.id == static_cast<std::uint32_t>(send_id + mode_id_offset(h.mode)));
  switch (h.kind) {
    case HostFrameKind::kSpecial:
      FUZZ_CHECK(encode_special(send_id, h.special, &g, h.mode) == DamiaoError::kOk);
      FUZZ_CHECK(g.id == f.id && g.len == 8 && std::memcmp(g.data, d, 8) == 0);
      return;
    case HostFrameKind::kMit: {
      FUZZ_CHECK(h.mode == ControlMode::kMit && f.len == 8);
      FUZZ_CHECK(encode_mit_command(lim, send_id, h.mit, &g) == DamiaoError::kOk);
      for (int k = 0; k < 5; ++k) FUZZ_CHECK(within_one(be_field(g.data, k), be_field(d, k)));
      return;
    }
    case HostFrameKind::kPositionVelocity:
      FUZZ_CHECK(h.mode == ControlMode::kPositionVelocity);
      if (!std::isfinite(h.position) || !std::isfinite(h.velocity)) return;
      FUZZ_CHECK(encode_position_velocity(send_id, h.position, h.velocity, &g) == DamiaoError::kOk);
      FUZZ_CHECK(g.id == f.id && g.len == 8 && std::memcmp(g.data, d, 8) == 0);
      return;
    case HostFrameKind::kVelocity:
      FUZZ_CHECK(h.mode == ControlMode::kVelocity);
      if (!std::isfinite(h.velocity)) return;
      FUZZ_CHECK(encode_velocity(send_id, h.velocity, &g) == DamiaoError::kOk);
      FUZZ_CHECK(g.id == f.id && g.len == 4 && std::memcmp(g.data, d, 4) == 0);
      return;
    case HostFrameKind::kPositionForce: {
      FUZZ_CHECK(h.mode == ControlMode::kPositionForce);
      FUZZ_CHECK(h.velocity >= 0.0f && h.current_fraction >= 0.0f);
      if (!std::isfinite(h.position) || le16(d + 4) > 10000 || le16(d + 6) > 10000) return;
      FUZZ_CHECK(encode_position_force(send_id, h.position, h.velocity, h.current_fraction, &g) == DamiaoError::kOk);
      FUZZ_CHECK(g.id == f.id && std::memcmp(g.data, d, 4) == 0);
      FUZZ_CHECK(within_one(le16(g.data + 4), le16(d + 4)) && within_one(le16(g.data + 6), le16(d + 6)));
      return;
    }
    default: FUZZ_CHECK(false);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  const MotorLimits& lim = motor_limits(kAllMotorTypes[in.u8() % kMotorTypeCount]);
  const std::uint8_t sid = in.u8();
  // Send ids 1..15 mostly (the nibble in D0), sometimes any 16-bit value.
  const std::uint16_t send_id = (sid & 0x80u) != 0 ? in.u16() : static_cast<std::uint16_t>(sid & 0x0F);
  const std::uint16_t receive_id = static_cast<std::uint16_t>(in.u16() & 0x0FFF);
  const std::uint8_t which = in.u8();
  CanFrame f;
  // The CAN id: the reply id, one of the motor's command ids, the management id, or any.
  switch (which & 3u) {
    case 0: f.id = receive_id; break;
    case 1: f.id = static_cast<std::uint32_t>(send_id + 0x100 * ((which >> 2) & 3u)); break;
    case 2: f.id = kManagementId; break;
    default: f.id = in.u32(); break;
  }
  f.len = in.u8();
  f.flags = (which & 0x10u) != 0 ? in.u8() : 0;
  f.len = static_cast<std::uint8_t>(f.len % (kMaxFdData + 1));
  const std::uint8_t* bytes = nullptr;
  const std::size_t n = in.take(kMaxFdData, &bytes);
  std::memcpy(f.data, bytes, n);
  check_state(lim, send_id, receive_id, f);
  check_param(send_id, receive_id, f);
  check_host(lim, send_id, f);
  return 0;
}
