// The demonstration file reader (sim_host/demos/demo_file.cpp, read_demos): magic line,
// one line of JSON metadata (nlohmann::json), then float32 observations and actions.
//
// Input: the file's bytes (no prefix: the seeds are `dreamchunk collect` files).
// read_demos must return false with a message for anything malformed: no exception may
// leave it (libFuzzer reports one as a crash), and it may not allocate more than the
// file can fill (libFuzzer's -malloc_limit_mb reports a larger allocation).
// Invariants on success:
//   - obs_dim, action_dim > 0; observations and actions hold the same number of steps;
//   - every episode lies inside the arrays (start + length <= steps, without overflow);
//   - the arrays were read from the file: 4 x steps x (obs_dim + action_dim) <= its size;
//   - round trip: write_demos() of the set, read back, gives the same set (metadata,
//     episodes, and the arrays bit for bit).
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <sstream>
#include <string>

#include "demos/demo_file.hpp"
#include "fuzz_util.hpp"

using dc::sim::DemoEpisode;
using dc::sim::DemoSet;

namespace {

bool same_floats(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size), std::ios::binary);
  DemoSet d;
  std::string error;
  if (!dc::sim::read_demos(in, "fuzz.demos", &d, &error)) {
    FUZZ_CHECK(!error.empty());
    return 0;
  }
  FUZZ_CHECK(d.obs_dim > 0 && d.action_dim > 0);
  const std::size_t obs = static_cast<std::size_t>(d.obs_dim), act = static_cast<std::size_t>(d.action_dim);
  FUZZ_CHECK(d.observations.size() % obs == 0 && d.actions.size() % act == 0);
  const std::uint64_t steps = d.observations.size() / obs;
  FUZZ_CHECK(d.actions.size() / act == steps);
  FUZZ_CHECK(4 * (d.observations.size() + d.actions.size()) <= size);
  for (const DemoEpisode& e : d.episodes) FUZZ_CHECK(e.start <= steps && e.length <= steps - e.start);

  std::ostringstream out(std::ios::binary);
  FUZZ_CHECK(dc::sim::write_demos(out, "fuzz.demos", d, &error));
  std::istringstream back_in(out.str(), std::ios::binary);
  DemoSet r;
  FUZZ_CHECK(dc::sim::read_demos(back_in, "fuzz.demos", &r, &error));
  FUZZ_CHECK(r.task == d.task && r.control_hz == d.control_hz && r.obs_dim == d.obs_dim &&
             r.action_dim == d.action_dim && r.sigma_exposure == d.sigma_exposure &&
             r.backlash_deg == d.backlash_deg && r.seed == d.seed && r.observation_doc == d.observation_doc &&
             r.action_doc == d.action_doc);
  FUZZ_CHECK(r.episodes.size() == d.episodes.size());
  for (std::size_t i = 0; i < d.episodes.size(); ++i) {
    const DemoEpisode &a = d.episodes[i], &b = r.episodes[i];
    FUZZ_CHECK(a.seed == b.seed && a.start == b.start && a.length == b.length && a.success == b.success);
  }
  FUZZ_CHECK(same_floats(r.observations, d.observations) && same_floats(r.actions, d.actions));
  return 0;
}
