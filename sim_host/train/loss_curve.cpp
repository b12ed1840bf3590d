#include "train/loss_curve.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>

#include "run/plots.hpp"
#include "run/progress.hpp"

namespace dc {
namespace train {

void LossCurve::add(int step, const std::vector<double>& values) {
  steps_.push_back(step);
  values_.push_back(values);
}

double LossCurve::head_mean(int c, int n) const {
  const int k = std::min(n, rows());
  double s = 0;
  for (int i = 0; i < k; ++i) s += values_[static_cast<std::size_t>(i)][static_cast<std::size_t>(c)];
  return k > 0 ? s / k : 0.0;
}

double LossCurve::tail_mean(int c, int n) const {
  const int k = std::min(n, rows());
  double s = 0;
  for (int i = rows() - k; i < rows(); ++i) s += values_[static_cast<std::size_t>(i)][static_cast<std::size_t>(c)];
  return k > 0 ? s / k : 0.0;
}

bool LossCurve::write(const std::string& csv, const std::string& png, const std::string& title,
                      std::string* error) const {
  {
    std::ofstream f(csv);
    if (!f) {
      *error = "cannot write " + csv;
      return false;
    }
    f << "step";
    for (const std::string& c : columns_) f << "," << c;
    f << "\n";
    for (std::size_t r = 0; r < steps_.size(); ++r) {
      f << steps_[r];
      for (double v : values_[r]) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.6g", v);
        f << "," << buf;
      }
      f << "\n";
    }
  }
  if (png.empty()) return true;
  const std::string gp = png + ".gp";
  {
    std::ofstream g(gp);
    g << "set datafile separator ','\nset key top right\nset grid\n"
      << "set terminal png noenhanced size 1000,600\nset output '" << png << "'\nset title '" << title << "'\n"
      << "set xlabel 'step'\nset ylabel 'loss'\nset logscale y\nplot ";
    for (std::size_t c = 0; c < columns_.size(); ++c)
      g << (c ? ", " : "") << "'" << csv << "' every ::1 using 1:" << c + 2 << " with lines title '" << columns_[c] << "'";
    g << "\n";
  }
  if (!sim::run_gnuplot(gp, true, error)) return false;
  std::remove(gp.c_str());
  return true;
}

void print_progress(const std::string& what, int step, int total, const std::string& tail) {
  // One line per training run: a new run (name or length) starts a new line.
  static std::unique_ptr<sim::Progress> line;
  if (!line || line->what() != what || line->total() != total) line = std::make_unique<sim::Progress>(what, total);
  line->update(step, tail);
}

}  // namespace train
}  // namespace dc
