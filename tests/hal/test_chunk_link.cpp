// The compact chunk link on every preset: SHA-256 / HMAC vectors, the replay window,
// round trips through fragmentation (MTU 64 / 256 / 1200, datagram and stream), a
// generated set of forged, replayed, truncated and corrupted frames (each rejected and
// counted under its own name, a valid message accepted after them), and the client's
// reply validation (shape, NaN, range, stale cycle, server errors).
#include <doctest/doctest.h>

#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <limits>

#include "chunk_link_fakes.hpp"
#include "dreamchunk/hal/link/chunk_link.hpp"
#include "dreamchunk/hal/link/sha256.hpp"

using namespace dc::hal::link;
using dc::hal::PolicyRequest;
using dc::hal::PolicyStatus;
using dc::test::ManualClock;
using dc::test::MemPipe;
using dc::test::MemTransport;

namespace {

void hex_to_bytes(const char* hex, std::uint8_t* out) {
  auto nib = [](char c) { return c <= '9' ? c - '0' : c - 'a' + 10; };
  for (std::size_t i = 0; hex[2 * i] != '\0'; ++i) out[i] = static_cast<std::uint8_t>(nib(hex[2 * i]) * 16 + nib(hex[2 * i + 1]));
}

bool digest_is(const std::uint8_t* digest, const char* hex, std::size_t n = kSha256DigestSize) {
  std::uint8_t want[kSha256DigestSize];
  hex_to_bytes(hex, want);
  return std::memcmp(digest, want, n) == 0;
}

const std::uint8_t* bytes(const char* s) { return reinterpret_cast<const std::uint8_t*>(s); }

struct Rng {
  std::uint32_t s = 0x9E3779B9u;
  std::uint32_t next() {
    s ^= s << 13;
    s ^= s >> 17;
    s ^= s << 5;
    return s;
  }
  std::uint32_t below(std::uint32_t n) { return next() % n; }
};

const std::uint8_t kKeyBytes[32] = {0x4b, 0x65, 0x79, 0x21, 0x10, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77,
                                    0x88, 0x99, 0xaa, 0xbb, 0xcc, 0xdd, 0xee, 0xff, 0x01, 0x02, 0x03,
                                    0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0a, 0x0b, 0x0c, 0x0d};
const std::uint8_t kOtherKeyBytes[32] = {0x4b, 0x65, 0x79, 0x21, 0x10, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77,
                                         0x88, 0x99, 0xaa, 0xbb, 0xcc, 0xdd, 0xee, 0xff, 0x01, 0x02, 0x03,
                                         0x04, 0x05, 0x06, 0x07, 0x08, 0x09, 0x0a, 0x0b, 0x0c, 0x0e};
const LinkKey kKey{7, kKeyBytes, sizeof kKeyBytes};
const LinkKey kWrongKeySameId{7, kOtherKeyBytes, sizeof kOtherKeyBytes};
const LinkKey kOtherKeyId{9, kKeyBytes, sizeof kKeyBytes};

// Every rejection counter must match: "counted under its own name".
void check_rejections(const LinkCounters& got, const LinkCounters& want) {
  for (int i = 1; i < kLinkErrorCount; ++i) {
    const LinkError e = static_cast<LinkError>(i);
    INFO("counter ", link_error_name(e));
    CHECK(got.of(e) == want.of(e));
  }
  CHECK(got.garbage_bytes == want.garbage_bytes);
}

std::size_t frame_count(const MemPipe& p) { return p.frames_in; }
const std::uint8_t* frame_at(const MemPipe& p, std::size_t i, std::size_t* size) {
  std::size_t off = 0;
  for (std::size_t k = 0; k < i; ++k) off += p.lengths[k];
  *size = p.lengths[i];
  return p.bytes + off;
}

// A capture-only transport for the sender side of the frame tests.
struct Capture {
  MemPipe pipe;
  ManualClock clock;
  MemTransport transport{pipe, pipe, false, clock};
};

}  // namespace

// ---- SHA-256 / HMAC ----------------------------------------------------------------------

TEST_CASE("sha256: FIPS 180-4 / NIST example vectors") {
  std::uint8_t d[kSha256DigestSize];
  sha256(bytes("abc"), 3, d);
  CHECK(digest_is(d, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"));
  sha256(bytes(""), 0, d);
  CHECK(digest_is(d, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"));
  const char* m448 = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
  sha256(bytes(m448), std::strlen(m448), d);
  CHECK(digest_is(d, "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"));
  const char* m896 =
      "abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklmnoijklmnopjklmnopqklmnopqrlmnopqrsmnopqrstnopqrstu";
  sha256(bytes(m896), std::strlen(m896), d);
  CHECK(digest_is(d, "cf5b16a778af8380036ce59e7b0492370b249b11e8f07a51afac45037afee9d1"));
  // One million 'a' in uneven pieces (exercises the partial-block path).
  Sha256 h;
  std::uint8_t a[1000];
  std::memset(a, 'a', sizeof a);
  std::size_t done = 0;
  for (std::size_t piece = 1; done < 1000000; piece = piece % 997 + 1) {
    const std::size_t n = 1000000 - done < piece ? 1000000 - done : piece;
    h.update(a, n);
    done += n;
  }
  h.finish(d);
  CHECK(digest_is(d, "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0"));
}

TEST_CASE("sha256: every split of a message hashes alike") {
  std::uint8_t msg[200];
  for (int i = 0; i < 200; ++i) msg[i] = static_cast<std::uint8_t>(i * 7 + 3);
  for (std::size_t len = 0; len <= 200; len += 1) {
    std::uint8_t one[kSha256DigestSize], two[kSha256DigestSize];
    sha256(msg, len, one);
    Sha256 h;
    h.update(msg, len / 3);
    h.update(msg + len / 3, len - len / 3);
    h.finish(two);
    REQUIRE(std::memcmp(one, two, sizeof one) == 0);
  }
}

TEST_CASE("hmac-sha256: RFC 4231 test cases 1-7") {
  std::uint8_t tag[kSha256DigestSize];
  std::uint8_t key[131];
  std::uint8_t data[50];

  std::memset(key, 0x0b, 20);
  hmac_sha256(key, 20, bytes("Hi There"), 8, tag);
  CHECK(digest_is(tag, "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7"));

  hmac_sha256(bytes("Jefe"), 4, bytes("what do ya want for nothing?"), 28, tag);
  CHECK(digest_is(tag, "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"));

  std::memset(key, 0xaa, 20);
  std::memset(data, 0xdd, 50);
  hmac_sha256(key, 20, data, 50, tag);
  CHECK(digest_is(tag, "773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe"));

  for (int i = 0; i < 25; ++i) key[i] = static_cast<std::uint8_t>(i + 1);
  std::memset(data, 0xcd, 50);
  hmac_sha256(key, 25, data, 50, tag);
  CHECK(digest_is(tag, "82558a389a443c0ea4cc819899f2083a85f0faa3e578f8077a2e3ff46729665b"));

  // Case 5: the tag truncated to 128 bits, as the link does.
  std::memset(key, 0x0c, 20);
  hmac_sha256(key, 20, bytes("Test With Truncation"), 20, tag);
  CHECK(digest_is(tag, "a3b6167473100ee06e0c796c2955552b", 16));

  std::memset(key, 0xaa, 131);
  const char* t6 = "Test Using Larger Than Block-Size Key - Hash Key First";
  hmac_sha256(key, 131, bytes(t6), std::strlen(t6), tag);
  CHECK(digest_is(tag, "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54"));
  const char* t7 =
      "This is a test using a larger than block-size key and a larger than block-size data. The key needs to be "
      "hashed before being used by the HMAC algorithm.";
  HmacSha256 mac(key, 131);
  mac.update(bytes(t7), 10);
  mac.update(bytes(t7) + 10, std::strlen(t7) - 10);
  mac.finish(tag);
  CHECK(digest_is(tag, "9b09ffa71b942fcb27635fbcd5b0e944bfdc63644f0713938a7f51535c3a35e2"));
  // finish() begins the next MAC with the same key.
  mac.update(bytes(t6), std::strlen(t6));
  mac.finish(tag);
  CHECK(digest_is(tag, "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54"));
}

// ---- replay window, names ------------------------------------------------------------------

TEST_CASE("replay window: 64 frames back, duplicates and older frames rejected") {
  ReplayWindow w;
  CHECK(w.check(0) == LinkError::kStaleSequence);
  CHECK(w.check(1) == LinkError::kOk);
  w.accept(1);
  CHECK(w.check(1) == LinkError::kReplayed);
  w.accept(100);
  CHECK(w.check(36) == LinkError::kStaleSequence);  // 100 - 36 = 64: outside
  CHECK(w.check(37) == LinkError::kOk);             // inside, never seen: late but fine
  w.accept(37);
  CHECK(w.check(37) == LinkError::kReplayed);
  CHECK(w.check(100) == LinkError::kReplayed);
  w.accept(101);
  CHECK(w.check(37) == LinkError::kStaleSequence);
  CHECK(w.check(100) == LinkError::kReplayed);
  w.accept(1000);  // a jump past the window clears it
  CHECK(w.check(999) == LinkError::kOk);
  CHECK(w.check(1000) == LinkError::kReplayed);
}

TEST_CASE("every link error has its own name") {
  for (int i = 0; i < kLinkErrorCount; ++i) {
    const char* a = link_error_name(static_cast<LinkError>(i));
    CHECK(std::strcmp(a, "?") != 0);
    for (int j = 0; j < i; ++j) CHECK(std::strcmp(a, link_error_name(static_cast<LinkError>(j))) != 0);
  }
  LinkCounters c;
  for (int i = 1; i < kLinkErrorCount; ++i) c.count(static_cast<LinkError>(i));
  CHECK(c.rejected() == static_cast<std::uint32_t>(kLinkErrorCount - 1));
  CHECK(c.slot(LinkError::kOk) == nullptr);
}

// ---- frames: the generated attack set ------------------------------------------------------

namespace {

struct FrameRig {
  std::uint8_t message[20000];
  std::uint8_t rx_frame[2 * kMtuUdp];
  std::uint8_t tx_frame[kMtuUdp];
  std::uint8_t other_frame[kMtuUdp];
  std::uint8_t work[2 * kMtuUdp];
  std::uint8_t payload[4096];
};
FrameRig g_rig;
Capture g_capture;

// Sends one message from `sender` into the capture and returns the number of frames.
std::size_t capture(LinkSender& sender, std::size_t payload_size, Rng& rng) {
  g_capture.pipe.clear();
  for (std::size_t i = 0; i < payload_size; ++i) g_rig.payload[i] = static_cast<std::uint8_t>(rng.next());
  REQUIRE(sender.send(MessageType::kChunkReply, g_rig.payload, payload_size, g_capture.transport, nullptr) ==
          LinkError::kOk);
  return frame_count(g_capture.pipe);
}

// Feeds the captured frames as datagrams; returns the messages completed.
int deliver(LinkReceiver& rx, std::uint64_t now = 0) {
  int done = 0;
  for (std::size_t i = 0; i < frame_count(g_capture.pipe); ++i) {
    std::size_t n = 0;
    const std::uint8_t* f = frame_at(g_capture.pipe, i, &n);
    if (rx.on_datagram(f, n, now)) ++done;
  }
  return done;
}

// A valid message still goes through, with the payload that was sent.
void expect_valid_accepted(LinkSender& sender, LinkReceiver& rx, Rng& rng, std::size_t size = 300) {
  capture(sender, size, rng);
  REQUIRE(deliver(rx) == 1);
  CHECK(rx.message().size == size);
  CHECK(std::memcmp(rx.message().payload, g_rig.payload, size) == 0);
}

}  // namespace

TEST_CASE("datagram: generated forged, replayed, truncated, corrupted frames are all rejected and named") {
  Rng rng;
  LinkCounters counters;
  LinkReceiver rx(kKey, {g_rig.message, sizeof g_rig.message}, {g_rig.rx_frame, 2 * kMtuUart}, &counters);
  REQUIRE(rx.valid());
  LinkSender good(kKey, kMtuUart, {g_rig.tx_frame, sizeof g_rig.tx_frame});
  REQUIRE(good.valid());
  LinkCounters want;

  expect_valid_accepted(good, rx, rng);

  SUBCASE("forged: wrong key with the right id, and an unknown key id") {
    LinkSender wrong(kWrongKeySameId, kMtuUart, {g_rig.other_frame, sizeof g_rig.other_frame}, 1000);
    LinkSender other_id(kOtherKeyId, kMtuUart, {g_rig.other_frame, sizeof g_rig.other_frame}, 1000);
    for (int m = 0; m < 150; ++m) {
      LinkSender& s = m % 3 == 2 ? other_id : wrong;
      const std::size_t frames = capture(s, 1 + rng.below(900), rng);
      CHECK(deliver(rx) == 0);
      (m % 3 == 2 ? want.unknown_key : want.mac_mismatch) += static_cast<std::uint32_t>(frames);
    }
    check_rejections(counters, want);
    expect_valid_accepted(good, rx, rng);
  }

  SUBCASE("forged: every single bit of the MAC flipped") {
    capture(good, 150, rng);
    std::size_t n = 0;
    const std::uint8_t* f = frame_at(g_capture.pipe, 0, &n);
    for (std::size_t bit = 0; bit < 8 * kMacSize; ++bit) {
      std::memcpy(g_rig.work, f, n);
      g_rig.work[n - kMacSize + bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
      CHECK_FALSE(rx.on_datagram(g_rig.work, n, 0));
      ++want.mac_mismatch;
    }
    check_rejections(counters, want);
    // The forgeries did not move the window: the genuine frame is still accepted.
    CHECK(rx.on_datagram(f, n, 0));
    expect_valid_accepted(good, rx, rng);
  }

  SUBCASE("replayed: exact resends, and authentic frames older than the window") {
    static std::uint8_t saved[50][kMtuUart];
    static std::size_t saved_size[50];
    for (int m = 0; m < 50; ++m) {
      capture(good, 1 + rng.below(200), rng);
      const std::uint8_t* f = frame_at(g_capture.pipe, 0, &saved_size[m]);
      std::memcpy(saved[m], f, saved_size[m]);
      REQUIRE(deliver(rx) == 1);
    }
    for (int m = 0; m < 50; ++m) {
      CHECK_FALSE(rx.on_datagram(saved[m], saved_size[m], 0));
      ++want.replayed;  // the newest 50 frames are all inside the window
    }
    for (int m = 0; m < 100; ++m) expect_valid_accepted(good, rx, rng, 20);  // window top now > 150
    // A second authentic sender that restarted its numbering: far behind the window.
    LinkSender restarted(kKey, kMtuUart, {g_rig.other_frame, sizeof g_rig.other_frame}, 1);
    for (int m = 0; m < 60; ++m) {
      const std::size_t frames = capture(restarted, 1 + rng.below(200), rng);
      CHECK(deliver(rx) == 0);
      want.stale_sequence += static_cast<std::uint32_t>(frames);
    }
    // and the saved ones are now older than the window, too
    for (int m = 0; m < 50; ++m) {
      CHECK_FALSE(rx.on_datagram(saved[m], saved_size[m], 0));
      ++want.stale_sequence;
    }
    check_rejections(counters, want);
    expect_valid_accepted(good, rx, rng);
  }

  SUBCASE("truncated: every length of a frame") {
    for (std::size_t size : {std::size_t{1}, std::size_t{100}, std::size_t{212}}) {
      capture(good, size, rng);
      std::size_t n = 0;
      const std::uint8_t* f = frame_at(g_capture.pipe, 0, &n);
      for (std::size_t len = 0; len < n; ++len) {
        CHECK_FALSE(rx.on_datagram(f, len, 0));
        ++want.truncated;
      }
      check_rejections(counters, want);
      CHECK(rx.on_datagram(f, n, 0));
      // one byte too many
      std::memcpy(g_rig.work, f, n);
      g_rig.work[n] = 0;
      CHECK_FALSE(rx.on_datagram(g_rig.work, n + 1, 0));
      ++want.bad_length;
    }
    check_rejections(counters, want);
    expect_valid_accepted(good, rx, rng);
  }

  SUBCASE("garbage datagrams") {
    for (int m = 0; m < 200; ++m) {
      const std::size_t n = 1 + rng.below(400);
      for (std::size_t i = 0; i < n; ++i) g_rig.work[i] = static_cast<std::uint8_t>(rng.next());
      if (g_rig.work[0] == kSync0) g_rig.work[0] = 0;
      CHECK_FALSE(rx.on_datagram(g_rig.work, n, 0));
      ++want.bad_magic;
    }
    CHECK_FALSE(rx.on_datagram(g_rig.work, 0, 0));
    ++want.truncated;
    check_rejections(counters, want);
    expect_valid_accepted(good, rx, rng);
  }

  SUBCASE("fragments: out of order, abandoned by a new message, timed out, malformed") {
    // 4 fragments of 212 bytes at MTU 256.
    capture(good, 3 * 212 + 50, rng);
    REQUIRE(frame_count(g_capture.pipe) == 4);
    std::size_t n[4];
    const std::uint8_t* f[4];
    for (std::size_t i = 0; i < 4; ++i) f[i] = frame_at(g_capture.pipe, i, &n[i]);
    CHECK_FALSE(rx.on_datagram(f[0], n[0], 0));
    CHECK_FALSE(rx.on_datagram(f[2], n[2], 0));  // gap: the half message goes
    ++want.reassembly_dropped;
    ++want.bad_fragment;
    CHECK_FALSE(rx.on_datagram(f[1], n[1], 0));  // no message in progress any more
    CHECK_FALSE(rx.on_datagram(f[3], n[3], 0));
    want.bad_fragment += 2;
    check_rejections(counters, want);

    // A new message drops a half-assembled one.
    capture(good, 3 * 212 + 50, rng);
    for (std::size_t i = 0; i < 4; ++i) f[i] = frame_at(g_capture.pipe, i, &n[i]);
    static std::uint8_t held[4][kMtuUart];
    for (std::size_t i = 0; i < 4; ++i) std::memcpy(held[i], f[i], n[i]);
    CHECK_FALSE(rx.on_datagram(held[0], n[0], 0));
    CHECK_FALSE(rx.on_datagram(held[1], n[1], 0));
    expect_valid_accepted(good, rx, rng, 40);
    ++want.reassembly_dropped;
    CHECK_FALSE(rx.on_datagram(held[2], n[2], 0));
    CHECK_FALSE(rx.on_datagram(held[3], n[3], 0));
    want.bad_fragment += 2;
    check_rejections(counters, want);

    // The reassembly timeout.
    rx.set_reassembly_timeout_us(1000);
    capture(good, 3 * 212 + 50, rng);
    for (std::size_t i = 0; i < 4; ++i) f[i] = frame_at(g_capture.pipe, i, &n[i]);
    CHECK_FALSE(rx.on_datagram(f[0], n[0], 10000));
    CHECK_FALSE(rx.on_datagram(f[1], n[1], 10500));  // in time
    CHECK_FALSE(rx.on_datagram(f[2], n[2], 11001));  // too late: dropped, then no message
    ++want.reassembly_dropped;
    ++want.bad_fragment;
    CHECK_FALSE(rx.on_datagram(f[3], n[3], 11002));
    ++want.bad_fragment;
    check_rejections(counters, want);

    // Authentic frames with impossible fragment fields, an unknown type, a message too
    // large for the buffer.
    FrameHeader h;
    h.type = static_cast<std::uint8_t>(MessageType::kChunkReply);
    h.key_id = kKey.id;
    h.payload_length = 100;
    std::size_t size = 0;
    auto send_crafted = [&](FrameHeader hh) {
      hh.sequence = rx.window().top() + 1;
      REQUIRE(good.encode_frame(hh, g_rig.payload, g_rig.work, sizeof g_rig.work, &size) == LinkError::kOk);
      return rx.on_datagram(g_rig.work, size, 20000);
    };
    FrameHeader bad = h;
    bad.fragment_index = 3;
    bad.fragment_count = 3;
    CHECK_FALSE(send_crafted(bad));
    bad.fragment_index = 0;
    bad.fragment_count = 0;
    CHECK_FALSE(send_crafted(bad));
    bad.fragment_count = 2;
    bad.payload_length = 0;
    CHECK_FALSE(send_crafted(bad));
    want.bad_fragment += 3;
    bad = h;
    bad.type = 9;
    CHECK_FALSE(send_crafted(bad));
    ++want.bad_message;
    bad = h;
    bad.fragment_count = 60000;
    CHECK_FALSE(send_crafted(bad));
    ++want.bad_length;
    bad = h;
    bad.fragment_count = 3;
    CHECK_FALSE(send_crafted(bad));  // fragment 0 of 3 with a 100-byte stride ...
    bad.fragment_index = 1;
    bad.payload_length = 99;
    CHECK_FALSE(send_crafted(bad));  // ... then a middle fragment of another size
    ++want.bad_fragment;
    ++want.reassembly_dropped;
    check_rejections(counters, want);
    // The crafted frames moved the window past the sender's numbering: a sender that
    // continues above it is accepted.
    LinkSender after(kKey, kMtuUart, {g_rig.other_frame, sizeof g_rig.other_frame}, rx.window().top() + 1);
    expect_valid_accepted(after, rx, rng);
  }

  CHECK(counters.messages_accepted >= 2);
}

// Every single-bit flip of a whole frame, at each MTU: the counter each region maps to.
TEST_CASE("datagram: every single-bit flip of a frame is rejected under the name of what it broke") {
  for (std::size_t mtu : {kMtuCanFd, kMtuUart, kMtuUdp}) {
    CAPTURE(mtu);
    Rng rng;
    LinkCounters counters;
    LinkReceiver rx(kKey, {g_rig.message, sizeof g_rig.message}, {g_rig.rx_frame, mtu}, &counters);
    LinkSender good(kKey, mtu, {g_rig.tx_frame, sizeof g_rig.tx_frame});
    LinkCounters want;
    capture(good, mtu - kFrameOverhead, rng);  // one full frame
    std::size_t n = 0;
    const std::uint8_t* f = frame_at(g_capture.pipe, 0, &n);
    REQUIRE(n == mtu);
    const std::size_t payload = mtu - kFrameOverhead;
    for (std::size_t bit = 0; bit < 8 * n; ++bit) {
      const std::size_t byte = bit / 8;
      std::memcpy(g_rig.work, f, n);
      g_rig.work[byte] ^= static_cast<std::uint8_t>(1u << (bit % 8));
      REQUIRE_FALSE(rx.on_datagram(g_rig.work, n, 0));
      if (byte < 2) {
        ++want.bad_magic;
      } else if (byte == 2 || byte == 4) {
        ++want.bad_version;
      } else if (byte == 6 || byte == 7) {
        const std::size_t claimed = g_rig.work[6] | (g_rig.work[7] << 8);
        if (claimed > mtu - kFrameOverhead || claimed < payload) {
          ++want.bad_length;
        } else {
          ++want.truncated;
        }
      } else if (byte < n - kMacSize) {
        ++want.crc_mismatch;
      } else {
        ++want.mac_mismatch;
      }
    }
    check_rejections(counters, want);
    CHECK(counters.frames_accepted == 0);
    CHECK(rx.on_datagram(f, n, 0));
    CHECK(counters.messages_accepted == 1);
  }
}

// ---- stream mode ---------------------------------------------------------------------------

namespace {

// Feeds bytes into a stream receiver; abandons a cut candidate when the bytes run out
// (what receive_message does after a silent gap). Returns the messages completed and
// the message id of the last one.
int stream_feed(LinkReceiver& rx, const std::uint8_t* data, std::size_t n, std::uint32_t* last_id) {
  int done = 0;
  while (n > 0) {
    const std::size_t k = rx.feed_stream(data, n);
    data += k;
    n -= k;
    while (rx.poll_stream(0)) {
      ++done;
      *last_id = rx.message().message_id;
    }
  }
  while (rx.stream_pending()) {
    rx.abandon_stream_candidate();
    while (rx.poll_stream(0)) {
      ++done;
      *last_id = rx.message().message_id;
    }
  }
  return done;
}

}  // namespace

TEST_CASE("stream: resynchronises after garbage, every bit flip and every truncation") {
  Rng rng;
  LinkCounters counters;
  LinkReceiver rx(kKey, {g_rig.message, sizeof g_rig.message}, {g_rig.rx_frame, 2 * kMtuUart}, &counters);
  LinkSender good(kKey, kMtuUart, {g_rig.tx_frame, sizeof g_rig.tx_frame});
  static std::uint8_t stream[4 * kMtuUart + 512];
  std::uint32_t id = 0;

  SUBCASE("garbage prefixes") {
    std::uint32_t garbage = 0;
    for (std::size_t len = 1; len <= 512; len += 7) {
      std::size_t n = 0;
      for (; n < len; ++n) {
        stream[n] = static_cast<std::uint8_t>(rng.next());
        if (stream[n] == kSync0) stream[n] = 0x00;
      }
      garbage += static_cast<std::uint32_t>(len);
      capture(good, 1 + rng.below(212), rng);
      std::size_t fn = 0;
      const std::uint8_t* f = frame_at(g_capture.pipe, 0, &fn);
      std::memcpy(stream + n, f, fn);
      REQUIRE(stream_feed(rx, stream, n + fn, &id) == 1);
      CHECK(rx.message().size == g_capture.pipe.lengths[0] - kFrameOverhead);
    }
    CHECK(counters.garbage_bytes == garbage);
    CHECK(counters.rejected() == 0);
  }

  SUBCASE("every single-bit flip of a frame, then a valid frame") {
    capture(good, 212, rng);
    std::size_t n = 0;
    std::memcpy(g_rig.work, frame_at(g_capture.pipe, 0, &n), g_capture.pipe.lengths[0]);
    n = g_capture.pipe.lengths[0];
    for (std::size_t bit = 0; bit < 8 * n; ++bit) {
      std::memcpy(stream, g_rig.work, n);
      stream[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
      const std::uint32_t valid_id = good.next_message_id();
      capture(good, 1 + rng.below(212), rng);
      std::size_t vn = 0;
      const std::uint8_t* v = frame_at(g_capture.pipe, 0, &vn);
      std::memcpy(stream + n, v, vn);
      const std::uint32_t before = counters.rejected() + counters.garbage_bytes;
      REQUIRE(stream_feed(rx, stream, n + vn, &id) == 1);
      CHECK(id == valid_id);
      CHECK(counters.rejected() + counters.garbage_bytes > before);
    }
    CHECK(counters.messages_accepted == 8 * n);
    CHECK(counters.replayed == 0);
  }

  SUBCASE("every truncation of a frame, then a valid frame") {
    capture(good, 212, rng);
    std::size_t n = g_capture.pipe.lengths[0];
    std::memcpy(g_rig.work, g_capture.pipe.bytes, n);
    for (std::size_t len = 1; len < n; ++len) {
      std::memcpy(stream, g_rig.work, len);
      const std::uint32_t valid_id = good.next_message_id();
      capture(good, 1 + rng.below(212), rng);
      std::size_t vn = g_capture.pipe.lengths[0];
      std::memcpy(stream + len, g_capture.pipe.bytes, vn);
      // Cut inside the MAC, the CRC still holds: the MAC fails and only one byte goes.
      REQUIRE(stream_feed(rx, stream, len + vn, &id) == 1);
      CHECK(id == valid_id);
    }
    CHECK(counters.truncated > 0);
    CHECK(counters.crc_mismatch > 0);
    CHECK(counters.mac_mismatch > 0);
    CHECK(counters.messages_accepted == n - 1);
  }

  SUBCASE("a replayed frame in the stream") {
    capture(good, 100, rng);
    std::size_t n = g_capture.pipe.lengths[0];
    std::memcpy(stream, g_capture.pipe.bytes, n);
    std::memcpy(stream + n, g_capture.pipe.bytes, n);
    CHECK(stream_feed(rx, stream, 2 * n, &id) == 1);
    CHECK(counters.replayed == 1);
    CHECK(counters.rejected() == 1);
  }
}

// ---- endpoints: round trips and reply validation ----------------------------------------------

namespace {

constexpr int kN = 20, kH = 30, kA = 6, kObs = 40;
using ClientStore = ClientLinkStorage<kMtuUdp, 64, 64, kN, kH, kA>;
using ServerStore = ServerLinkStorage<kMtuUdp, 64, 64, kN, kH, kA>;
ClientStore g_client_store;
ServerStore g_server_store;
MemPipe g_up, g_down;

enum class Mode { kNormal, kBadShape, kNaN, kInf, kOutOfRange, kStaleThenGood, kStaleOnly, kError, kForged, kSilent };

struct Responder {
  ChunkLinkServer* server = nullptr;
  Mode mode = Mode::kNormal;
  float actions[kN * kH * kA];
  float obs[64];
  char prompt[65];
  int requests = 0;
  BatchRequestView last;
};

void fill_actions(float* a, std::uint32_t cycle) {
  for (int i = 0; i < kN * kH * kA; ++i) a[i] = static_cast<float>((i * 37 + static_cast<int>(cycle)) % 1000) * 0.001f - 0.5f;
}

void respond(void* context) {
  auto* r = static_cast<Responder*>(context);
  BatchRequestView req;
  if (r->server->receive_request(&req, 0) != LinkError::kOk) return;
  ++r->requests;
  r->last = req;
  req.copy_obs(r->obs);
  std::memcpy(r->prompt, req.prompt, req.prompt_length);
  r->prompt[req.prompt_length] = '\0';
  fill_actions(r->actions, req.cycle);
  const int n = req.candidates, h = req.chunk_length, a = req.action_dim;
  switch (r->mode) {
    case Mode::kNormal: break;
    case Mode::kBadShape: r->server->send_reply(req.cycle, n, h - 1, a, r->actions, 0); return;
    case Mode::kNaN: r->actions[n * h * a - 1] = std::numeric_limits<float>::quiet_NaN(); break;
    case Mode::kInf: r->actions[17] = std::numeric_limits<float>::infinity(); break;
    case Mode::kOutOfRange: r->actions[a * 3 + 2] = 2.5f; break;
    case Mode::kStaleThenGood: r->server->send_reply(req.cycle - 1, n, h, a, r->actions, 0); break;
    case Mode::kStaleOnly: r->server->send_reply(req.cycle - 1, n, h, a, r->actions, 0); return;
    case Mode::kError: r->server->send_error(req.cycle, PolicyStatus::kServerError, "no such task"); return;
    case Mode::kForged: {
      static std::uint8_t frame[kMtuUdp], msg[chunk_reply_size(kN, kH, kA)];
      static ManualClock clock;
      static MemPipe dummy;
      MemTransport down(g_down, dummy, false, clock);
      LinkSender forger(kWrongKeySameId, kMtuUdp, {frame, sizeof frame}, 1u << 20);
      std::size_t size = 0;
      encode_chunk_reply(req.cycle, n, h, a, r->actions, 0, msg, sizeof msg, &size);
      forger.send(MessageType::kChunkReply, msg, size, down, nullptr);
      return;
    }
    case Mode::kSilent: return;
  }
  REQUIRE(r->server->send_reply(req.cycle, n, h, a, r->actions, 1234) == LinkError::kOk);
}

struct Bench {
  ManualClock clock;
  MemTransport client_side;
  MemTransport server_side;
  ChunkLinkServer server;
  ChunkLinkClient client;
  Responder responder;
  Bench(std::size_t mtu, bool stream)
      : client_side(g_up, g_down, stream, clock),
        server_side(g_down, g_up, stream, clock),
        server(server_side, clock, kKey, ChunkLinkConfig{mtu, 1, 200000}, g_server_store.buffers()),
        client(client_side, clock, kKey, ChunkLinkConfig{mtu, 1, 200000}, g_client_store.buffers()) {
    g_up.clear();
    g_down.clear();
    responder.server = &server;
    client_side.set_idle(respond, &responder);
  }
};

float g_obs[kObs];
float g_out[kN * kH * kA];

PolicyRequest make_request(std::uint32_t cycle) {
  for (int i = 0; i < kObs; ++i) g_obs[i] = static_cast<float>(i) * 0.25f - 3.0f;
  PolicyRequest r;
  r.cycle = cycle;
  r.candidates = kN;
  r.chunk_length = kH;
  r.action_dim = kA;
  r.obs_dim = kObs;
  r.obs = g_obs;
  r.prompt = "insert the usb plug";
  return r;
}

}  // namespace

TEST_CASE("round trip: a batch request and its N=20 H=30 A=6 reply at MTU 64 / 256 / 1200, datagram and stream") {
  for (std::size_t mtu : {kMtuCanFd, kMtuUart, kMtuUdp}) {
    for (bool stream : {false, true}) {
      CAPTURE(mtu);
      CAPTURE(stream);
      Bench b(mtu, stream);
      REQUIRE(b.client.valid());
      REQUIRE(b.server.valid());
      for (std::uint32_t cycle = 5; cycle < 8; ++cycle) {
        const PolicyRequest req = make_request(cycle);
        std::memset(g_out, 0, sizeof g_out);
        REQUIRE(b.client.infer(req, g_out, kN * kH * kA, 1000000) == PolicyStatus::kOk);
        CHECK(std::memcmp(g_out, b.responder.actions, sizeof g_out) == 0);
        CHECK(b.responder.last.cycle == cycle);
        CHECK(std::memcmp(b.responder.obs, g_obs, sizeof g_obs) == 0);
        CHECK(std::strcmp(b.responder.prompt, "insert the usb plug") == 0);
        CHECK(b.client.last_server_time_us() == 1234u);
      }
      const std::size_t stride = mtu - kFrameOverhead;
      const std::size_t reply_frames = (chunk_reply_size(kN, kH, kA) + stride - 1) / stride;
      const std::size_t request_frames = (batch_request_size(kObs, 19) + stride - 1) / stride;
      CHECK(b.server.counters().frames_sent == 3 * reply_frames);
      CHECK(b.client.counters().frames_sent == 3 * request_frames);
      CHECK(b.client.counters().replies_accepted == 3);
      CHECK(b.server.counters().requests_accepted == 3);
      CHECK(b.client.counters().rejected() == 0);
      CHECK(b.server.counters().rejected() == 0);
      CHECK(b.client.counters().garbage_bytes == 0);
    }
  }
}

TEST_CASE("batch request: the episode's noise seed rides behind flags bit 0; other flags are refused") {
  PolicyRequest req = make_request(9);
  std::uint8_t buf[batch_request_size(kObs, 64, true)];
  std::size_t size = 0;
  BatchRequestView v;
  REQUIRE(encode_batch_request(req, buf, sizeof buf, &size) == LinkError::kOk);
  CHECK(size == batch_request_size(kObs, 19));  // no seed: the layout of before
  REQUIRE(decode_batch_request(buf, size, &v) == LinkError::kOk);
  CHECK(v.noise_seed == 0u);
  req.noise_seed = 0x0123456789abcdefull;
  REQUIRE(encode_batch_request(req, buf, sizeof buf, &size) == LinkError::kOk);
  CHECK(size == batch_request_size(kObs, 19, true));
  CHECK(size == batch_request_size(kObs, 19) + 8);
  REQUIRE(decode_batch_request(buf, size, &v) == LinkError::kOk);
  CHECK(v.noise_seed == 0x0123456789abcdefull);
  CHECK(v.cycle == 9u);
  float obs[kObs];
  v.copy_obs(obs);
  CHECK(std::memcmp(obs, g_obs, sizeof obs) == 0);
  CHECK(v.prompt_length == 19u);
  CHECK(std::memcmp(v.prompt, "insert the usb plug", 19) == 0);
  // The flag with a zero seed, a reserved flag bit, the flag without the seed's bytes.
  std::uint8_t bad[sizeof buf];
  std::memcpy(bad, buf, size);
  std::memset(bad + kRequestHeaderSize, 0, 8);
  CHECK(decode_batch_request(bad, size, &v) == LinkError::kBadMessage);
  std::memcpy(bad, buf, size);
  bad[14] |= 2;
  CHECK(decode_batch_request(bad, size, &v) == LinkError::kBadMessage);
  req.noise_seed = 0;
  REQUIRE(encode_batch_request(req, bad, sizeof bad, &size) == LinkError::kOk);
  bad[14] = 1;
  CHECK(decode_batch_request(bad, size, &v) == LinkError::kBadMessage);
}

// Found by fuzzing (fuzz/fuzz_chunk_link_payload.cpp, this payload): a request whose prompt
// held a NUL decoded, although the format's prompt is text without NUL and no encoder can
// send one (encode_batch_request takes a C string): decode -> encode changed the message.
TEST_CASE("batch request: a NUL in the prompt is a bad message") {
  const std::uint8_t crash[] = {
      0x07, 0x00, 0x00, 0x00, 0x04, 0x00, 0x03, 0x00, 0x02, 0x00, 0x05, 0x00, 0x06, 0x00, 0x01, 0x00,
      0x63, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x3f, 0x00, 0x00, 0x80, 0xbf,
      0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x60, 0x40, 0x69, 0x6e, 0x73, 0x65,
      0x72, 0x00};
  BatchRequestView v;
  CHECK(decode_batch_request(crash, sizeof crash, &v) == LinkError::kBadMessage);
  std::uint8_t fixed[sizeof crash];
  std::memcpy(fixed, crash, sizeof crash);
  fixed[sizeof fixed - 1] = 't';  // "insert": the same request without the NUL decodes
  REQUIRE(decode_batch_request(fixed, sizeof fixed, &v) == LinkError::kOk);
  CHECK(v.prompt_length == 6u);
  CHECK(std::memcmp(v.prompt, "insert", 6) == 0);
  CHECK(v.noise_seed == 0x63u);
}

TEST_CASE("client: bad shape, NaN, infinity, out-of-range, stale cycles and server errors") {
  Bench b(kMtuUart, false);
  const float lo[kA] = {-1, -1, -1, -1, -1, -1};
  const float hi[kA] = {1, 1, 1, 1, 1, 1};
  b.client.set_action_bounds(lo, hi, kA);
  std::uint32_t cycle = 100;
  auto run = [&](Mode m) {
    b.responder.mode = m;
    return b.client.infer(make_request(++cycle), g_out, kN * kH * kA, 500000);
  };
  CHECK(run(Mode::kNormal) == PolicyStatus::kOk);
  CHECK(run(Mode::kBadShape) == PolicyStatus::kBadShape);
  CHECK(b.client.counters().bad_shape == 1);
  CHECK(run(Mode::kNaN) == PolicyStatus::kNonFiniteAction);
  CHECK(run(Mode::kInf) == PolicyStatus::kNonFiniteAction);
  CHECK(b.client.counters().non_finite == 2);
  std::memset(g_out, 0, sizeof g_out);
  CHECK(run(Mode::kOutOfRange) == PolicyStatus::kOutOfRange);
  CHECK(b.client.counters().out_of_range == 1);
  CHECK(g_out[0] == 0.0f);  // a rejected reply is not copied out
  CHECK(run(Mode::kStaleThenGood) == PolicyStatus::kOk);
  CHECK(b.client.counters().stale_cycle == 1);
  CHECK(run(Mode::kStaleOnly) == PolicyStatus::kTimeout);
  CHECK(b.client.counters().stale_cycle == 2);
  CHECK(run(Mode::kError) == PolicyStatus::kServerError);
  CHECK(std::strcmp(b.client.last_server_error(), "no such task") == 0);
  CHECK(b.client.last_server_error_code() == static_cast<std::uint16_t>(PolicyStatus::kServerError));
  CHECK(run(Mode::kForged) == PolicyStatus::kAuthFailed);
  CHECK(b.client.counters().mac_mismatch > 0);
  CHECK(run(Mode::kSilent) == PolicyStatus::kTimeout);
  CHECK(b.client.counters().timeouts == 3);
  // Without bounds the out-of-range reply passes.
  b.client.clear_action_bounds();
  CHECK(run(Mode::kOutOfRange) == PolicyStatus::kOk);
  CHECK(run(Mode::kNormal) == PolicyStatus::kOk);
  CHECK(b.client.counters().replies_accepted == 4);

  // Requests the format or the caller's buffer cannot hold.
  PolicyRequest r = make_request(++cycle);
  CHECK(b.client.infer(r, g_out, kN * kH * kA - 1, 1000) == PolicyStatus::kBufferTooSmall);
  r.candidates = 0;
  CHECK(b.client.infer(r, g_out, kN * kH * kA, 1000) == PolicyStatus::kBadArgument);
  r = make_request(++cycle);
  r.obs_dim = 90;  // more than the client's request buffer holds
  static float big_obs[90] = {};
  r.obs = big_obs;
  CHECK(b.client.infer(r, g_out, kN * kH * kA, 1000) == PolicyStatus::kBadArgument);
  b.client_side.fail_sends = true;
  CHECK(b.client.infer(make_request(++cycle), g_out, kN * kH * kA, 1000) == PolicyStatus::kNotConnected);
  b.client_side.fail_sends = false;
  b.responder.mode = Mode::kNormal;
  CHECK(b.client.infer(make_request(++cycle), g_out, kN * kH * kA, 1000000) == PolicyStatus::kOk);
}

TEST_CASE("server: a captured request replayed to the server is rejected") {
  Bench b(kMtuCanFd, false);
  b.client_side.set_idle(nullptr, nullptr);
  const PolicyRequest req = make_request(9);
  CHECK(b.client.infer(req, g_out, kN * kH * kA, 1000) == PolicyStatus::kTimeout);  // nobody answered
  static MemPipe copy;
  std::memcpy(&copy, &g_up, sizeof copy);
  const std::size_t frames = g_up.frames_in;
  BatchRequestView view;
  REQUIRE(b.server.receive_request(&view, 0) == LinkError::kOk);
  CHECK(view.cycle == 9u);
  std::memcpy(&g_up, &copy, sizeof copy);
  CHECK(b.server.receive_request(&view, 0) == LinkError::kTimeout);
  CHECK(b.server.counters().replayed == frames);
  CHECK(b.server.counters().requests_accepted == 1);
}
