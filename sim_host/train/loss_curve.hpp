// Training curves: one CSV row per logged step (step, then one column per loss term) and
// a PNG of every column against the step through gnuplot (log scale on y).
#pragma once

#include <string>
#include <vector>

namespace dc {
namespace train {

class LossCurve {
 public:
  explicit LossCurve(std::vector<std::string> columns) : columns_(std::move(columns)) {}
  void add(int step, const std::vector<double>& values);
  // Writes `csv`; renders `png` if not empty. False with *error on failure.
  bool write(const std::string& csv, const std::string& png, const std::string& title, std::string* error) const;
  // Mean of column c over the first / last `n` logged rows (loss-falls checks).
  double head_mean(int c, int n) const;
  double tail_mean(int c, int n) const;
  int rows() const { return static_cast<int>(steps_.size()); }

 private:
  std::vector<std::string> columns_;
  std::vector<int> steps_;
  std::vector<std::vector<double>> values_;
};

// "\r<what> [#####.....] step/total  loss ..." on stderr, a newline at the end.
void print_progress(const std::string& what, int step, int total, const std::string& tail);

}  // namespace train
}  // namespace dc
