#include "faults/rig_parts.hpp"

#include <algorithm>
#include <cstring>

#include "can_emu/can_serve.hpp"
#include "so101/so101_board.hpp"

namespace dc {
namespace sim {

namespace sw = hal::posix::sensor_wire;

// ---- FaultUart

hal::Status FaultUart::write(const std::uint8_t* data, std::size_t n) {
  std::vector<std::uint8_t> bytes(data, data + n);
  if (corrupt_ != nullptr) corrupt_->apply(bytes.data(), n);
  emu_.receive(bytes.data(), n, clock_.t);
  // The driver returns once the bytes are on the wire (10 bit times each).
  clock_.t += (static_cast<std::uint64_t>(n) * 10u * 1000000u + baud_ - 1) / baud_;
  return hal::Status::kOk;
}

hal::Status FaultUart::read(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) {
  *received = 0;
  if (buf_.empty()) {
    std::size_t before = buf_.size();
    emu_.take_due(clock_.t, &buf_);
    if (buf_.empty()) {
      // Wait for the next whole packet if it is complete on the wire within the timeout.
      const std::uint64_t end = emu_.next_packet_end_us();
      if (end != 0 && end <= clock_.t + timeout_us) {
        clock_.t = std::max(clock_.t, end);
        emu_.take_due(clock_.t, &buf_);
      }
    }
    if (buf_.empty()) {
      clock_.t += timeout_us;
      return hal::Status::kTimeout;
    }
    if (corrupt_ != nullptr) corrupt_->apply(buf_.data() + before, buf_.size() - before);
  }
  const std::size_t n = std::min(capacity, buf_.size());
  std::memcpy(data, buf_.data(), n);
  buf_.erase(buf_.begin(), buf_.begin() + static_cast<long>(n));
  *received = n;
  return hal::Status::kOk;
}

void FaultUart::flush_input() {
  buf_.clear();
  emu_.take_due(clock_.t, &buf_);
  buf_.clear();
}

// ---- RigPhysics

void RigPhysics::rebuild(int index, const Sts3215Config& config, bool torque, int goal) {
  plant_.rebuild(index, config, torque, goal);
}

void RigPhysics::set_goal(int index, std::uint16_t counts) {
  plant_.set_goal(index, counts);
  if (index < 0 || index >= 6 || plant_.state() != EpisodeState::kRunning) return;
  goal_[index] = counts;
  written_ |= 1u << index;
  written_tick_ |= 1u << index;
}

void RigPhysics::sample() {
  if (checker_ == nullptr || written_ != 0x3fu) return;  // every goal written in this episode
  for (int i = 0; i < 6; ++i) pending_q_[i] = boards::so101::So101Board::counts_to_rad(cal_.joint[i], goal_[i]);
  pending_ = true;
}

void RigPhysics::goals_synced() {
  const std::uint64_t p = plant_.counters().periods;
  plant_.goals_synced();
  if (plant_.counters().periods != p) sample();
}

void RigPhysics::synced_without_goals() {
  const std::uint64_t p = plant_.counters().periods;
  plant_.synced_without_goals();
  if (plant_.counters().periods != p) sample();
}

void RigPhysics::presents_requested(bool) {
  const bool was_running = plant_.state() == EpisodeState::kRunning;
  const int episode = plant_.episode();
  plant_.presents_requested(first_read_);
  if (first_read_) opened_ = true;
  first_read_ = false;
  if (plant_.state() == EpisodeState::kRunning && (!was_running || episode != last_episode_)) {
    // A new episode runs: the scene was reset.
    last_episode_ = plant_.episode();
    written_ = 0;
    if (checker_ != nullptr) checker_->restart();
  }
}

void RigPhysics::begin_tick() {
  first_read_ = true;
  opened_ = false;
  pending_ = false;
  written_tick_ = 0;
  periods_at_tick_ = plant_.counters().periods;
}

void RigPhysics::end_tick(bool commanded) {
  if (plant_.state() == EpisodeState::kRunning && plant_.counters().periods == periods_at_tick_) {
    // No period ran in this tick: the wire lost the request or the write that ends it. Time
    // goes on with the goals the servos hold.
    if (!opened_) {
      first_read_ = true;
      presents_requested(true);
    }
    synced_without_goals();
    ++forced_;
  }
  if (!pending_ || checker_ == nullptr) return;
  pending_ = false;
  bool lost[6];
  for (int i = 0; i < 6; ++i) lost[i] = commanded && (written_tick_ & (1u << i)) == 0;
  checker_->push(pending_q_, lost);
}

// ---- FakeCanBus

void FakeCanBus::take_events() {
  for (BusEvent e = emu_.take_bus_event(); e != BusEvent::kNone; e = emu_.take_bus_event()) {
    rx_.push_back(Timed{clock_.t * 1000u, bus_event_frame(e)});
    ++error_frames_;
  }
}

hal::Status FakeCanBus::send(const hal::can::CanFrame& f) {
  const std::uint64_t now_ns = clock_.t * 1000u;
  // A controller that is bus-off transmits nothing: the send fails (as slcan refuses it with
  // BEL). The frame still reaches the emulator, which loses it, because in lockstep the
  // frames of a cycle are what moves simulated time on.
  const bool off = emu_.bus_off();
  if (!off) wire_free_ns_ = std::max(wire_free_ns_, now_ns) + frame_ns_;
  replies_.clear();
  emu_.on_host_frame(f, clock_.t, &replies_);
  if (off) {
    take_events();
    ++refused_;
    return hal::Status::kIoError;
  }
  for (const hal::can::CanFrame& r : replies_) {
    wire_free_ns_ += frame_ns_;
    rx_.push_back(Timed{wire_free_ns_, r});
  }
  take_events();
  return hal::Status::kOk;
}

hal::Status FakeCanBus::receive(hal::can::CanFrame* f, std::uint32_t timeout_us) {
  take_events();
  const std::uint64_t limit_ns = (clock_.t + timeout_us) * 1000u;
  if (!rx_.empty() && rx_.front().t_ns <= limit_ns) {
    clock_.t = std::max(clock_.t, (rx_.front().t_ns + 999u) / 1000u);
    *f = rx_.front().f;
    rx_.pop_front();
    return hal::Status::kOk;
  }
  clock_.t += timeout_us;
  return hal::Status::kTimeout;
}

// ---- FrameSensor

hal::Status FrameSensor::read(float* features, int n) {
  if (!have_ || n != frame_.feature_count) return hal::Status::kTimeout;
  for (int i = 0; i < n; ++i) features[i] = frame_.features[i];
  return hal::Status::kOk;
}

void FrameSensor::take(const std::uint8_t* d, std::size_t size) {
  sw::Frame f;
  if (sw::decode_frame(d, size, &f) != sw::DecodeError::kOk || f.type != sw::Type::kFrame) return;
  frame_ = f;
  have_ = true;
}

}  // namespace sim
}  // namespace dc
