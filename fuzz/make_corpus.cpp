// Writes the seed corpora of the fuzz targets (fuzz/corpus/<target>/) with the project's
// own encoders and test models: small valid inputs and a few near-valid ones per target
// (docs/fuzzing.md). Deterministic: the same files on every run.
//
// Usage: dc_make_corpus OUT_DIR SOURCE_DIR   (scripts/fuzz.sh --make-corpus writes fuzz/corpus)
#include <sys/stat.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

#include "demos/demo_file.hpp"
#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_log.hpp"
#include "dreamchunk/hal/can/slcan.hpp"
#include "dreamchunk/hal/damiao/damiao_protocol.hpp"
#include "dreamchunk/hal/feetech/protocol.hpp"
#include "dreamchunk/hal/link/chunk_link.hpp"
#include "dreamchunk/hal/openpi/openpi_codec.hpp"
#include "dreamchunk/model_format.hpp"
#include "dreamchunk/rng.hpp"
#include "test_int8_model.hpp"
#include "test_models.hpp"
#include "test_rssm_int8_model.hpp"

using Bytes = std::vector<std::uint8_t>;
using namespace dc;

namespace {

std::string g_out, g_src;
int g_files = 0;
std::size_t g_bytes = 0;

void put(const char* target, const char* name, const Bytes& b) {
  const std::string dir = g_out + "/" + target;
  ::mkdir(g_out.c_str(), 0755);
  ::mkdir(dir.c_str(), 0755);
  const std::string path = dir + "/" + name;
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr || std::fwrite(b.data(), 1, b.size(), f) != b.size()) {
    std::fprintf(stderr, "make_corpus: cannot write %s\n", path.c_str());
    std::exit(1);
  }
  std::fclose(f);
  ++g_files;
  g_bytes += b.size();
}
void put(const char* target, const char* name, const std::string& s) { put(target, name, Bytes(s.begin(), s.end())); }

Bytes cat(std::initializer_list<Bytes> parts) {
  Bytes out;
  for (const Bytes& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}
Bytes str(const std::string& s) { return Bytes(s.begin(), s.end()); }
void push_u16(Bytes& b, std::uint16_t v) {
  b.push_back(static_cast<std::uint8_t>(v));
  b.push_back(static_cast<std::uint8_t>(v >> 8));
}

// ---- feetech ----------------------------------------------------------------------------

Bytes status(std::uint8_t id, std::uint8_t err, const Bytes& data) {
  Bytes out(hal::feetech::kMaxPacketSize);
  std::size_t n = 0;
  hal::feetech::encode_status(id, err, data.data(), static_cast<int>(data.size()), out.data(), out.size(), &n);
  out.resize(n);
  return out;
}

void feetech() {
  using namespace hal::feetech;
  Bytes replies;
  for (std::uint8_t id = 1; id <= 6; ++id)
    replies = cat({replies, status(id, 0, {static_cast<std::uint8_t>(id * 40), 0x08})});
  put("feetech_parser", "six_position_replies", cat({{0x00, 0xFF}, replies}));
  Bytes ping = status(3, 0x20, {});
  put("feetech_parser", "garbage_false_header_overload", cat({{0x00, 0xFF}, {0x12, 0xFF, 0x00, 0xFF, 0xFF, 0xFF}, ping,
                                                               {0xFF, 0xFF, 0x05, 0x09, 0x00, 0x01}, status(4, 0, {1, 2, 3})}));
  Bytes bad = status(2, 0, {0x10, 0x20});
  bad.back() ^= 0x5A;  // bad checksum, then a good packet
  put("feetech_parser", "bad_checksum_then_good", cat({{0x00, 0x08}, bad, status(2, 0, {0x10, 0x20})}));
  // Instruction packets (what a servo emulator parses).
  Bytes tx(kMaxPacketSize);
  std::size_t n = 0;
  const std::uint8_t ids[6] = {1, 2, 3, 4, 5, 6};
  std::uint8_t block[6 * 7] = {};
  for (int i = 0; i < 6 * 7; ++i) block[i] = static_cast<std::uint8_t>(i * 13);
  Bytes inst;
  encode_sync_write(41, 7, ids, 6, block, tx.data(), tx.size(), &n);
  inst.insert(inst.end(), tx.begin(), tx.begin() + static_cast<long>(n));
  encode_sync_read(56, 15, ids, 6, tx.data(), tx.size(), &n);
  inst.insert(inst.end(), tx.begin(), tx.begin() + static_cast<long>(n));
  encode_ping(1, tx.data(), tx.size(), &n);
  inst.insert(inst.end(), tx.begin(), tx.begin() + static_cast<long>(n));
  encode_read(2, 56, 2, tx.data(), tx.size(), &n);
  inst.insert(inst.end(), tx.begin(), tx.begin() + static_cast<long>(n));
  put("feetech_parser", "instructions_batched", cat({{0x1F, 0xFF}, inst}));
  // Bus mode (ctl bit 6): [retries][op][count][...] then the servos' replies.
  Bytes states;
  for (std::uint8_t id = 1; id <= 6; ++id) {
    Bytes d(15);
    for (int i = 0; i < 15; ++i) d[i] = static_cast<std::uint8_t>(id + i);
    states = cat({states, status(id, id == 4 ? 0x20 : 0, d)});
  }
  put("feetech_parser", "bus_read_states", cat({{0x40, 0xFF, 1, 3, 5, 0, 0, 0}, states}));
  put("feetech_parser", "bus_sync_read", cat({{0x40, 0xFF, 2, 2, 2, 1, 0, 0}, status(1, 0, {7, 8}), status(2, 0, {9, 10}),
                                              status(3, 0, {11, 12})}));
  put("feetech_parser", "bus_ping_retry", cat({{0x40, 0xFF, 2, 0, 0, 2, 0, 0}, {0xFF, 0xFF}, status(3, 0, {})}));
  put("feetech_parser", "bus_read", cat({{0x40, 0xFF, 0, 1, 0, 1, 1, 56}, status(2, 0, {0x34, 0x12})}));
}

// ---- models ------------------------------------------------------------------------------

void fill_policy(void* ctx, const TensorSpec& spec, float* dst) {
  test::fill_seeded(ctx, spec, dst);
  if (std::strstr(tensor_name(spec.id), "std") != nullptr)
    for (std::uint32_t i = 0; i < spec.rows; ++i) dst[i] = 0.5f + 0.1f * static_cast<float>(i % 5);
}

alignas(16) std::uint8_t g_model[1 << 20];
alignas(16) std::uint8_t g_base[1 << 16];

void model(const char* name, std::size_t n, std::uint8_t ctl = 0x03, std::uint8_t pattern = 0x01) {
  if (n == 0) {
    std::fprintf(stderr, "make_corpus: model %s not written\n", name);
    std::exit(1);
  }
  Bytes b{ctl, pattern};
  b.insert(b.end(), g_model, g_model + n);
  put("model_loader", name, b);
}

void models() {
  Pcg32 rng(7);
  std::size_t n = 0;
  const ModelDims tiny_jepa = test::jepa_dims(3, 2, 8, 4, 4, 4, 4, 8);
  write_model(ModelKind::kJepa, tiny_jepa, 1e-6f, 1e-5f, test::fill_seeded, &rng, g_model, sizeof g_model, &n);
  model("jepa_tiny", n);
  const char meta[] = "{\"task\":\"so101_pick_insert\",\"trainer\":\"lewm\"}";
  write_model(ModelKind::kJepa, tiny_jepa, 1e-6f, 1e-5f, test::fill_seeded, &rng, g_model, sizeof g_model, &n, meta,
              sizeof meta - 1);
  model("jepa_tiny_metadata", n, 0x02, 0x90);
  const ModelDims tiny_rssm = test::rssm_dims(3, 2, 6, 4, 4, 2, 3, 2);
  write_model(ModelKind::kRssm, tiny_rssm, 1e-6f, 1e-5f, test::fill_seeded, &rng, g_model, sizeof g_model, &n);
  model("rssm_tiny", n, 0x02);
  write_model(ModelKind::kRssm, test::rssm_dims(2, 1, 4, 4, 6, 2, 2, 3), 1e-6f, 1e-5f, test::fill_seeded, &rng, g_model,
              sizeof g_model, &n);
  model("rssm_tiny_three_blocks", n, 0x03, 0x85);
  ModelDims pol;
  pol[kDimObs] = 4;
  pol[kDimAction] = 2;
  pol[kDimHidden] = 8;
  pol[kDimChunk] = 3;
  pol[kDimTimeFeatures] = 4;
  pol[kDimRelative] = 2;
  write_model(ModelKind::kFlowPolicy, pol, 1e-6f, 1e-5f, fill_policy, &rng, g_model, sizeof g_model, &n);
  model("flow_policy_relative", n);
  pol[kDimRelative] = 0;
  pol[kDimChunk] = 8;
  write_model(ModelKind::kFlowPolicy, pol, 1e-6f, 1e-5f, fill_policy, &rng, g_model, sizeof g_model, &n);
  model("flow_policy_absolute", n, 0x03, 0x88);
  const ModelDims tiny_jepa8 = test::jepa_dims(4, 2, 8, 8, 8, 8, 8, 8);
  model("jepa_int8_tiny", test::make_int8_seeded_model(tiny_jepa8, 5, g_model, sizeof g_model));
  model("jepa_int8_narrow", test::make_int8_seeded_model(test::jepa_dims(2, 1, 4, 4, 4, 4, 4, 4), 6, g_model,
                                                         sizeof g_model), 0x03, 0x8B);
  model("jepa_int16_latent", test::make_int8_seeded_model(tiny_jepa8, 8, g_model, sizeof g_model, 16), 0x03, 0x83);
  // Layout flags of kind 4 (int16 weights, per-element inputs, Q15 norms, wide residual,
  // int16 input layers), widened from the int8 file as the tests do.
  std::uint8_t* base = g_base;
  const std::size_t bn = test::make_int8_seeded_model(tiny_jepa8, 9, base, sizeof g_base);
  ModelView v;
  if (parse_model(ByteSpan{base, bn}, &v) != Error::kOk) std::exit(1);
  const std::uint32_t flag_sets[] = {kFlagInt16Weights, kFlagElementInputs | kFlagNormQ15,
                                     kFlagWideResidual | kFlagInt16InputLayers};
  const char* flag_names[] = {"jepa_int8_int16_weights", "jepa_int8_element_inputs_q15", "jepa_int8_wide_residual"};
  for (int i = 0; i < 3; ++i) {
    test::WideFromInt8 w{&v, Pcg32(11 + static_cast<std::uint64_t>(i)), flag_sets[i]};
    write_model_raw(ModelKind::kJepaInt8, v.dims, v.rms_eps, v.ln_eps, test::fill_wide, &w, g_model, sizeof g_model, &n,
                    nullptr, 0, flag_sets[i]);
    model(flag_names[i], n, 0x03, static_cast<std::uint8_t>(0x80 + i));
  }
  // The int8 RSSM at tiny dimensions (the seeded fill's shifts are the small model's).
  const ModelDims tiny_rssm8 = test::rssm_dims(3, 2, 8, 4, 4, 2, 2, 2);
  Pcg32 r8(12);
  write_model_raw(ModelKind::kRssmInt8, tiny_rssm8, 1e-6f, 1e-5f, test::fill_rssm_int8_seeded, &r8, g_model,
                  sizeof g_model, &n);
  model("rssm_int8_tiny", n, 0x03, 0x02);
  Pcg32 r8b(13);
  std::size_t rn = 0;
  write_model_raw(ModelKind::kRssmInt8, tiny_rssm8, 1e-6f, 1e-5f, test::fill_rssm_int8_seeded, &r8b, base,
                  sizeof g_base, &rn);
  ModelView rv;
  if (parse_model(ByteSpan{base, rn}, &rv) != Error::kOk) std::exit(1);
  test::WideFromInt8 rw{&rv, Pcg32(21), kFlagInt16Weights};
  write_model_raw(ModelKind::kRssmInt8, rv.dims, rv.rms_eps, rv.ln_eps, test::fill_wide, &rw, g_model, sizeof g_model, &n,
                  nullptr, 0, kFlagInt16Weights);
  model("rssm_int8_int16_weights", n, 0x03, 0x81);
  // Near-valid: a CRC left wrong (ctl bit 0 clear) and a truncated file.
  write_model(ModelKind::kJepa, tiny_jepa, 1e-6f, 1e-5f, test::fill_seeded, &rng, g_model, sizeof g_model, &n);
  g_model[200] ^= 1;
  model("jepa_tiny_bad_crc", n, 0x00);
  model("jepa_tiny_truncated", n / 2, 0x01);
}

// ---- LeRobot calibration -------------------------------------------------------------------

std::string read_text(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) {
    std::fprintf(stderr, "make_corpus: cannot read %s\n", path.c_str());
    std::exit(1);
  }
  std::string s;
  char buf[4096];
  std::size_t k;
  while ((k = std::fread(buf, 1, sizeof buf, f)) > 0) s.append(buf, k);
  std::fclose(f);
  return s;
}

void calibration(const std::string& src) {
  const std::string example = read_text(src + "/tests/data/so101_lerobot_calibration.json");
  put("lerobot_calibration", "lerobot_example", example);
  std::string compact;
  for (char c : example)
    if (c != ' ' && c != '\n') compact += c;
  put("lerobot_calibration", "compact", compact);
  std::string extra = example;
  extra.replace(extra.find("\"id\": 3,"), 8, "\"id\": 3, \"extra_field\": -7,");
  put("lerobot_calibration", "unknown_field", extra);
  std::string dup = example;
  dup.replace(dup.find("\"id\": 5,"), 8, "\"id\": 2,");
  put("lerobot_calibration", "duplicate_id", dup);
  std::string missing = compact.substr(0, compact.find(",\"gripper\"")) + "}";
  put("lerobot_calibration", "missing_gripper", missing);
  std::string drive = example;
  drive.replace(drive.rfind("\"drive_mode\": 0"), 15, "\"drive_mode\": 1");
  put("lerobot_calibration", "gripper_drive_mode", drive);
}

// ---- demonstrations --------------------------------------------------------------------------

void demos() {
  sim::DemoSet d;
  d.task = "so101_pick_insert";
  d.control_hz = 30;
  d.obs_dim = 3;
  d.action_dim = 2;
  d.sigma_exposure = 0.2;
  d.backlash_deg = 1.0;
  d.seed = 42;
  d.observation_doc = "joints (rad) x 3";
  d.action_doc = "joint targets (rad) x 2";
  d.episodes = {{11, 0, 2, true}, {12, 2, 2, false}};
  for (int i = 0; i < 12; ++i) d.observations.push_back(0.25f * static_cast<float>(i));
  for (int i = 0; i < 8; ++i) d.actions.push_back(-0.5f * static_cast<float>(i));
  std::string error;
  std::ostringstream out(std::ios::binary);
  sim::write_demos(out, "corpus", d, &error);
  const std::string full = out.str();
  put("demo_file", "four_steps_two_episodes", full);
  put("demo_file", "truncated_arrays", full.substr(0, full.size() - 6));
  sim::DemoSet e = d;
  e.episodes.clear();
  e.observations.resize(3);
  e.actions.resize(2);
  e.task = "panda_insert_perturbed";
  std::ostringstream out2(std::ios::binary);
  sim::write_demos(out2, "corpus", e, &error);
  put("demo_file", "one_step_no_episodes", out2.str());
  put("demo_file", "minimal_metadata",
      std::string("DREAMCHUNK-DEMOS 1\n{\"steps\":1,\"obs_dim\":1,\"action_dim\":1,\"episodes\":[]}\n") +
          std::string(8, '\0'));
}

// ---- openpi -------------------------------------------------------------------------------------

void openpi() {
  using namespace hal::openpi;
  std::vector<std::uint8_t> m;
  const float acts[2 * 3 * 2] = {0.1f, -0.2f, 0.3f, 0.4f, -0.5f, 0.6f, 0.7f, 0.8f, -0.9f, 1.0f, 1.1f, -1.2f};
  encode_actions(acts, 1, 3, 2, false, 12.5, &m);
  put("openpi_codec", "actions_2d_timing", m);
  encode_actions(acts, 2, 3, 2, true, -1.0, &m);
  put("openpi_codec", "actions_3d", m);
  const float state[4] = {0.0f, 1.5f, -2.25f, 3.0f};
  ObservationMessage obs;
  obs.state = state;
  obs.obs_dim = 4;
  obs.prompt = "pick up the block";
  obs.num_samples = 8;
  obs.noise_seed = 0x1234567890ull;
  encode_observation(obs, &m);
  put("openpi_codec", "request_prompt_batch_seed", m);
  obs.prompt = nullptr;
  obs.num_samples = 1;
  obs.noise_seed = 0;
  encode_observation(obs, &m);
  put("openpi_codec", "request_state_only", m);
  Metadata md;
  md.task = "so101_pick_insert";
  md.chunk_length = 30;
  md.action_dim = 6;
  md.obs_dim = 12;
  md.max_batch = 16;
  md.noise_seed = true;
  encode_metadata(md, &m);
  put("openpi_codec", "metadata", m);
  // Hand-packed: <f8 actions (H = 1, A = 2) with policy_timing, and openpi's alias key.
  Bytes f8 = {0x82, 0xA7, 'a', 'c', 't', 'i', 'o', 'n', 's', 0x84, 0xC4, 11};
  for (char c : std::string("__ndarray__")) f8.push_back(static_cast<std::uint8_t>(c));
  f8.push_back(0xC3);
  f8.insert(f8.end(), {0xC4, 4, 'd', 'a', 't', 'a', 0xC4, 16});
  const double dv[2] = {0.5, -1.75};
  const auto* dp = reinterpret_cast<const std::uint8_t*>(dv);
  f8.insert(f8.end(), dp, dp + 16);
  f8.insert(f8.end(), {0xC4, 5, 'd', 't', 'y', 'p', 'e', 0xA3, '<', 'f', '8', 0xC4, 5, 's', 'h', 'a', 'p', 'e', 0x92, 1, 2});
  for (char c : std::string("\xADpolicy_timing\x81\xA8infer_ms\xCB")) f8.push_back(static_cast<std::uint8_t>(c));
  const double ms = 3.25;
  const auto* mp = reinterpret_cast<const std::uint8_t*>(&ms);
  for (int i = 7; i >= 0; --i) f8.push_back(mp[i]);  // msgpack floats are big-endian
  put("openpi_codec", "actions_f8_policy_timing", f8);
  Bytes nested;  // 16 array headers claiming 2^20 - 1 elements each (refused at the first)
  for (int i = 0; i < 16; ++i) nested.insert(nested.end(), {0xDD, 0x00, 0x0F, 0xFF, 0xFF});
  put("openpi_codec", "nested_array_headers", nested);
  put("openpi_codec", "metadata_action_horizon",
      str("\x83\xA4task\xC0\xAE" "action_horizon\x0A\xA9max_batch\x00"));
}

// ---- chunk link -----------------------------------------------------------------------------------

void link() {
  using namespace hal::link;
  // Payloads: [12 bytes of validate_chunk_reply parameters] then the message.
  std::uint8_t buf[2048];
  std::size_t n = 0;
  const float obs[5] = {0.5f, -1.0f, 2.0f, 0.0f, 3.5f};
  hal::PolicyRequest r;
  r.cycle = 7;
  r.candidates = 4;
  r.chunk_length = 3;
  r.action_dim = 2;
  r.obs_dim = 5;
  r.obs = obs;
  r.prompt = "insert";
  r.noise_seed = 99;
  encode_batch_request(r, buf, sizeof buf, &n);
  const Bytes prefix12(12, 0);
  put("chunk_link_payload", "batch_request_seed_prompt", cat({prefix12, Bytes(buf, buf + n)}));
  r.prompt = nullptr;
  r.noise_seed = 0;
  encode_batch_request(r, buf, sizeof buf, &n);
  put("chunk_link_payload", "batch_request_plain", cat({prefix12, Bytes(buf, buf + n)}));
  float acts[4 * 3 * 2];
  for (int i = 0; i < 24; ++i) acts[i] = 0.1f * static_cast<float>(i) - 1.0f;
  encode_chunk_reply(7, 4, 3, 2, acts, 1500, buf, sizeof buf, &n);
  const Bytes bounds = {0x00, 0x00, 0x00, 0x01, 0, 0, 0x80, 0xBF, 0, 0, 0x80, 0x3F};  // bounded, lo -1, hi 1
  put("chunk_link_payload", "chunk_reply_bounded", cat({bounds, Bytes(buf, buf + n)}));
  put("chunk_link_payload", "chunk_reply_wrong_shape", cat({{0x84, 0x00, 0x00, 0x00, 0, 0, 0, 0, 0, 0, 0, 0},
                                                            Bytes(buf, buf + n)}));
  encode_error_reply(7, 3, "model not loaded", buf, sizeof buf, &n);
  put("chunk_link_payload", "error_reply", cat({prefix12, Bytes(buf, buf + n)}));

  // Frame programs: [ctl][mtu] then operations (fuzz_chunk_link_frames.cpp).
  auto message = [](std::uint8_t type, const Bytes& payload) {
    Bytes op = {0x00, type};
    push_u16(op, static_cast<std::uint16_t>(payload.size()));
    return cat({op, payload});
  };
  encode_batch_request(r, buf, sizeof buf, &n);
  const Bytes req(buf, buf + n);
  encode_chunk_reply(7, 4, 3, 2, acts, 1500, buf, sizeof buf, &n);
  const Bytes rep(buf, buf + n);
  const Bytes garbage = {0x01, 5, 0x11, 0x5A, 0x00, 0xFF, 0x42};
  put("chunk_link_frames", "clean_stream", cat({{0x03, 40}, message(0, req), garbage, message(1, rep), {0x05, 0x06}}));
  put("chunk_link_frames", "clean_datagrams", cat({{0x02, 200}, message(0, req), garbage, message(1, rep), {0x05}}));
  put("chunk_link_frames", "stream_corrupt_cut",
      cat({{0x0D, 30}, message(1, rep), {0x03, 0x20, 0x00, 0x04}, message(0, req), {0x04, 0x07, 0x06, 0x07, 0x40, 0x0D,
                                                                                   0x03, 0x00}, message(2, {1, 2, 3})}));
  // Crafted frames: fragment 1 of 2, then 0 of 2 (out of order), a bad key id, an old sequence.
  Bytes craft = {0x02, 0x00, 1, 0, 1, 2, 2, 0, 0};  // op, bits, type, seq delta, msg id, index, count, len u16
  craft.insert(craft.end(), {0x02, 0x00, 1, 1, 1, 0, 2, 8, 0, 1, 2, 3, 4, 5, 6, 7, 8});
  craft.insert(craft.end(), {0x02, 0x08, 0x07, 1, 2, 1, 0, 1, 0, 0});
  craft.insert(craft.end(), {0x02, 0x00, 1, 0x80, 1, 0, 1, 0, 0, 0x06});
  put("chunk_link_frames", "datagram_crafted", cat({{0x04, 100}, craft, message(0, req), {0x05, 0x06}}));
}

// ---- CAN: slcan, Damiao, can-utils logs ---------------------------------------------------------

void can() {
  using namespace hal::can;
  put("slcan_host", "frames_replies", cat({{0x01, 0, 0}, str("z\rt1232AABB12C4\rT1234567880102030405060708\rr1238\r"
                                                              "F04\r\r\aV1013\rN0042\rt7FF0\r")}));
  put("slcan_host", "fd_frames", cat({{0x25, 0, 0}, str("d1239" "000102030405060708090A0B\rB1FFFFFFFF0\rb7FF8"
                                                         "0011223344556677EA5F\r")}));
  put("slcan_host", "garbage_overlong_filter",
      cat({{0x48, 0x23, 0x01}, str("t12"), {0x01, 0x9F}, str("\rt1231FF\r"), str(std::string(150, '7')),
           str("\rt1238000102030405060Z\rt3451AB\rX\r\n")}));
  put("slcan_device", "setup_frames", str(std::string("\x03") + "C\rS6\rY2\rZ1\rO\rt1232AABB\rT0000012380\rd123901020304050607080910\r"
                                          "b12300\rr1238\rF\rV\rN\rC\r"));
  put("slcan_device", "refusals", str(std::string("\x15") + "t1230\rS9\rY3\rO\rL\rZ1\rO\rS5\rt12\rt1239\rQ\rt800" "0\rC\rC\r"));
  put("slcan_device", "listen_only", str(std::string("\x29") + "S4\rL\rt1231AA\rF\r" + std::string(146, 'A') + "\r"));

  // Damiao: [type][send id][receive id u16][which][len](flags) then data.
  using namespace hal::damiao;
  auto frame_input = [](std::uint8_t type, std::uint8_t sid, std::uint16_t rid, std::uint8_t which, const CanFrame& f) {
    Bytes b = {type, sid};
    push_u16(b, rid);
    b.push_back(which);
    b.push_back(f.len);
    b.insert(b.end(), f.data, f.data + f.len);
    return b;
  };
  const MotorLimits& lim = motor_limits(MotorType::kDM4310);
  CanFrame f;
  MotorState s;
  s.code = 1;
  s.position = 1.25f;
  s.velocity = -3.0f;
  s.torque = 0.5f;
  s.mos_temperature = 40;
  s.rotor_temperature = 45;
  encode_state_reply(lim, 3, 0x13, s, &f);
  put("damiao_reply", "state_reply", frame_input(1, 3, 0x13, 0, f));
  encode_param_reply(3, 0x13, kCmdParamRead, static_cast<std::uint8_t>(Rid::kPMax), ParamValue::from_float(12.5f), &f);
  put("damiao_reply", "param_reply", frame_input(1, 3, 0x13, 0, f));
  MitCommand mit;
  mit.position = -0.5f;
  mit.velocity = 1.0f;
  mit.kp = 20.0f;
  mit.kd = 0.5f;
  mit.torque = 0.25f;
  encode_mit_command(lim, 3, mit, &f);
  put("damiao_reply", "host_mit", frame_input(1, 3, 0x13, 1, f));
  encode_special(3, SpecialCommand::kEnable, &f, ControlMode::kVelocity);
  put("damiao_reply", "host_enable_velocity_mode", frame_input(1, 3, 0x13, 1 | (2 << 2), f));
  encode_param_write(3, static_cast<std::uint8_t>(Rid::kTimeout), ParamValue::from_uint(100), &f);
  put("damiao_reply", "host_param_write", frame_input(1, 3, 0x13, 2, f));
  encode_refresh(3, &f);
  put("damiao_reply", "host_refresh", frame_input(6, 3, 0x13, 2, f));
  encode_position_velocity(3, 1.0f, 2.0f, &f);
  put("damiao_reply", "host_position_velocity", frame_input(2, 3, 0x13, 1 | (1 << 2), f));
  encode_velocity(3, -4.0f, &f);
  put("damiao_reply", "host_velocity", frame_input(2, 3, 0x13, 1 | (2 << 2), f));
  encode_position_force(3, 0.75f, 10.0f, 0.5f, &f);
  put("damiao_reply", "host_position_force", frame_input(3, 3, 0x13, 1 | (3 << 2), f));

  // can-utils logs: the sample, and every kind of line the writer produces and can-utils adds.
  std::string log;
  char line[kLogMaxLine + 1];
  std::size_t n = 0;
  CanFrame c;
  c.id = 0x123;
  c.len = 4;
  for (int i = 0; i < 64; ++i) c.data[i] = static_cast<std::uint8_t>(i * 7);
  format_can_log_line(c, 1700000000123456ull, "can0", line, sizeof line, &n);
  log += line;
  c.flags = kExtendedId;
  c.id = 0x1ABCDEF0;
  c.len = 8;
  format_can_log_line(c, 1700000000200000ull, "vcan1", line, sizeof line, &n);
  log += line;
  c.flags = kFd | kBitRateSwitch | kErrorStateIndicator;
  c.id = 0x7FF;
  c.len = 12;
  format_can_log_line(c, 1700000000300001ull, "can0", line, sizeof line, &n);
  log += line;
  c.flags = kRemote;
  c.id = 0x010;
  c.len = 3;
  format_can_log_line(c, 1700000000400000ull, "can0", line, sizeof line, &n);
  log += line;
  c.flags = kErrorFrame;
  c.id = 0x00000080;
  c.len = 8;
  format_can_log_line(c, 1700000000500000ull, "can0", line, sizeof line, &n);
  log += line;
  log += "\n(1700000000.600000) can0 123#11.22.33.44.55.66.77.88_D T\r\n(1700000000.700000) can0 321#R R\n";
  put("can_log", "written_lines", log);
  put("can_log", "candump_sample", read_text(g_src + "/tests/data/can/candump_sample.log"));
  put("can_log", "malformed_lines",
      str("(1700000000.000000) can0 12#11\n(17.5) can0 123#\n(1700000000.000000)  \n(1.000000) can0 123#1\n"
          "(1.000000) can0 123##Z\n(1.000000) averyveryverylongname 123#\n(1.000000) can0 123#R9\n"
          "(1.000000) can0 30000000#00\n(1.000000) can0 123##0112233445566778899AABBCC\n"));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: dc_make_corpus OUT_DIR SOURCE_DIR\n");
    return 2;
  }
  g_out = argv[1];
  const std::string src = argv[2];
  feetech();
  models();
  g_src = src;
  calibration(src);
  demos();
  openpi();
  link();
  can();
  std::printf("make_corpus: %d files, %zu bytes in %s\n", g_files, g_bytes, g_out.c_str());
  return 0;
}
