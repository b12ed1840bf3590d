// Demonstration files (docs/demonstrations.md): a text header line, one line of JSON
// metadata, then float32 little-endian observations and actions of every step.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

namespace dc {
namespace sim {

struct DemoEpisode {
  std::uint64_t seed = 0;
  std::uint64_t start = 0;   // first step in the arrays
  std::uint64_t length = 0;  // steps
  bool success = false;
};

struct DemoSet {
  std::string task;
  int control_hz = 0;
  int obs_dim = 0;
  int action_dim = 0;
  double sigma_exposure = 0.0;  // sigma_e the expert was exposed to
  double backlash_deg = 0.0;
  std::uint64_t seed = 0;
  std::string observation_doc, action_doc;
  std::vector<DemoEpisode> episodes;
  std::vector<float> observations;  // steps x obs_dim
  std::vector<float> actions;       // steps x action_dim
};

// Both return false with *error set on failure (I/O, bad magic, sizes that disagree).
bool write_demos(const std::string& path, const DemoSet& demos, std::string* error);
bool read_demos(const std::string& path, DemoSet* demos, std::string* error);
// The same on an open stream (binary); `name` prefixes the error messages. The path
// versions open the file and call these.
bool write_demos(std::ostream& out, const std::string& name, const DemoSet& demos, std::string* error);
bool read_demos(std::istream& in, const std::string& name, DemoSet* demos, std::string* error);

}  // namespace sim
}  // namespace dc
