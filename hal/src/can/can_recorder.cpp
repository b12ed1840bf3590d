#include "dreamchunk/hal/can/can_recorder.hpp"

namespace dc {
namespace hal {
namespace can {

RecordingCanBus::RecordingCanBus(CanBus& inner, CanLogSink& sink, const Clock& clock, const RecordingConfig& config)
    : inner_(inner),
      sink_(sink),
      clock_(clock),
      epoch_offset_us_(config.epoch_offset_us),
      frame_timestamps_(config.frame_timestamps),
      mark_direction_(config.mark_direction) {
  std::size_t n = 0;
  if (config.interface != nullptr) {
    while (n <= kLogMaxInterface && config.interface[n] != '\0') ++n;
  }
  interface_valid_ = n > 0 && n <= kLogMaxInterface;
  if (interface_valid_) {
    for (std::size_t i = 0; i < n; ++i) interface_[i] = config.interface[i];
    interface_[n] = '\0';
  }
}

Status RecordingCanBus::send(const CanFrame& frame) {
  const Status s = inner_.send(frame);
  if (s == Status::kOk && recording_) log(frame, clock_.now_us(), 'T');
  return s;
}

Status RecordingCanBus::receive(CanFrame* frame, std::uint32_t timeout_us) {
  const Status s = inner_.receive(frame, timeout_us);
  if (s == Status::kOk && recording_) {
    log(*frame, frame_timestamps_ && frame->timestamp_us != 0 ? frame->timestamp_us : clock_.now_us(), 'R');
  }
  return s;
}

void RecordingCanBus::log(const CanFrame& frame, std::uint64_t clock_us, char direction) {
  if (!interface_valid_) {
    ++counters_.format_failures;
    counters_.last_format_error = CanLogError::kBadFrame;
    return;
  }
  std::uint64_t ts = clock_us;
  if (epoch_offset_us_ >= 0) {
    ts += static_cast<std::uint64_t>(epoch_offset_us_);
  } else {
    const std::uint64_t back = static_cast<std::uint64_t>(-(epoch_offset_us_ + 1)) + 1u;
    ts = ts > back ? ts - back : 0;
  }
  char line[kLogMaxLine + 2];
  std::size_t n = 0;
  const CanLogError e = format_can_log_line(frame, ts, interface_, line, kLogMaxLine, &n);
  if (e != CanLogError::kOk) {
    ++counters_.format_failures;
    counters_.last_format_error = e;
    return;
  }
  if (mark_direction_) {  // "...\n" -> "... T\n"
    line[n - 1] = ' ';
    line[n++] = direction;
    line[n++] = '\n';
    line[n] = '\0';
  }
  if (!sink_.write(line, n)) {
    ++counters_.sink_failures;
    return;
  }
  ++counters_.frames_logged;
  if (direction == 'T') {
    ++counters_.sent_logged;
  } else {
    ++counters_.received_logged;
  }
}

}  // namespace can
}  // namespace hal
}  // namespace dc
