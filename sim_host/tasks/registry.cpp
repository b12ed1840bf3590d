// Task registry: name -> scene file, task and expert constructors. Models are loaded
// once per process and shared (an mjModel is immutable once compiled).
#include <cstdio>
#include <map>
#include <mutex>

#include "tasks/panda_tasks.hpp"
#include "tasks/so101_tasks.hpp"

namespace dc {
namespace sim {
namespace {

struct Entry {
  const char* scene;
  std::unique_ptr<SimTask> (*task)(MjModelPtr);
  std::unique_ptr<Expert> (*expert)(MjModelPtr);
  bool so101 = false;  // an SO-101 scene: the servo rotor inertia goes into its model
};

const std::map<std::string, Entry>& entries() {
  static const std::map<std::string, Entry> e = {
      {"so101_pick_insert",
       {"so101_pick_insert.xml", [](MjModelPtr m) -> std::unique_ptr<SimTask> { return make_so101_pick_insert(std::move(m)); },
        make_so101_pick_insert_expert, true}},
      {"so101_catch_rolling",
       {"so101_catch_rolling.xml", [](MjModelPtr m) -> std::unique_ptr<SimTask> { return make_so101_catch_rolling(std::move(m)); },
        make_so101_catch_rolling_expert, true}},
      {"so101_usb_insert",
       {"so101_usb_insert.xml", [](MjModelPtr m) -> std::unique_ptr<SimTask> { return make_so101_usb_insert(std::move(m)); },
        make_so101_usb_insert_expert, true}},
      {"panda_insert_perturbed",
       {"panda_insert_perturbed.xml",
        [](MjModelPtr m) -> std::unique_ptr<SimTask> { return make_panda_insert_perturbed(std::move(m)); },
        make_panda_insert_perturbed_expert, false}},
  };
  return e;
}

MjModelPtr scene_model(const std::string& file, bool so101) {
  static std::mutex mutex;
  static std::map<std::string, MjModelPtr> cache;
  std::lock_guard<std::mutex> lock(mutex);
  auto it = cache.find(file);
  if (it != cache.end()) return it->second;
  std::string error;
  MjModelOwner owned = load_model_owned(models_dir() + "/" + file, &error);
  if (!owned) std::fprintf(stderr, "dreamchunk: cannot load %s\n", error.c_str());
  if (owned && so101) So101Plant::place_rotor_inertia(owned.get());
  MjModelPtr m(std::move(owned));
  cache[file] = m;
  return m;
}

}  // namespace

std::vector<std::string> task_names() {
  std::vector<std::string> names;
  for (const auto& e : entries()) names.push_back(e.first);
  return names;
}

std::unique_ptr<SimTask> make_task(const std::string& name) {
  auto it = entries().find(name);
  if (it == entries().end()) return nullptr;
  MjModelPtr m = scene_model(it->second.scene, it->second.so101);
  return m ? it->second.task(m) : nullptr;
}

std::unique_ptr<Expert> make_expert(const std::string& name) {
  auto it = entries().find(name);
  if (it == entries().end()) return nullptr;
  MjModelPtr m = scene_model(it->second.scene, it->second.so101);
  return m ? it->second.expert(m) : nullptr;
}

}  // namespace sim
}  // namespace dc
