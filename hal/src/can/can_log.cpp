#include "dreamchunk/hal/can/can_log.hpp"

#include "can_text.hpp"

namespace dc {
namespace hal {
namespace can {

const char* can_log_error_name(CanLogError e) {
  switch (e) {
    case CanLogError::kOk: return "ok";
    case CanLogError::kEmpty: return "empty";
    case CanLogError::kNoTimestamp: return "no_timestamp";
    case CanLogError::kBadTimestamp: return "bad_timestamp";
    case CanLogError::kNoInterface: return "no_interface";
    case CanLogError::kBadInterface: return "bad_interface";
    case CanLogError::kNoFrame: return "no_frame";
    case CanLogError::kBadId: return "bad_id";
    case CanLogError::kIdOutOfRange: return "id_out_of_range";
    case CanLogError::kNoSeparator: return "no_separator";
    case CanLogError::kBadHex: return "bad_hex";
    case CanLogError::kOddHexDigits: return "odd_hex_digits";
    case CanLogError::kTooMuchData: return "too_much_data";
    case CanLogError::kBadFdLength: return "bad_fd_length";
    case CanLogError::kBadRemote: return "bad_remote";
    case CanLogError::kBadDlcSuffix: return "bad_dlc_suffix";
    case CanLogError::kTrailingGarbage: return "trailing_garbage";
    case CanLogError::kBufferTooSmall: return "buffer_too_small";
    case CanLogError::kBadFrame: return "bad_frame";
  }
  return "unknown_can_log_error";
}

namespace {

bool is_space(char c) { return c == ' ' || c == '\t'; }

// Decimal digits of v, at least min_digits (zero padded), at out; the count.
std::size_t put_decimal(std::uint64_t v, std::size_t min_digits, char* out) {
  char tmp[20];
  std::size_t k = 0;
  do {
    tmp[k++] = static_cast<char>('0' + v % 10u);
    v /= 10u;
  } while (v != 0);
  while (k < min_digits) tmp[k++] = '0';
  for (std::size_t i = 0; i < k; ++i) out[i] = tmp[k - 1 - i];
  return k;
}

}  // namespace

CanLogError format_can_log_line(const CanFrame& f, std::uint64_t timestamp_us, const char* interface, char* out,
                                std::size_t capacity, std::size_t* n) {
  *n = 0;
  const bool error = (f.flags & kErrorFrame) != 0;
  const bool fd = (f.flags & kFd) != 0;
  const bool remote = (f.flags & kRemote) != 0;
  std::size_t if_len = 0;
  while (interface[if_len] != '\0') ++if_len;
  if (if_len == 0 || if_len > kLogMaxInterface) return CanLogError::kBadFrame;
  if (error) {
    if (fd || remote || f.len > kMaxClassicData || f.id > kExtendedIdMask) return CanLogError::kBadFrame;
  } else {
    CanFrame check = f;
    check.flags = static_cast<std::uint8_t>(check.flags & ~kErrorStateIndicator);
    if ((f.flags & kErrorStateIndicator) != 0 && !fd) return CanLogError::kBadFrame;
    if (!frame_sendable(check)) return CanLogError::kBadFrame;
  }
  char line[kLogMaxLine];
  std::size_t p = 0;
  line[p++] = '(';
  p += put_decimal(timestamp_us / 1000000u, 10, line + p);
  line[p++] = '.';
  p += put_decimal(timestamp_us % 1000000u, 6, line + p);
  line[p++] = ')';
  line[p++] = ' ';
  for (std::size_t i = 0; i < if_len; ++i) line[p++] = interface[i];
  line[p++] = ' ';
  if (error) {
    text::put_hex(kLogErrorFlag | f.id, 8, line + p);
    p += 8;
  } else if ((f.flags & kExtendedId) != 0) {
    text::put_hex(f.id, 8, line + p);
    p += 8;
  } else {
    text::put_hex(f.id, 3, line + p);
    p += 3;
  }
  line[p++] = '#';
  if (fd) {
    line[p++] = '#';
    const std::uint32_t fd_flags = ((f.flags & kBitRateSwitch) != 0 ? 1u : 0u) | ((f.flags & kErrorStateIndicator) != 0 ? 2u : 0u);
    line[p++] = text::kHexUpper[fd_flags];
  }
  if (remote) {
    line[p++] = 'R';
    if (f.len > 0) line[p++] = text::kHexUpper[f.len];
  } else {
    for (int i = 0; i < f.len; ++i) {
      text::put_hex(f.data[i], 2, line + p);
      p += 2;
    }
  }
  line[p++] = '\n';
  if (capacity < p + 1) return CanLogError::kBufferTooSmall;
  for (std::size_t i = 0; i < p; ++i) out[i] = line[i];
  out[p] = '\0';
  *n = p;
  return CanLogError::kOk;
}

CanLogError parse_can_log_line(const char* s, std::size_t n, CanLogRecord* record) {
  while (n > 0 && (s[n - 1] == '\n' || s[n - 1] == '\r')) --n;
  std::size_t p = 0;
  while (p < n && is_space(s[p])) ++p;
  if (p == n) return CanLogError::kEmpty;
  CanLogRecord r;
  // (seconds.microseconds)
  if (s[p] != '(') return CanLogError::kNoTimestamp;
  ++p;
  std::uint64_t seconds = 0;
  std::size_t digits = 0;
  while (p < n && s[p] >= '0' && s[p] <= '9') {
    if (++digits > 13) return CanLogError::kBadTimestamp;  // keeps seconds * 1e6 inside 64 bits
    seconds = seconds * 10u + static_cast<std::uint64_t>(s[p] - '0');
    ++p;
  }
  if (digits == 0 || p >= n || s[p] != '.') return CanLogError::kBadTimestamp;
  ++p;
  std::uint64_t micros = 0;
  for (int i = 0; i < 6; ++i, ++p) {
    if (p >= n || s[p] < '0' || s[p] > '9') return CanLogError::kBadTimestamp;
    micros = micros * 10u + static_cast<std::uint64_t>(s[p] - '0');
  }
  if (p >= n || s[p] != ')') return CanLogError::kBadTimestamp;
  ++p;
  r.timestamp_us = seconds * 1000000u + micros;
  // interface
  while (p < n && is_space(s[p])) ++p;
  std::size_t if_len = 0;
  while (p < n && !is_space(s[p])) {
    // A control character (NUL included) is no part of a name: the record's interface is
    // a C string that must read back as the same name.
    if (if_len == kLogMaxInterface || static_cast<unsigned char>(s[p]) < 0x20 || s[p] == 0x7F)
      return CanLogError::kBadInterface;
    r.interface[if_len++] = s[p++];
  }
  if (if_len == 0) return CanLogError::kNoInterface;
  while (p < n && is_space(s[p])) ++p;
  if (p == n) return CanLogError::kNoFrame;
  // id
  const std::size_t id_start = p;
  while (p < n && text::hex_value(s[p]) >= 0) ++p;
  const std::size_t id_digits = p - id_start;
  if (p >= n || s[p] != '#') {
    if ((id_digits == 3 || id_digits == 8) && (p >= n || is_space(s[p]))) return CanLogError::kNoSeparator;
    return CanLogError::kBadId;
  }
  if (id_digits != 3 && id_digits != 8) return CanLogError::kBadId;
  std::uint32_t id = 0;
  text::parse_hex(s + id_start, id_digits, &id);
  CanFrame& f = r.frame;
  if (id_digits == 8) {
    if ((id & kLogErrorFlag) != 0) {
      f.flags |= kErrorFrame;
      id &= kExtendedIdMask;
    } else if (id > kExtendedIdMask) {
      return CanLogError::kIdOutOfRange;
    } else {
      f.flags |= kExtendedId;
    }
  } else if (id > kStandardIdMask) {
    return CanLogError::kIdOutOfRange;
  }
  f.id = id;
  ++p;  // '#'
  const bool error = (f.flags & kErrorFrame) != 0;
  bool fd = false;
  if (p < n && s[p] == '#') {
    ++p;
    const int nibble = p < n ? text::hex_value(s[p]) : -1;
    if (nibble < 0) return CanLogError::kBadHex;
    ++p;
    fd = true;
    if (!error) {
      f.flags |= kFd;
      if ((nibble & 1) != 0) f.flags |= kBitRateSwitch;
      if ((nibble & 2) != 0) f.flags |= kErrorStateIndicator;
    }
  }
  const int max_data = fd && !error ? kMaxFdData : kMaxClassicData;
  if (p < n && (s[p] == 'R' || s[p] == 'r')) {
    if (fd || error) return CanLogError::kBadRemote;
    ++p;
    f.flags |= kRemote;
    if (p < n && !is_space(s[p])) {
      const int len = text::hex_value(s[p]);
      if (len < 0 || len > 8) return CanLogError::kBadRemote;
      f.len = static_cast<std::uint8_t>(len);
      ++p;
    }
  } else {
    int len = 0;
    while (p < n && (s[p] == '.' || text::hex_value(s[p]) >= 0)) {
      if (s[p] == '.') {
        ++p;
        continue;
      }
      if (p + 1 >= n || text::hex_value(s[p + 1]) < 0) {
        const bool ends = p + 1 >= n || is_space(s[p + 1]) || s[p + 1] == '_' || s[p + 1] == '.';
        return ends ? CanLogError::kOddHexDigits : CanLogError::kBadHex;
      }
      if (len == max_data) return CanLogError::kTooMuchData;
      f.data[len++] = static_cast<std::uint8_t>(text::hex_value(s[p]) * 16 + text::hex_value(s[p + 1]));
      p += 2;
    }
    f.len = static_cast<std::uint8_t>(len);
    if (p < n && s[p] == '_') {
      // Raw DLC 9..F of an 8-byte classic frame: CanFrame does not keep it.
      const int dlc = p + 1 < n ? text::hex_value(s[p + 1]) : -1;
      if (fd || error || len != 8 || dlc < 9) return CanLogError::kBadDlcSuffix;
      p += 2;
    }
    if (p < n && !is_space(s[p])) return CanLogError::kBadHex;
    if ((f.flags & kFd) != 0 && fd_len_to_dlc(f.len) == 0xFF) return CanLogError::kBadFdLength;
  }
  // Optional direction, then nothing but blanks.
  while (p < n && is_space(s[p])) ++p;
  if (p < n && (s[p] == 'R' || s[p] == 'T') && (p + 1 == n || is_space(s[p + 1]))) {
    r.direction = s[p];
    ++p;
    while (p < n && is_space(s[p])) ++p;
  }
  if (p != n) return CanLogError::kTrailingGarbage;
  f.timestamp_us = r.timestamp_us;
  *record = r;
  return CanLogError::kOk;
}

bool CanLogReader::next(CanLogRecord* record) {
  while (pos_ < n_) {
    std::size_t end = pos_;
    while (end < n_ && text_[end] != '\n') ++end;
    const char* line = text_ + pos_;
    const std::size_t len = end - pos_;
    pos_ = end < n_ ? end + 1 : end;
    ++lines_;
    const CanLogError e = parse_can_log_line(line, len, record);
    if (e == CanLogError::kOk) {
      ++records_;
      return true;
    }
    if (e == CanLogError::kEmpty) continue;
    ++rejected_;
    ++errors_[static_cast<int>(e)];
    last_rejected_line_ = lines_;
    last_error_ = e;
  }
  return false;
}

}  // namespace can
}  // namespace hal
}  // namespace dc
