#include "faults/limit_checker.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace dc {
namespace sim {

const char* limit_kind_name(LimitKind k) {
  switch (k) {
    case LimitKind::kPosition: return "position";
    case LimitKind::kVelocity: return "velocity";
    case LimitKind::kAcceleration: return "acceleration";
    case LimitKind::kJerk: return "jerk";
    case LimitKind::kNonFinite: return "non_finite";
    case LimitKind::kCount: break;
  }
  return "?";
}

std::uint64_t LimitCheckCounts::total() const {
  std::uint64_t t = 0;
  for (std::uint64_t v : violations) t += v;
  return t;
}

std::uint64_t LimitCheckCounts::lost_total() const {
  std::uint64_t t = 0;
  for (std::uint64_t v : lost_write) t += v;
  return t;
}

void LimitCheckCounts::add(const LimitCheckCounts& o) {
  samples += o.samples;
  lost_samples += o.lost_samples;
  for (int k = 0; k < static_cast<int>(LimitKind::kCount); ++k) {
    violations[k] += o.violations[k];
    lost_write[k] += o.lost_write[k];
    worst_ratio[k] = std::max(worst_ratio[k], o.worst_ratio[k]);
  }
}

LimitChecker::LimitChecker(LimitCheckConfig config) : cfg_(std::move(config)) {
  hist_.assign(cfg_.joints.size() * 3, 0.0);
  since_lost_.assign(cfg_.joints.size(), 1 << 20);
  have_.assign(cfg_.joints.size(), 0);
}

void LimitChecker::restart() {
  std::fill(have_.begin(), have_.end(), 0);
  std::fill(since_lost_.begin(), since_lost_.end(), 1 << 20);
}

void LimitChecker::restart_joint(int j) {
  have_[static_cast<std::size_t>(j)] = 0;
  since_lost_[static_cast<std::size_t>(j)] = 1 << 20;
}

void LimitChecker::flag(LimitKind kind, int joint, bool lost, double value, double limit) {
  if (lost) {
    ++counts_.lost_write[static_cast<int>(kind)];
    return;
  }
  ++counts_.violations[static_cast<int>(kind)];
  if (first_.size() < 8) {
    char line[160];
    std::snprintf(line, sizeof line, "%s joint %d sample %llu: %.6g (limit %.6g)", limit_kind_name(kind), joint,
                  static_cast<unsigned long long>(counts_.samples), value, limit);
    first_.emplace_back(line);
  }
}

void LimitChecker::push(const double* q, const bool* lost, const bool* valid) {
  ++counts_.samples;
  for (std::size_t j = 0; j < since_lost_.size(); ++j) {
    const bool l = lost != nullptr && lost[j];
    since_lost_[j] = l ? 0 : std::min(since_lost_[j] + 1, 1 << 20);
    if (l) ++counts_.lost_samples;
  }
  const int n = static_cast<int>(cfg_.joints.size());
  const double dt = cfg_.dt_s, e = cfg_.quantum;
  auto used = [&](int j) { return valid == nullptr || valid[j]; };
  bool finite = true;
  for (int j = 0; j < n; ++j) finite = finite && (!used(j) || std::isfinite(q[j]));
  if (!finite) {
    for (int j = 0; j < n; ++j)
      if (used(j) && !std::isfinite(q[j])) flag(LimitKind::kNonFinite, j, false, q[j], 0.0);
    return;  // not part of the history
  }
  for (int j = 0; j < n; ++j) {
    if (!used(j)) continue;
    const CheckedJoint& l = cfg_.joints[static_cast<std::size_t>(j)];
    int& have = have_[static_cast<std::size_t>(j)];
    double* h = &hist_[static_cast<std::size_t>(j) * 3];  // h[0] newest
    const double out = std::max(l.q_min - q[j], q[j] - l.q_max);
    if (out > e) flag(LimitKind::kPosition, j, false, q[j], q[j] < l.q_min ? l.q_min : l.q_max);
    if (out > 0) counts_.worst_ratio[static_cast<int>(LimitKind::kPosition)] =
        std::max(counts_.worst_ratio[static_cast<int>(LimitKind::kPosition)], out);
    // Differences with the history: first, second, third.
    struct Diff {
      int need;
      double value, limit, tol;
      LimitKind kind;
    };
    const Diff d[3] = {
        {1, have >= 1 ? q[j] - h[0] : 0.0, l.dq_max * dt, 2 * e, LimitKind::kVelocity},
        {2, have >= 2 ? q[j] - 2 * h[0] + h[1] : 0.0, l.ddq_max * dt * dt, 4 * e, LimitKind::kAcceleration},
        {3, have >= 3 ? q[j] - 3 * h[0] + 3 * h[1] - h[2] : 0.0, l.dddq_max * dt * dt * dt, 8 * e, LimitKind::kJerk},
    };
    for (const Diff& x : d) {
      if (have < x.need || x.limit <= 0.0) continue;
      const double a = std::fabs(x.value);
      const int k = static_cast<int>(x.kind);
      counts_.worst_ratio[k] = std::max(counts_.worst_ratio[k], a / x.limit);
      // A k-th difference spans this sample and the k before it: a lost one among them.
      const bool lost_in_span = since_lost_[static_cast<std::size_t>(j)] <= x.need;
      if (a > x.limit + x.tol)
        flag(x.kind, j, lost_in_span, a / std::pow(dt, x.need), x.limit / std::pow(dt, x.need));
    }
    h[2] = h[1];
    h[1] = h[0];
    h[0] = q[j];
    have = std::min(have + 1, 3);
  }
}

}  // namespace sim
}  // namespace dc
