// One progress line for the host tools (episodes of sim/collect/eval, training steps):
// a live line on a terminal, and in a log (stderr not a terminal) one line per tenth of
// the work plus the last. Thread-safe.
#pragma once

#include <mutex>
#include <string>

namespace dc {
namespace sim {

class Progress {
 public:
  Progress(std::string what, int total);
  // done of total; tail is printed after the counts (e.g. "success 12").
  void update(int done, const std::string& tail);
  const std::string& what() const { return what_; }
  int total() const { return total_; }

 private:
  std::string what_;
  int total_;
  bool tty_;
  int last_bucket_ = -1;
  std::mutex mutex_;
};

}  // namespace sim
}  // namespace dc
