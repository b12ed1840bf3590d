#include "run/progress.hpp"

#include <unistd.h>

#include <cstdio>

namespace dc {
namespace sim {

Progress::Progress(std::string what, int total) : what_(std::move(what)), total_(total), tty_(isatty(2) != 0) {}

void Progress::update(int done, const std::string& tail) {
  std::lock_guard<std::mutex> lock(mutex_);
  const int bucket = total_ > 0 ? done * 10 / total_ : 10;
  if (!tty_ && bucket == last_bucket_ && done < total_) return;
  last_bucket_ = bucket;
  const int width = 30, filled = total_ > 0 ? (done >= total_ ? width : done * width / total_) : width;
  std::fprintf(stderr, "%s%s [%s%s] %d/%d  %s%s", tty_ ? "\r" : "", what_.c_str(),
               std::string(static_cast<std::size_t>(filled), '#').c_str(),
               std::string(static_cast<std::size_t>(width - filled), '.').c_str(), done, total_, tail.c_str(),
               tty_ ? "   " : "\n");
  if (tty_ && done >= total_) std::fprintf(stderr, "\n");
  std::fflush(stderr);
}

}  // namespace sim
}  // namespace dc
