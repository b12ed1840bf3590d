// slcan (LAWICEL ASCII, SPEC section 7): the protocol of USB-CAN adapters (CANable,
// USBtin, ...) over a serial port, and what slcand attaches to SocketCAN. Both sides:
//   - SlcanBus, the host side: a CanBus over any hal::Uart (PosixSerial on a real
//     adapter or a pty), with a streaming parser that survives garbage, truncated lines
//     and bad hex (each counted by name);
//   - SlcanDevice, the adapter side: parses the host's commands and encodes received
//     frames, so an emulator can *be* an slcan adapter on a pty.
//
// Commands end in CR. The adapter answers CR (OK) or BEL (error); LAWICEL adapters also
// acknowledge a transmitted frame with "z" (standard) / "Z" (extended) + CR.
//   Sn            bit rate: S0..S8 = 10k 20k 50k 100k 125k 250k 500k 800k 1M
//   O / L / C     open / open listen-only / close
//   tIIILDD..     standard data frame (L = 0..8)    TIIIIIIIILDD..  extended
//   rIIIL         standard remote frame             RIIIIIIIIL      extended remote
//   Zn            Z1: received frames carry a 4-hex-digit millisecond timestamp (0..EA5F)
//   F             status flags, reply Fxx (mapped onto CanErrorEvent: see slcan_status_to_event)
//   V / N         version Vhhss / serial number Nxxxx
// CAN FD is not in LAWICEL. Supported here is the common extension of CAN FD adapters
// (CANable 2.0's firmware and others): dIIIL.. / DIIIIIIIIL.. FD frames without bit-rate
// switch, bIIIL.. / BIIIIIIIIL.. with BRS, L the FD DLC 0..F (9..F = 12..64 bytes), and
// Yn for the data bit rate (n in Mbit/s: Y1 Y2 Y4 Y5 Y8). Adapters differ here: an FD
// frame is sent only after open() with a data bit rate; otherwise send() refuses it
// (kBadArgument, counted in send_refused).
// No heap, no exceptions.
#pragma once

#include <cstddef>
#include <cstdint>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_error.hpp"
#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/uart.hpp"

namespace dc {
namespace hal {
namespace can {

// Longest line: "T" + 8 id + 1 DLC + 128 data + 4 timestamp.
constexpr std::size_t kSlcanMaxLine = 142;
constexpr std::uint8_t kSlcanOk = 0x0D;     // CR
constexpr std::uint8_t kSlcanError = 0x07;  // BEL

// The S code of a bit rate (0..8), -1 if slcan has none for it.
int slcan_bitrate_code(std::uint32_t bits_per_second);
std::uint32_t slcan_bitrate_from_code(int code);  // 0 for a code outside 0..8
// The Y code of an FD data bit rate (n Mbit/s: 1, 2, 4, 5, 8), -1 otherwise.
int slcan_data_bitrate_code(std::uint32_t bits_per_second);

// LAWICEL status flags (reply to F).
constexpr std::uint8_t kSlcanStatusRxFifoFull = 0x01;
constexpr std::uint8_t kSlcanStatusTxFifoFull = 0x02;
constexpr std::uint8_t kSlcanStatusErrorWarning = 0x04;
constexpr std::uint8_t kSlcanStatusDataOverrun = 0x08;
constexpr std::uint8_t kSlcanStatusErrorPassive = 0x20;
constexpr std::uint8_t kSlcanStatusArbitrationLost = 0x40;
constexpr std::uint8_t kSlcanStatusBusError = 0x80;
// Status flags -> error event: FIFO full / data overrun -> rx/tx overflow (controller),
// error warning -> rx+tx warning, error passive -> rx+tx passive (the adapter does not say
// which counter), arbitration lost, bus error. LAWICEL has no bus-off flag. Returns false
// (and an empty event) for flags 0.
bool slcan_status_to_event(std::uint8_t flags, CanErrorEvent* event);
// The inverse, for the device side (an emulator's injected faults -> F reply).
std::uint8_t slcan_status_from_event(const CanErrorEvent& event);

// Everything the codecs reject, by name (counters in SlcanCounters::errors).
enum class SlcanError : std::uint8_t {
  kOk = 0,
  kGarbage,          // a byte that is not printable ASCII, CR, LF or BEL (the line is dropped)
  kLineTooLong,      // more than kSlcanMaxLine characters before CR
  kUnknownLine,      // a line that starts with no known command or reply letter
  kBadHex,           // a non-hex character in an id, length, data or timestamp field
  kTruncated,        // the line ends inside the id, length or data
  kBadLength,        // characters after the data that are not a 4-digit timestamp
  kBadDlc,           // classic length above 8
  kBadId,            // standard id above 0x7FF, extended above 0x1FFFFFFF
  kBadBitrate,       // S / Y code the protocol does not have
  kFdNotEnabled,     // FD frame refused (encode: fd not allowed; device: no data bit rate)
  kBufferTooSmall,   // the caller's output buffer
  kBadFrame,         // encode: frame_sendable() is false
};
constexpr int kSlcanErrorCount = 13;
const char* slcan_error_name(SlcanError e);

// One frame as an slcan line, CR included: t/T/r/R, or d/D/b/B when kFd is set (allow_fd
// false: kFdNotEnabled). with_timestamp appends 4 hex digits (device side, Z1).
SlcanError slcan_encode_frame(const CanFrame& frame, bool allow_fd, bool with_timestamp, std::uint16_t timestamp_ms,
                              char* out, std::size_t capacity, std::size_t* n);
// A frame line without its CR. The timestamp is recognised by length (exactly 4 hex
// digits after the data); *has_timestamp says whether there was one.
SlcanError slcan_decode_frame(const char* line, std::size_t n, CanFrame* frame, bool* has_timestamp,
                              std::uint16_t* timestamp_ms);

// Splits a byte stream into lines: CR ends a line, BEL is a reply of its own, LF is
// ignored, other non-printable bytes are garbage (counted; the partial line is dropped,
// so the next line is read cleanly).
class SlcanLineReader {
 public:
  enum class Event : std::uint8_t { kNone, kLine, kBel };
  // kLine: line() / length() hold the line (no CR, NUL-terminated) until the next push.
  Event push(std::uint8_t byte);
  const char* line() const { return line_; }
  std::size_t length() const { return n_; }
  std::uint32_t garbage_bytes() const { return garbage_bytes_; }
  std::uint32_t dropped_lines() const { return dropped_lines_; }   // partial lines lost to garbage or a BEL
  std::uint32_t overlong_lines() const { return overlong_lines_; }
  void reset() { n_ = 0; overflow_ = false; }

 private:
  char line_[kSlcanMaxLine + 1] = {};
  std::size_t n_ = 0;
  bool overflow_ = false;
  bool emitted_ = false;  // line_ holds the last emitted line: start afresh on the next byte
  std::uint32_t garbage_bytes_ = 0;
  std::uint32_t dropped_lines_ = 0;
  std::uint32_t overlong_lines_ = 0;
};

struct SlcanCounters {
  std::uint32_t ok_replies = 0;      // CR
  std::uint32_t error_replies = 0;   // BEL: the adapter refused a command or a frame
  std::uint32_t tx_acks = 0;         // z / Z
  std::uint32_t status_replies = 0;  // Fxx
  std::uint32_t info_replies = 0;    // V / v / N
  std::uint32_t garbage_bytes = 0;
  std::uint32_t errors[kSlcanErrorCount] = {};  // lines rejected, by SlcanError

  std::uint32_t error_count(SlcanError e) const { return errors[static_cast<int>(e)]; }
};

struct SlcanConfig {
  std::uint32_t bitrate = 1000000;     // nominal: one of the S0..S8 rates
  std::uint32_t data_bitrate = 0;      // CAN FD data phase (Yn extension); 0: classic CAN only
  bool timestamps = true;              // Z1
  bool listen_only = false;            // L instead of O
  std::uint32_t reply_timeout_us = 200000;  // per set-up command
};

// Host side. send() does not wait for the adapter: its replies (CR, BEL, z/Z, F..) are
// read and counted by receive(), which is where a controller loop spends its waiting.
class SlcanBus final : public CanBus {
 public:
  SlcanBus(Uart& uart, const Clock& clock) : uart_(uart), clock_(clock) {}

  // Closes the channel (a BEL here is fine: it was closed), sets the bit rates and
  // timestamps, opens. kBadArgument for a rate slcan cannot express, kDeviceFault when the
  // adapter answers BEL, kTimeout when it does not answer.
  Status open(const SlcanConfig& config);
  Status close();
  bool is_open() const { return open_; }
  // Sends F; the reply is read by receive(): non-zero flags come back as a kErrorFrame
  // (slcan_status_to_event encoded with encode_error_frame), and last_status_flags().
  Status request_status();
  std::uint8_t last_status_flags() const { return status_flags_; }
  // The adapter's millisecond timestamp of the last received frame (-1: none). The
  // frame's timestamp_us is the host clock at reception: the adapter's wraps each minute.
  int last_device_timestamp_ms() const { return device_ts_ms_; }

  Status send(const CanFrame& frame) override;
  Status receive(CanFrame* frame, std::uint32_t timeout_us) override;
  // Filters are applied on the host (LAWICEL's acceptance registers are SJA1000-specific).
  Status set_filters(const CanFilter* filters, int n) override;
  bool fd() const override { return open_ && fd_; }
  const char* name() const override { return "slcan"; }

  const CanCounters& counters() const { return counters_; }
  const SlcanCounters& slcan_counters() const { return slcan_; }

  static constexpr int kMaxFilters = 16;

 private:
  enum class Reply : std::uint8_t { kNone, kOk, kError };
  Status command(const char* text, bool tolerate_error, std::uint32_t timeout_us);
  // Reads at most until deadline; handles replies; *frame set when a frame (or an error
  // report) for the caller was parsed. *reply: the last CR / BEL seen.
  Status pump(std::uint64_t deadline_us, CanFrame* frame, bool* got_frame, Reply* reply);
  bool handle_line(const char* line, std::size_t n, CanFrame* frame, Reply* reply);
  void count_reader();

  Uart& uart_;
  const Clock& clock_;
  SlcanLineReader reader_;
  std::uint8_t rx_[256] = {};
  std::size_t rx_pos_ = 0, rx_len_ = 0;
  bool open_ = false;
  bool fd_ = false;
  std::uint8_t status_flags_ = 0;
  int device_ts_ms_ = -1;
  CanFilter filters_[kMaxFilters] = {};
  int n_filters_ = 0;
  std::uint32_t seen_dropped_ = 0, seen_overlong_ = 0;
  CanCounters counters_;
  SlcanCounters slcan_;
};

// Adapter side, for emulators: feed it the host's bytes, write back what it says.
struct SlcanDeviceConfig {
  bool fd_capable = true;    // accepts Yn and d/D/b/B
  bool ack_frames = true;    // z / Z + CR after an accepted frame (LAWICEL); false: CR
  const char* version = "V1013";
  const char* serial = "NDC01";
};

struct SlcanDeviceOutput {
  char reply[16] = {};        // bytes to write back to the host (CR, BEL, z CR, Fxx CR, V.. CR)
  std::size_t reply_len = 0;
  bool has_frame = false;     // the host asked for this frame to be sent on the bus
  CanFrame frame;
};

struct SlcanDeviceCounters {
  std::uint32_t commands = 0;
  std::uint32_t frames_from_host = 0;
  std::uint32_t frames_to_host = 0;
  std::uint32_t refused = 0;  // BEL replies
  std::uint32_t garbage_bytes = 0;
  std::uint32_t errors[kSlcanErrorCount] = {};
  std::uint32_t error_count(SlcanError e) const { return errors[static_cast<int>(e)]; }
};

class SlcanDevice {
 public:
  explicit SlcanDevice(const SlcanDeviceConfig& config = SlcanDeviceConfig{}) : config_(config) {}

  // One byte from the host; true when a command completed (*out filled: write out->reply
  // back, put out->frame on the bus when has_frame). A BEL reply for anything refused:
  // frames while closed or listen-only, FD without a data bit rate, set-up while open.
  bool push(std::uint8_t byte, SlcanDeviceOutput* out);
  // A frame from the bus as the line the host receives (timestamp when Z1: now_ms mod
  // 60000). Refusals: kFdNotEnabled (no Yn yet), kBufferTooSmall, kBadFrame (an error
  // frame: slcan cannot carry one, use raise_status(slcan_status_from_event(event)));
  // nothing is encoded while closed (kOk with *n = 0).
  SlcanError encode_received(const CanFrame& frame, std::uint64_t now_ms, char* out, std::size_t capacity,
                             std::size_t* n);
  // Flags reported (and cleared) by the next F.
  void raise_status(std::uint8_t flags) { status_ |= flags; }

  bool is_open() const { return open_; }
  bool listen_only() const { return listen_only_; }
  bool timestamps() const { return timestamps_; }
  std::uint32_t bitrate() const { return bitrate_; }
  std::uint32_t data_bitrate() const { return data_bitrate_; }
  const SlcanDeviceCounters& counters() const { return counters_; }

 private:
  void handle(const char* line, std::size_t n, SlcanDeviceOutput* out);

  SlcanDeviceConfig config_;
  SlcanLineReader reader_;
  bool open_ = false;
  bool listen_only_ = false;
  bool timestamps_ = false;
  std::uint32_t bitrate_ = 0;
  std::uint32_t data_bitrate_ = 0;
  std::uint8_t status_ = 0;
  std::uint32_t seen_garbage_ = 0;
  SlcanDeviceCounters counters_;
};

}  // namespace can
}  // namespace hal
}  // namespace dc
