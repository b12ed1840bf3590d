// The Linux firmwares' run-time pieces around the control loop, shared by dreamchunk-so101
// and dreamchunk-arm7 (docs/deployment.md):
//   PolicyThread     all policy I/O and inference, outside the tick, at normal priority
//   lockstep_wait    with --lockstep, the batch due at this phase is waited for before a tick
//   EpisodeGate      the execution cycle restarted at each new episode of the object sensor
//   print_policy_counters, sleep_until_us, percentile
#pragma once

#include <errno.h>
#include <sched.h>
#include <time.h>

#include <pthread.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <thread>

#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/firmware/policy_service.hpp"
#include "dreamchunk/firmware/supervisor.hpp"
#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/posix/udp_object_sensor.hpp"
#include "dreamchunk/rng.hpp"

namespace dc {
namespace firmware {
namespace linux_fw {

// The policy thread: serve_once() in a loop until stop(), SCHED_OTHER even when the tick
// runs at SCHED_FIFO.
template <class Caps>
class PolicyThread {
 public:
  PolicyThread(PolicyChannel<Caps>& channel, hal::PolicyLink& link, std::uint32_t deadline_us, const hal::Clock& clock)
      : channel_(channel), link_(link), deadline_us_(deadline_us), clock_(clock) {
    worker_ = std::thread([this]() {
      sched_param sp{};
      pthread_setschedparam(pthread_self(), SCHED_OTHER, &sp);
      while (!stop_.load(std::memory_order_relaxed))
        if (!channel_.serve_once(link_, deadline_us_, clock_)) std::this_thread::sleep_for(std::chrono::microseconds(50));
    });
  }
  ~PolicyThread() { stop(); }
  PolicyThread(const PolicyThread&) = delete;
  PolicyThread& operator=(const PolicyThread&) = delete;
  void stop() {
    stop_.store(true);
    if (worker_.joinable()) worker_.join();
  }

 private:
  PolicyChannel<Caps>& channel_;
  hal::PolicyLink& link_;
  std::uint32_t deadline_us_;
  const hal::Clock& clock_;
  std::atomic<bool> stop_{false};
  std::thread worker_;
};

// --lockstep: the simulator owns time, so the batch due at this phase is waited for before
// the tick starts (bounded by the batch deadline + 100 ms), as `dreamchunk eval` hands it
// over d ticks after its request. Counts the waits and the waits that ran out.
template <class Source>
void lockstep_wait(const Source& source, const hal::Clock& clock, std::uint32_t deadline_us, std::uint32_t* waits,
                   std::uint32_t* timeouts) {
  if (!source.next_tick_needs_batch()) return;
  ++*waits;
  const std::uint64_t until = clock.now_us() + deadline_us + 100000u;
  while (source.next_tick_needs_batch() && clock.now_us() < until) std::this_thread::sleep_for(std::chrono::microseconds(20));
  if (source.next_tick_needs_batch()) ++*timeouts;
}

// The bench's episodes come with the object sensor's frames (servo-emu / can-emu --task, or
// a tracker that sends them, docs/hil.md): a new episode index is a scene reset, and a run
// with --ticks 0 ends when the sensor reports every episode done.
using Sensor = hal::posix::UdpObjectSensor;
inline bool all_episodes_done(const Sensor& s) {
  return s.have_frame() && s.state() == hal::posix::sensor_wire::EpisodeState::kDoneAll;
}

// The action source the control loop sees: the execution cycle through the policy
// channel, restarted whenever the scene is reset (a new episode). Its generators are
// seeded from the episode's seed as `dreamchunk eval` seeds them (split_seed(seed, 1) for
// Random Switch, (seed, 2) for the on-board policy's noise), so an on-board bench run
// draws what eval draws.
//
// Paused (the board holds after a fault: set_paused(true)), it gives no action and the
// cycle does not tick: its pool was planned for a motion the hold stopped. When the pause
// ends the cycle restarts from the observation of that tick (a fresh request at phase 0),
// so the task resumes from where the arm is.
template <class Caps, class Model>
class EpisodeGate final : public ActionSource {
 public:
  using Source = CycleActionSource<Caps, ExecutionCycle<Caps, Model>>;
  EpisodeGate(Source& source, Model* model, const CycleConfig& config, const Sensor* feed)
      : source_(source), model_(model), config_(config), feed_(feed) {}
  bool act(const float* obs, int obs_dim, float* action, int action_dim) override {
    if (feed_ != nullptr && feed_->have_frame() && (!seen_ || feed_->episode() != episode_)) {
      seen_ = true;
      episode_ = feed_->episode();
      seed_ = feed_->seed();
      restart();
      ++resets_;
      stale_ = false;
      if (listener_ != nullptr) listener_->scene_reset();
    }
    if (paused_) {
      ++paused_ticks_;
      return false;
    }
    if (stale_) {
      restart();
      ++resumes_;
      stale_ = false;
      if (listener_ != nullptr) listener_->resumed();  // the arm is where the hold left it
    }
    return source_.act(obs, obs_dim, action, action_dim);
  }
  // Told at every scene reset and resume (the control loop's safety filter restarts there).
  void set_listener(SceneResetListener* listener) { listener_ = listener; }
  void set_paused(bool paused) {
    if (paused && !paused_) stale_ = true;
    paused_ = paused;
  }
  std::uint32_t resets() const { return resets_; }
  std::uint32_t resumes() const { return resumes_; }          // cycle restarts after a pause
  std::uint32_t paused_ticks() const { return paused_ticks_; }
  std::uint32_t episode() const { return episode_; }

 private:
  void restart() {
    CycleConfig c = config_;
    if (seen_) c.seed = split_seed(seed_, 1);
    source_.restart(c, model_, seen_ ? split_seed(seed_, 2) : 0);
  }

  Source& source_;
  Model* model_;
  CycleConfig config_;
  const Sensor* feed_;
  SceneResetListener* listener_ = nullptr;
  bool seen_ = false;
  bool paused_ = false;
  bool stale_ = false;  // paused since the last restart: restart when the pause ends
  std::uint64_t seed_ = 0;
  std::uint32_t episode_ = 0;
  std::uint32_t resets_ = 0, resumes_ = 0, paused_ticks_ = 0;
};

inline void print_policy_counters(const PolicyCounters& pc, std::uint32_t served) {
  std::printf(" policy_requests=%u policy_served=%u batches=%u submitted=%u stale_batches=%u rejected_batches=%u "
              "round_trip_us_max=%u round_trip_us_mean=%.0f",
              pc.requests_posted, served, pc.batches_received, pc.batches_submitted, pc.stale_batches,
              pc.rejected_by_cycle, pc.max_round_trip_us,
              pc.batches_received ? static_cast<double>(pc.round_trip_us_sum) / pc.batches_received : 0.0);
  for (int s = 1; s < kPolicyStatusCount; ++s)
    if (pc.failed[s] > 0)
      std::printf(" policy_%s=%u", hal::policy_status_name(static_cast<hal::PolicyStatus>(s)), pc.failed[s]);
}

// The supervisor's counters as the firmwares' summary line gives them (docs/supervisor.md).
inline void print_supervisor_counters(const Supervisor& sup) {
  const SupervisorCounters& c = sup.counters();
  std::printf(" supervisor_state=%s supervisor_cause=%s supervisor_transitions=%u supervisor_safe_holds=%u "
              "supervisor_faults=%u supervisor_recoveries=%u supervisor_recovery_ticks_last=%u "
              "supervisor_recovery_ticks_max=%u",
              supervisor_state_name(sup.state()), fault_cause_name(sup.cause()), c.transitions, c.safe_holds,
              c.faults, c.recoveries, c.last_recovery_ticks, c.max_recovery_ticks);
  for (int i = 0; i < kSupervisorStateCount; ++i)
    std::printf(" supervisor_ticks_%s=%u", supervisor_state_name(static_cast<SupervisorState>(i)), c.state_ticks[i]);
  for (int i = 1; i < kFaultCauseCount; ++i)
    std::printf(" supervisor_%s=%u", fault_cause_name(static_cast<FaultCause>(i)), c.entries[i]);
}

inline void sleep_until_us(std::uint64_t t_us) {
  timespec ts{static_cast<time_t>(t_us / 1000000u), static_cast<long>(t_us % 1000000u) * 1000L};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

// The p-quantile of v[0..n) (sorts v).
inline std::uint32_t percentile(std::uint32_t* v, int n, double p) {
  if (n == 0) return 0;
  std::sort(v, v + n);
  int k = static_cast<int>(std::ceil(p * n)) - 1;
  k = k < 0 ? 0 : (k >= n ? n - 1 : k);
  return v[k];
}

}  // namespace linux_fw
}  // namespace firmware
}  // namespace dc
