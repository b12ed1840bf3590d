#include "run/plots.hpp"

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sys/stat.h>

namespace dc {
namespace sim {
namespace {

int column(const std::vector<std::string>& names, const std::string& name) {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<int>(i) + 1;  // gnuplot columns are 1-based
  return -1;
}

}  // namespace

bool write_plots(const std::string& dir, const TaskSpec& spec, const EpisodeResult& r,
                 std::vector<std::string>* files, std::string* error) {
  ::mkdir(dir.c_str(), 0755);
  const std::string csv = dir + "/trace.csv";
  {
    std::ofstream f(csv);
    if (!f) {
      *error = "cannot write " + csv;
      return false;
    }
    for (std::size_t i = 0; i < r.trace_names.size(); ++i) f << (i ? "," : "") << r.trace_names[i];
    f << "\n";
    const std::size_t w = r.trace_names.size();
    for (std::size_t row = 0; w > 0 && row < r.trace.size() / w; ++row) {
      for (std::size_t i = 0; i < w; ++i) {
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.6g", r.trace[row * w + i]);
        f << (i ? "," : "") << buf;
      }
      f << "\n";
    }
  }
  files->push_back(csv);
  const int t = column(r.trace_names, "t");
  const int cmd = column(r.trace_names, "servo_goal_deg"), meas = column(r.trace_names, "servo_measured_deg");
  const int rotor = column(r.trace_names, "servo_rotor_deg");
  const int ex = column(r.trace_names, "ee_x"), ey = column(r.trace_names, "ee_y");
  const int tx = column(r.trace_names, "target_x"), ty = column(r.trace_names, "target_y");
  const std::string gp = dir + "/plots.gp";
  {
    std::ofstream g(gp);
    g << "set datafile separator ','\nset key top left\nset grid\n"
      << "set terminal png noenhanced size 1000,600\n";
    if (t > 0 && cmd > 0 && meas > 0) {
      g << "set output '" << dir << "/servo.png'\n"
        << "set title '" << spec.name << ": servo goal vs measured (" << (r.success ? "success" : r.failure) << ")'\n"
        << "set xlabel 'time (s)'\nset ylabel 'angle (deg)'\n"
        << "plot '" << csv << "' every ::1 using " << t << ":" << cmd << " with steps title 'goal (command)', "
        << "'' every ::1 using " << t << ":" << meas << " with steps title 'measured (encoder)'";
      if (rotor > 0) g << ", '' every ::1 using " << t << ":" << rotor << " with lines title 'rotor side (before backlash)'";
      g << "\n";
      files->push_back(dir + "/servo.png");
    }
    if (ex > 0 && ey > 0 && tx > 0 && ty > 0) {
      g << "set output '" << dir << "/ee_path.png'\n"
        << "set title '" << spec.name << ": end effector path vs target (top view)'\n"
        << "set xlabel 'x (m)'\nset ylabel 'y (m)'\nset size ratio -1\n"
        << "plot '" << csv << "' every ::1 using " << ex << ":" << ey << " with lines title 'end effector', "
        << "'' every ::1 using " << tx << ":" << ty << " with points pt 7 ps 0.6 title 'target'\n";
      files->push_back(dir + "/ee_path.png");
    }
  }
  files->push_back(gp);
  return run_gnuplot(gp, false, error);
}

bool run_gnuplot(const std::string& script, bool quiet, std::string* error) {
  const std::string command = "gnuplot '" + script + "'" + (quiet ? " 2> /dev/null" : "");
  if (std::system(command.c_str()) != 0) {
    *error = "gnuplot failed (is gnuplot-nox installed?): " + command;
    return false;
  }
  return true;
}

}  // namespace sim
}  // namespace dc
