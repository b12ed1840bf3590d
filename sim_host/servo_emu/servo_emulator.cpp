#include "servo_emu/servo_emulator.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <nlohmann/json.hpp>

namespace dc {
namespace sim {

namespace fe = hal::feetech;

namespace {

constexpr std::uint64_t kPhysicsStepUs = 1000;

}  // namespace

ServoEmulator::ServoEmulator(const EmuConfig& config)
    : cfg_(config), own_physics_(new RigidLinks()), physics_(own_physics_.get()), rng_(config.seed) {
  init_servos();
}

ServoEmulator::ServoEmulator(const EmuConfig& config, ServoPhysics* physics)
    : cfg_(config), physics_(physics), rng_(config.seed) {
  init_servos();
}

void ServoEmulator::init_servos() {
  const int n = std::max(1, std::min(cfg_.servos, 250));
  servos_.resize(static_cast<std::size_t>(n) + (cfg_.faults.duplicate_id > 0 ? 1 : 0));
  for (int i = 0; i < n; ++i) init_servo(servos_[static_cast<std::size_t>(i)], i, false);
  if (cfg_.faults.duplicate_id > 0) init_servo(servos_.back(), n, true);
}

std::uint32_t ServoEmulator::byte_us() const { return cfg_.pace && cfg_.baud > 0 ? 10000000u / cfg_.baud : 0u; }

void ServoEmulator::init_servo(Servo& s, int index, bool duplicate, bool place) {
  s = Servo{};
  s.index = index;
  s.duplicate = duplicate;
  for (const fe::Register& r : fe::kSts3215Registers) {
    if (r.size == 1) {
      s.regs[r.address] = static_cast<std::uint8_t>(r.factory_default);
    } else {
      fe::put_u16(s.regs + r.address, r.factory_default);
    }
  }
  const int id = duplicate ? cfg_.faults.duplicate_id : index + 1;
  s.regs[fe::reg::kId] = static_cast<std::uint8_t>(id);
  s.regs[fe::reg::kReturnDelay] = static_cast<std::uint8_t>(std::min<std::uint32_t>(cfg_.return_delay_us / 2, 254));
  const int bi = fe::baud_index(cfg_.baud);
  s.regs[fe::reg::kBaudRate] = static_cast<std::uint8_t>(bi < 0 ? 0 : bi);
  // A calibrated arm: LeRobot's calibration has written the homing offset to EEPROM.
  if (cfg_.have_calibration && !duplicate) {
    for (const auto& m : cfg_.calibration.motor)
      if (m.id == id) fe::put_u16(s.regs + fe::reg::kHomingOffset, fe::encode_sign_magnitude(m.homing_offset, 11));
  }
  std::memcpy(s.saved_eeprom, s.regs, sizeof s.saved_eeprom);
  // Power-on pose: the calibration pose (middle of the range) if the calibration is known,
  // else count 2048; the twin of a duplicate id sits 100 counts away.
  double counts = 2048.0;
  if (cfg_.have_calibration) {
    for (const auto& m : cfg_.calibration.motor)
      if (m.id == id) counts = std::floor((m.range_min + m.range_max) / 2.0);
  }
  if (duplicate) counts += 100.0;
  if (place) physics_->place(index, counts + 0.5);
  rebuild_model(s);
  s.stats.id = id;
}

// The model takes its gains and profile at construction: rebuild it from the registers,
// keeping the link where it is and the goal register's value.
void ServoEmulator::rebuild_model(Servo& s) {
  Sts3215Config c;
  c.p_gain = s.regs[fe::reg::kPCoefficient];
  c.d_gain = s.regs[fe::reg::kDCoefficient];
  c.i_gain = s.regs[fe::reg::kICoefficient];
  c.acceleration = s.regs[fe::reg::kAcceleration];
  c.goal_speed = static_cast<std::uint16_t>(
      std::abs(fe::decode_sign_magnitude(fe::get_u16(s.regs + fe::reg::kGoalSpeed), 15)));
  c.torque_limit = fe::get_u16(s.regs + fe::reg::kTorqueLimit);
  c.min_angle_limit = 0;  // the angle limits are applied in store(), in the register frame
  c.max_angle_limit = 4095;
  int goal = -1;  // the model holds the present position
  if (s.stats.goals_written > 0) {
    goal = std::max(0, fe::decode_sign_magnitude(fe::get_u16(s.regs + fe::reg::kGoalPosition), 15));
    const int lo = fe::get_u16(s.regs + fe::reg::kMinAngleLimit), hi = fe::get_u16(s.regs + fe::reg::kMaxAngleLimit);
    if (lo != 0 || hi != 0) goal = std::max(lo, std::min(hi, goal));
    goal = std::min(goal, 4095);
  }
  physics_->rebuild(s.index, c, s.regs[fe::reg::kTorqueEnable] != 0 && !s.overloaded, goal);
  refresh_present(s);
}

void ServoEmulator::refresh_present(Servo& s) {
  const ServoReadout r = physics_->readout(s.index);
  fe::put_u16(s.regs + fe::reg::kPresentPosition, r.position);
  fe::put_u16(s.regs + fe::reg::kPresentSpeed, fe::encode_sign_magnitude(r.speed, 15));
  const int load = r.load;
  fe::put_u16(s.regs + fe::reg::kPresentLoad, fe::encode_sign_magnitude(load, 10));
  s.regs[fe::reg::kPresentVoltage] = 120;
  s.regs[fe::reg::kPresentTemperature] = static_cast<std::uint8_t>(30 + std::abs(load) / 100);
  s.regs[fe::reg::kMoving] = r.moving ? 1 : 0;
  // Current: the load's duty times the stall current (~2.7 A at 12 V), in 6.5 mA units.
  fe::put_u16(s.regs + fe::reg::kPresentCurrent, fe::encode_sign_magnitude(load * 2700 / 1000 * 10 / 65, 15));
  s.regs[fe::reg::kStatus] = error_bits(s.index);
}

std::uint8_t ServoEmulator::error_bits(int index) const {
  const Servo& s = servos_[static_cast<std::size_t>(index)];
  return s.overloaded ? static_cast<std::uint8_t>(fe::ServoFault::kOverload) : 0;
}

std::uint16_t ServoEmulator::present_position(int index) const {
  return fe::get_u16(servos_[static_cast<std::size_t>(index)].regs + fe::reg::kPresentPosition);
}

const std::uint8_t* ServoEmulator::registers(int index) const { return servos_[static_cast<std::size_t>(index)].regs; }

void ServoEmulator::advance(std::uint64_t t_us) {
  const EmuFaults& f = cfg_.faults;
  while (now_us_ + kPhysicsStepUs <= t_us) {
    now_us_ += kPhysicsStepUs;
    const double t_s = static_cast<double>(now_us_) * 1e-6;
    const double dt = static_cast<double>(kPhysicsStepUs) * 1e-6;
    for (Servo& s : servos_) {
      const int id = s.regs[fe::reg::kId];
      if (!s.duplicate && f.overload_id == id && !s.overloaded && t_s >= f.overload_at_s && s.stats.goals_written > 0) {
        // The protection trips: torque off, the overload bit latches until a power cycle.
        s.overloaded = true;
        physics_->set_torque(s.index, false);
      }
      if (!s.duplicate && f.vanish_id == id && t_s >= f.vanish_at_s) s.vanished = true;
    }
    physics_->step(dt);
  }
  for (Servo& s : servos_) refresh_present(s);
}

void ServoEmulator::power_cycle() {
  ++counters_.power_cycles;
  for (Servo& s : servos_) {
    // The link stays where it is; RAM comes back at its power-on values (torque off, the
    // goal at the present position), EEPROM from what was saved, latched faults cleared.
    std::uint8_t eeprom[fe::kFirstRamAddress];
    std::memcpy(eeprom, s.saved_eeprom, sizeof eeprom);
    EmuServoStats stats = s.stats;
    init_servo(s, s.index, s.duplicate, false);
    std::memcpy(s.regs, eeprom, sizeof eeprom);
    std::memcpy(s.saved_eeprom, eeprom, sizeof eeprom);
    rebuild_model(s);  // goals_written is 0 here: the model holds the present position
    s.stats = stats;
  }
  // A tripped overload does not trip again by itself after the power cycle.
  cfg_.faults.overload_id = 0;
}

bool ServoEmulator::answers(const Servo& s) const { return !s.vanished; }

void ServoEmulator::set_vanished(int id, bool vanished) {
  for (Servo& s : servos_)
    if (!s.duplicate && s.regs[fe::reg::kId] == id) s.vanished = vanished;
}

std::vector<ServoEmulator::Servo*> ServoEmulator::servos_with_id(std::uint8_t id) {
  std::vector<Servo*> v;
  for (Servo& s : servos_)
    if (id == fe::kBroadcastId || s.regs[fe::reg::kId] == id) v.push_back(&s);
  return v;
}

void ServoEmulator::store(Servo& s, std::uint8_t address, const std::uint8_t* data, int n) {
  bool gains_changed = false;
  bool offset_changed = false;
  const int old_offset = fe::decode_sign_magnitude(fe::get_u16(s.regs + fe::reg::kHomingOffset), 11);
  for (int i = 0; i < n; ++i) {
    const int a = address + i;
    if (a >= fe::kRegisterFileSize) break;
    const fe::Register* r = fe::register_covering(static_cast<std::uint8_t>(a));
    if (r == nullptr || r->access == fe::Access::kReadOnly) {
      ++counters_.read_only_writes;
      continue;
    }
    s.regs[a] = data[i];
    if (r->area == fe::Area::kEeprom) {
      if (s.regs[fe::reg::kLock] == 0) {
        s.saved_eeprom[a] = data[i];
      } else {
        ++counters_.locked_eeprom_writes;
      }
    }
    if (r->address == fe::reg::kPCoefficient || r->address == fe::reg::kDCoefficient ||
        r->address == fe::reg::kICoefficient || r->address == fe::reg::kAcceleration ||
        r->address == fe::reg::kGoalSpeed || r->address == fe::reg::kTorqueLimit)
      gains_changed = true;
    if (r->address == fe::reg::kHomingOffset) offset_changed = true;
  }
  const int end = address + n;
  auto touches = [&](int reg_address) { return address <= reg_address && end > reg_address; };

  if (offset_changed) {
    // The frame moves, not the link: the present position jumps by the offset change.
    const int new_offset = fe::decode_sign_magnitude(fe::get_u16(s.regs + fe::reg::kHomingOffset), 11);
    physics_->shift_frame(s.index, new_offset - old_offset);
    gains_changed = true;
  }
  if (gains_changed) rebuild_model(s);
  if (touches(fe::reg::kTorqueEnable)) {
    if (s.overloaded) s.regs[fe::reg::kTorqueEnable] = 0;  // latched until a power cycle
    physics_->set_torque(s.index, s.regs[fe::reg::kTorqueEnable] != 0 && !s.overloaded);
  }
  if (touches(fe::reg::kGoalPosition) || touches(fe::reg::kGoalPosition + 1)) {
    const int goal = fe::decode_sign_magnitude(fe::get_u16(s.regs + fe::reg::kGoalPosition), 15);
    EmuServoStats& st = s.stats;
    ++st.goals_written;
    st.goal_min = std::min(st.goal_min, goal);
    st.goal_max = std::max(st.goal_max, goal);
    const int lo = fe::get_u16(s.regs + fe::reg::kMinAngleLimit);
    const int hi = fe::get_u16(s.regs + fe::reg::kMaxAngleLimit);
    int clamped = goal;
    if (lo != 0 || hi != 0) {  // both 0: multi-turn, no limits
      if (goal < lo || goal > hi) ++st.out_of_limit_goals;
      clamped = std::max(lo, std::min(hi, goal));
    }
    if (cfg_.have_calibration && !s.duplicate) {
      for (const auto& m : cfg_.calibration.motor)
        if (m.id == s.regs[fe::reg::kId] && (goal < m.range_min || goal > m.range_max)) ++st.out_of_calibration_goals;
    }
    physics_->set_goal(s.index, static_cast<std::uint16_t>(std::max(0, std::min(4095, clamped))));
  }
}

void ServoEmulator::reply(const std::vector<Servo*>& group, const std::uint8_t* data, int n, std::uint64_t* t_us) {
  if (group.empty()) return;
  std::vector<std::uint8_t> bytes(fe::packet_size(n));
  std::size_t size = 0;
  Servo& first = *group.front();
  fe::encode_status(first.regs[fe::reg::kId], error_bits(first.index), data, n, bytes.data(), bytes.size(), &size);
  ++first.stats.replies;
  // A second servo with the same id answers at the same time: on the open-drain bus the
  // two byte streams AND together.
  for (std::size_t k = 1; k < group.size(); ++k) {
    Servo& twin = *group[k];
    const std::uint8_t* twin_data = n > 0 && data != nullptr ? twin.regs + (data - first.regs) : nullptr;
    std::vector<std::uint8_t> other(bytes.size());
    std::size_t osize = 0;
    fe::encode_status(twin.regs[fe::reg::kId], error_bits(twin.index), twin_data, n, other.data(), other.size(), &osize);
    bool differ = false;
    for (std::size_t i = 0; i < size; ++i) {
      differ = differ || bytes[i] != other[i];
      bytes[i] &= other[i];
    }
    if (differ) ++counters_.collided_replies;
  }
  const std::uint32_t delay = 2u * first.regs[fe::reg::kReturnDelay];
  std::uint64_t t = std::max(*t_us, wire_free_us_) + (cfg_.pace ? delay : 0);
  if (cfg_.faults.drop_probability > 0.0 && rng_.uniform() < cfg_.faults.drop_probability) {
    ++counters_.dropped_replies;
    return;  // the slot stays silent
  }
  if (cfg_.faults.corrupt_probability > 0.0 && rng_.uniform() < cfg_.faults.corrupt_probability) {
    const std::size_t at = static_cast<std::size_t>(rng_.next() % size);
    bytes[at] = static_cast<std::uint8_t>(bytes[at] ^ (1u << (rng_.next() % 8)));
    ++counters_.corrupted_replies;
  }
  for (std::size_t i = 0; i < size; ++i) {
    t += byte_us();
    out_.push_back(OutByte{t, bytes[i], i + 1 == size});
  }
  counters_.tx_bytes += size;
  ++counters_.replies;
  wire_free_us_ = t;
  *t_us = t;
}

void ServoEmulator::receive(const std::uint8_t* data, std::size_t n, std::uint64_t t_us) {
  advance(t_us);
  for (std::size_t i = 0; i < n; ++i) {
    // The host's bytes occupy the wire one after the other, after anything in flight.
    rx_clock_us_ = std::max({rx_clock_us_, t_us, wire_free_us_}) + byte_us();
    ++counters_.rx_bytes;
    parser_.feed(data[i]);
    while (parser_.next()) handle(parser_.packet(), rx_clock_us_);
  }
  wire_free_us_ = std::max(wire_free_us_, rx_clock_us_);
  const fe::ParserCounters& pc = parser_.counters();
  counters_.bad_checksums = pc.bad_checksums;
  counters_.garbage_bytes = pc.garbage_bytes;
  counters_.bad_lengths = pc.bad_lengths;
}

void ServoEmulator::handle(const fe::Packet& p, std::uint64_t t_us) {
  ++counters_.packets;
  ++counters_.by_instruction[p.code];
  const bool broadcast = p.id == fe::kBroadcastId;
  std::uint64_t t = t_us;
  auto status_level_allows = [](const Servo& s) { return s.regs[fe::reg::kResponseStatusLevel] != 0; };
  auto live = [&](std::vector<Servo*> v) {
    std::vector<Servo*> out;
    for (Servo* s : v) {
      if (answers(*s)) {
        out.push_back(s);
      } else {
        ++counters_.vanished_requests;
      }
    }
    return out;
  };

  switch (static_cast<fe::Instruction>(p.code)) {
    case fe::Instruction::kPing: {
      if (broadcast || p.count != 0) return;  // a broadcast ping would make every servo talk at once
      reply(live(servos_with_id(p.id)), nullptr, 0, &t);
      return;
    }
    case fe::Instruction::kRead: {
      if (broadcast || p.count != 2) return;
      const auto group = live(servos_with_id(p.id));
      if (group.empty()) return;
      const int addr = p.params[0];
      const int len = std::min<int>(p.params[1], fe::kRegisterFileSize - addr);
      if (len <= 0) return;
      reply(group, group.front()->regs + addr, len, &t);
      return;
    }
    case fe::Instruction::kWrite:
    case fe::Instruction::kRegWrite: {
      if (p.count < 2) return;
      const auto group = live(servos_with_id(p.id));
      for (Servo* s : group) {
        if (static_cast<fe::Instruction>(p.code) == fe::Instruction::kWrite) {
          store(*s, p.params[0], p.params + 1, p.count - 1);
        } else {
          s->pending_addr = p.params[0];
          s->pending_len = p.count - 1;
          std::memcpy(s->pending, p.params + 1, static_cast<std::size_t>(p.count - 1));
        }
      }
      if (!broadcast && !group.empty() && status_level_allows(*group.front())) reply(group, nullptr, 0, &t);
      return;
    }
    case fe::Instruction::kAction: {
      const auto group = live(servos_with_id(p.id));
      for (Servo* s : group) {
        if (s->pending_len > 0) store(*s, s->pending_addr, s->pending, s->pending_len);
        s->pending_len = 0;
      }
      if (!broadcast && !group.empty() && status_level_allows(*group.front())) reply(group, nullptr, 0, &t);
      return;
    }
    case fe::Instruction::kReset: {
      if (broadcast) return;
      const auto group = live(servos_with_id(p.id));
      for (Servo* s : group) {
        const std::uint8_t id = s->regs[fe::reg::kId];
        const EmuServoStats stats = s->stats;
        init_servo(*s, s->index, s->duplicate, false);
        s->regs[fe::reg::kId] = id;  // the id survives a factory reset
        s->saved_eeprom[fe::reg::kId] = id;
        s->stats = stats;
        rebuild_model(*s);
      }
      if (!group.empty()) reply(group, nullptr, 0, &t);
      return;
    }
    case fe::Instruction::kSyncWrite: {
      if (!broadcast || p.count < 2) return;
      const int addr = p.params[0], len = p.params[1];
      if (len < 1) return;
      for (int off = 2; off + len + 1 <= p.count; off += len + 1)
        for (Servo* s : live(servos_with_id(p.params[off]))) store(*s, static_cast<std::uint8_t>(addr), p.params + off + 1, len);
      presents_intact_ = true;  // the tick is over: the next read of all servos starts one
      if (addr <= fe::reg::kGoalPosition + 1 && addr + len > fe::reg::kGoalPosition) {
        physics_->goals_synced();  // lockstep: one control period
      } else {
        physics_->synced_without_goals();  // lockstep: a tick without an action, one period
      }
      for (Servo& s : servos_) refresh_present(s);
      return;
    }
    case fe::Instruction::kSyncRead: {
      if (!broadcast || p.count < 3) return;
      const int addr = p.params[0];
      const int len = std::min<int>(p.params[1], fe::kRegisterFileSize - addr);
      if (len <= 0) return;
      const bool presents = addr <= fe::reg::kPresentPosition + 1 && addr + len > fe::reg::kPresentPosition;
      if (presents) {
        // A driver retries only the servos that did not answer: a read of all of them after
        // a read answered in full is the next tick.
        int listed = 0;
        for (int id = 1; id <= cfg_.servos; ++id)
          for (int i = 2; i < p.count; ++i)
            if (p.params[i] == id) {
              ++listed;
              break;
            }
        physics_->presents_requested(listed == cfg_.servos && presents_intact_);  // before any reply byte is queued
        for (Servo& s : servos_) refresh_present(s);
      }
      const std::uint64_t faults_before =
          counters_.dropped_replies + counters_.corrupted_replies + counters_.vanished_requests + counters_.collided_replies;
      int answered = 0, asked = 0;
      // Each listed servo answers in list order, one after the other on the wire.
      for (int i = 2; i < p.count; ++i) {
        const std::uint8_t id = p.params[i];
        if (id == fe::kBroadcastId) continue;
        ++asked;
        const auto group = live(servos_with_id(id));
        if (!group.empty()) {
          reply(group, group.front()->regs + addr, len, &t);
          ++answered;
        }
      }
      if (presents)
        presents_intact_ = answered == asked && counters_.dropped_replies + counters_.corrupted_replies +
                                                        counters_.vanished_requests + counters_.collided_replies ==
                                                    faults_before;
      return;
    }
  }
}

std::uint64_t ServoEmulator::take_due(std::uint64_t t_us, std::vector<std::uint8_t>* bytes) {
  while (!out_.empty() && out_.front().t_us <= t_us) {
    bytes->push_back(out_.front().value);
    out_.pop_front();
  }
  return out_.empty() ? 0 : out_.front().t_us;
}

std::uint64_t ServoEmulator::next_packet_end_us() const {
  for (const OutByte& b : out_)
    if (b.packet_end) return b.t_us;
  return out_.empty() ? 0 : out_.back().t_us;
}

std::vector<EmuServoStats> ServoEmulator::servo_stats() const {
  std::vector<EmuServoStats> v;
  for (const Servo& s : servos_) v.push_back(s.stats);
  return v;
}

std::string ServoEmulator::stats_json() const {
  nlohmann::json j;
  const EmuCounters& c = counters_;
  j["rx_bytes"] = c.rx_bytes;
  j["tx_bytes"] = c.tx_bytes;
  j["packets"] = c.packets;
  j["bad_checksums"] = c.bad_checksums;
  j["garbage_bytes"] = c.garbage_bytes;
  j["replies"] = c.replies;
  j["dropped_replies"] = c.dropped_replies;
  j["corrupted_replies"] = c.corrupted_replies;
  j["collided_replies"] = c.collided_replies;
  j["vanished_requests"] = c.vanished_requests;
  j["locked_eeprom_writes"] = c.locked_eeprom_writes;
  j["read_only_writes"] = c.read_only_writes;
  j["power_cycles"] = c.power_cycles;
  nlohmann::json inst;
  for (int i = 0; i < 256; ++i)
    if (c.by_instruction[i] > 0) inst[fe::instruction_name(static_cast<std::uint8_t>(i))] = c.by_instruction[i];
  j["instructions"] = inst;
  std::uint64_t out_of_calibration = 0, out_of_limit = 0;
  nlohmann::json servos = nlohmann::json::array();
  for (const Servo& s : servos_) {
    nlohmann::json o;
    o["id"] = s.regs[fe::reg::kId];
    o["duplicate"] = s.duplicate;
    o["goals_written"] = s.stats.goals_written;
    o["goal_min"] = s.stats.goals_written > 0 ? s.stats.goal_min : -1;
    o["goal_max"] = s.stats.goal_max;
    o["out_of_limit_goals"] = s.stats.out_of_limit_goals;
    o["out_of_calibration_goals"] = s.stats.out_of_calibration_goals;
    o["present_position"] = fe::get_u16(s.regs + fe::reg::kPresentPosition);
    o["min_angle_limit"] = fe::get_u16(s.regs + fe::reg::kMinAngleLimit);
    o["max_angle_limit"] = fe::get_u16(s.regs + fe::reg::kMaxAngleLimit);
    o["homing_offset"] = fe::decode_sign_magnitude(fe::get_u16(s.regs + fe::reg::kHomingOffset), 11);
    o["torque_enable"] = s.regs[fe::reg::kTorqueEnable];
    o["overloaded"] = s.overloaded;
    o["vanished"] = s.vanished;
    o["replies"] = s.stats.replies;
    out_of_calibration += s.stats.out_of_calibration_goals;
    out_of_limit += s.stats.out_of_limit_goals;
    servos.push_back(o);
  }
  j["servos"] = servos;
  j["out_of_calibration_goals"] = out_of_calibration;
  j["out_of_limit_goals"] = out_of_limit;
  return j.dump();
}

}  // namespace sim
}  // namespace dc
