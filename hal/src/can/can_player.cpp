#include "dreamchunk/hal/can/can_player.hpp"

namespace dc {
namespace hal {
namespace can {

namespace {

bool same_name(const char* a, const char* b) {
  std::size_t i = 0;
  for (; a[i] != '\0' && b[i] != '\0'; ++i) {
    if (a[i] != b[i]) return false;
  }
  return a[i] == b[i];
}

}  // namespace

CanLogPlayer::CanLogPlayer(CanBus& bus, const CanLogReader& reader, const CanPlayerConfig& config)
    : bus_(bus), initial_(reader), reader_(reader), config_(config) {
  if (config_.interface == nullptr) config_.interface = "";
  // !(speed > 0) also rejects NaN.
  if ((!config_.fast && !(config_.speed > 0.0)) ||
      (config_.direction != 0 && config_.direction != 'T' && config_.direction != 'R')) {
    config_status_ = Status::kBadArgument;
  }
}

bool CanLogPlayer::selected(const CanLogRecord& r) const {
  if (config_.interface[0] != '\0' && !same_name(config_.interface, r.interface)) return false;
  return config_.direction == 0 || r.direction == config_.direction;
}

bool CanLogPlayer::load_next() {
  for (;;) {
    if (reader_.next(&pending_)) {
      if (counters_.passes == 0) counters_.rejected_lines = reader_.rejected();
      if (!have_first_) {
        have_first_ = true;
        first_log_us_ = pending_.timestamp_us;
      }
      ++counters_.records;
      ++pass_records_;
      if (config_.fast) {
        pending_due_us_ = pass_start_us_;
      } else {
        const std::uint64_t dt = pending_.timestamp_us > first_log_us_ ? pending_.timestamp_us - first_log_us_ : 0;
        const std::uint64_t scaled =
            config_.speed == 1.0 ? dt : static_cast<std::uint64_t>(static_cast<double>(dt) / config_.speed);
        pending_due_us_ = pass_start_us_ + scaled;
      }
      has_pending_ = true;
      return true;
    }
    has_pending_ = false;
    if (counters_.passes == 0) counters_.rejected_lines = reader_.rejected();
    ++counters_.passes;
    if (pass_records_ == 0) return false;  // an empty log: nothing to loop over
    if (config_.loops != 0 && counters_.passes >= config_.loops) return false;
    reader_ = initial_;
    pass_records_ = 0;
    pass_start_us_ = last_due_us_;
  }
}

void CanLogPlayer::play(const CanLogRecord& r, std::uint64_t now_us) {
  if (!selected(r)) {
    ++counters_.skipped;
    return;
  }
  if ((r.frame.flags & kErrorFrame) != 0) {
    ++counters_.skipped_error_frames;
    return;
  }
  CanFrame f = r.frame;
  f.flags = static_cast<std::uint8_t>(f.flags & ~kErrorStateIndicator);
  f.timestamp_us = 0;
  const Status s = bus_.send(f);
  if (s != Status::kOk) {
    ++counters_.send_failures;
    counters_.last_send_status = s;
    return;
  }
  ++counters_.sent;
  if (!config_.fast && now_us > pending_due_us_) {
    const std::uint64_t late = now_us - pending_due_us_;
    counters_.total_lateness_us += late;
    if (late > counters_.max_lateness_us) counters_.max_lateness_us = late;
  }
}

bool CanLogPlayer::poll(std::uint64_t now_us) {
  if (done_) return false;
  if (config_status_ != Status::kOk) {
    done_ = true;
    return false;
  }
  if (!started_) {
    started_ = true;
    start_us_ = now_us;
    pass_start_us_ = now_us;
    if (!load_next()) {
      done_ = true;
      return false;
    }
  }
  std::uint32_t sends = 0;
  while (has_pending_) {
    if (!config_.fast && pending_due_us_ > now_us) return true;
    const bool sends_frame = selected(pending_) && (pending_.frame.flags & kErrorFrame) == 0;
    if (sends_frame && config_.max_sends_per_poll != 0 && sends >= config_.max_sends_per_poll) return true;
    play(pending_, now_us);
    if (sends_frame) ++sends;
    last_due_us_ = pending_due_us_;
    if (!load_next()) break;
  }
  done_ = true;
  return false;
}

}  // namespace can
}  // namespace hal
}  // namespace dc
