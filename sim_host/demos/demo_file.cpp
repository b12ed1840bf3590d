#include "demos/demo_file.hpp"

#include <algorithm>
#include <cstring>
#include <fstream>
#include <limits>

#include <nlohmann/json.hpp>

namespace dc {
namespace sim {
namespace {
constexpr const char* kMagic = "DREAMCHUNK-DEMOS 1";
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "demo arrays are little-endian float32");

// Metadata values by type. An absent key leaves the default (0, "", false).
bool get_u64(const nlohmann::json& j, const char* key, std::uint64_t* out) {
  *out = 0;
  const auto it = j.find(key);
  if (it == j.end()) return true;
  if (!it->is_number_unsigned()) return false;  // a non-negative integer
  *out = it->get<std::uint64_t>();
  return true;
}
bool get_int(const nlohmann::json& j, const char* key, int* out) {
  *out = 0;
  const auto it = j.find(key);
  if (it == j.end()) return true;
  if (!it->is_number_integer()) return false;
  if (it->is_number_unsigned()) {
    const auto v = it->get<std::uint64_t>();
    if (v > static_cast<std::uint64_t>(std::numeric_limits<int>::max())) return false;
    *out = static_cast<int>(v);
    return true;
  }
  const auto v = it->get<std::int64_t>();
  if (v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max()) return false;
  *out = static_cast<int>(v);
  return true;
}
bool get_double(const nlohmann::json& j, const char* key, double* out) {
  *out = 0.0;
  const auto it = j.find(key);
  if (it == j.end()) return true;
  if (!it->is_number()) return false;
  *out = it->get<double>();
  return true;
}
bool get_string(const nlohmann::json& j, const char* key, std::string* out) {
  out->clear();
  const auto it = j.find(key);
  if (it == j.end()) return true;
  if (!it->is_string()) return false;
  *out = it->get<std::string>();
  return true;
}
bool get_bool(const nlohmann::json& j, const char* key, bool* out) {
  *out = false;
  const auto it = j.find(key);
  if (it == j.end()) return true;
  if (!it->is_boolean()) return false;
  *out = it->get<bool>();
  return true;
}

// count floats, read in bounded pieces: a header that claims more steps than the file
// holds fails at its end instead of allocating what it claims first.
bool read_floats(std::istream& f, std::uint64_t count, std::vector<float>* out) {
  constexpr std::uint64_t kPiece = 1u << 18;  // floats (1 MiB)
  out->clear();
  while (out->size() < count) {
    const std::size_t have = out->size();
    const auto n = static_cast<std::size_t>(std::min<std::uint64_t>(kPiece, count - have));
    out->resize(have + n);
    f.read(reinterpret_cast<char*>(out->data() + have), static_cast<std::streamsize>(n * sizeof(float)));
    if (!f) return false;
  }
  return true;
}

bool arrays_match(const DemoSet& d) {
  const std::uint64_t steps = d.action_dim > 0 ? d.actions.size() / static_cast<std::size_t>(d.action_dim) : 0;
  return d.obs_dim > 0 && d.action_dim > 0 && d.observations.size() == steps * static_cast<std::size_t>(d.obs_dim);
}
}  // namespace

bool write_demos(const std::string& path, const DemoSet& d, std::string* error) {
  if (!arrays_match(d)) {
    *error = "demo arrays do not match their dimensions";
    return false;
  }
  std::ofstream f(path, std::ios::binary);
  if (!f) {
    *error = "cannot write " + path;
    return false;
  }
  return write_demos(f, path, d, error);
}

bool write_demos(std::ostream& f, const std::string& path, const DemoSet& d, std::string* error) {
  const std::uint64_t steps = d.action_dim > 0 ? d.actions.size() / static_cast<std::size_t>(d.action_dim) : 0;
  if (!arrays_match(d)) {
    *error = "demo arrays do not match their dimensions";
    return false;
  }
  nlohmann::json meta;
  meta["task"] = d.task;
  meta["control_hz"] = d.control_hz;
  meta["obs_dim"] = d.obs_dim;
  meta["action_dim"] = d.action_dim;
  meta["sigma_exposure"] = d.sigma_exposure;
  meta["backlash_deg"] = d.backlash_deg;
  meta["seed"] = d.seed;
  meta["steps"] = steps;
  meta["observation"] = d.observation_doc;
  meta["action"] = d.action_doc;
  meta["episodes"] = nlohmann::json::array();
  for (const DemoEpisode& e : d.episodes)
    meta["episodes"].push_back({{"seed", e.seed}, {"start", e.start}, {"length", e.length}, {"success", e.success}});
  f << kMagic << '\n' << meta.dump() << '\n';
  f.write(reinterpret_cast<const char*>(d.observations.data()), static_cast<std::streamsize>(d.observations.size() * sizeof(float)));
  f.write(reinterpret_cast<const char*>(d.actions.data()), static_cast<std::streamsize>(d.actions.size() * sizeof(float)));
  if (!f) {
    *error = "write failed: " + path;
    return false;
  }
  return true;
}

bool read_demos(const std::string& path, DemoSet* d, std::string* error) {
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    *error = "cannot open " + path;
    return false;
  }
  return read_demos(f, path, d, error);
}

bool read_demos(std::istream& f, const std::string& path, DemoSet* d, std::string* error) {
  std::string magic, line;
  std::getline(f, magic);
  if (magic != kMagic) {
    *error = path + ": not a dreamchunk demonstration file";
    return false;
  }
  std::getline(f, line);
  const nlohmann::json meta = nlohmann::json::parse(line, nullptr, false);
  std::uint64_t steps = 0;
  const nlohmann::json* episodes = nullptr;
  // Every key is read by its type: a present key of another type (or an integer out of
  // range) is bad metadata, never an exception or a wrapped value.
  bool ok = meta.is_object() && meta.contains("steps") && get_u64(meta, "steps", &steps) &&
            get_string(meta, "task", &d->task) && get_int(meta, "control_hz", &d->control_hz) &&
            get_int(meta, "obs_dim", &d->obs_dim) && get_int(meta, "action_dim", &d->action_dim) &&
            get_double(meta, "sigma_exposure", &d->sigma_exposure) &&
            get_double(meta, "backlash_deg", &d->backlash_deg) && get_u64(meta, "seed", &d->seed) &&
            get_string(meta, "observation", &d->observation_doc) && get_string(meta, "action", &d->action_doc);
  if (ok && meta.contains("episodes")) {
    episodes = &meta.at("episodes");
    ok = episodes->is_array();
  }
  if (!ok) {
    *error = path + ": bad metadata";
    return false;
  }
  d->episodes.clear();
  if (episodes != nullptr) {
    for (const auto& e : *episodes) {
      DemoEpisode ep;
      if (!e.is_object() || !get_u64(e, "seed", &ep.seed) || !get_u64(e, "start", &ep.start) ||
          !get_u64(e, "length", &ep.length) || !get_bool(e, "success", &ep.success)) {
        *error = path + ": bad metadata";
        return false;
      }
      if (ep.start > steps || ep.length > steps - ep.start) {  // start + length > steps, without overflow
        *error = path + ": episode runs past the arrays";
        return false;
      }
      d->episodes.push_back(ep);
    }
  }
  if (d->obs_dim <= 0 || d->action_dim <= 0) {
    *error = path + ": bad dimensions";
    return false;
  }
  const auto obs_dim = static_cast<std::uint64_t>(d->obs_dim), action_dim = static_cast<std::uint64_t>(d->action_dim);
  if (steps > std::numeric_limits<std::uint64_t>::max() / sizeof(float) / (obs_dim + action_dim)) {
    *error = path + ": truncated arrays";  // more bytes than any file holds
    return false;
  }
  if (!read_floats(f, steps * obs_dim, &d->observations) || !read_floats(f, steps * action_dim, &d->actions)) {
    *error = path + ": truncated arrays";
    return false;
  }
  return true;
}

}  // namespace sim
}  // namespace dc
