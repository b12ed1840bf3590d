// The quick fault study (`dreamchunk faults --quick`, docs/faults.md): every (task, scenario)
// cell, 3 episodes at seed 1, the firmware's tick path with the safety filter and the
// supervisor. Asserted: 0 limit violations and 0 missed ticks in simulated time in every cell
// except the known findings below, each written up in docs/faults.md ("Findings"). A known
// finding may show in some of its cells and not others (it depends on the arm's pose when it
// happens); when none of them shows any more, the finding is fixed: this test then fails and
// says so, and the entry goes.
#include <doctest/doctest.h>

#include <set>
#include <string>
#include <utility>

#include "faults/fault_study.hpp"

using namespace dc::sim;

namespace {

// Finding 1 (fixed): a resume after a supervisor hold or fault restarted the safety filter
// from the measured joints while the servos held the last goal (a gripper closed on an
// object got a goal step); the SO-101 now continues from the held goal, and back from a
// fault from the goals read back (ControlLoop::set_resume_from_command, resume_at). Its
// cells are checked like every other.
// Finding 2: 200 ms bus-off bursts outlast the motors' 100 ms communication timeout.
bool known_finding(const std::string& task, const std::string& scenario) {
  return task == "panda_insert_perturbed" && scenario == "can_bus_off_200ms";
}

}  // namespace

TEST_CASE("quick fault study: no limit violation and no missed tick outside the known findings") {
  FaultStudyConfig c;
  c.episodes = 3;
  c.seed = 1;
  c.jobs = 2;
  c.progress = false;
  c.models_dir = DC_SHIPPED_MODELS_DIR;
  FaultStudyResult r;
  std::string error;
  REQUIRE_MESSAGE(run_fault_study(c, &r, &error), error);
  CHECK(r.cells.size() == 34);  // 3 SO-101 tasks x 9 scenarios + the Panda x 7
  std::uint64_t known = 0;
  for (const FaultCell& cell : r.cells) {
    INFO(cell.task << " / " << cell.scenario);
    CHECK(cell.episodes == 3);
    CHECK(cell.limits.samples > 0);
    if (known_finding(cell.task, cell.scenario)) {
      known += cell.limits.total() + cell.missed_ticks;
      if (cell.limits.total() + cell.missed_ticks > 0)
        MESSAGE("known finding: " << cell.task << " / " << cell.scenario << ": " << cell.limits.total()
                                  << " violations, " << cell.missed_ticks << " missed ticks");
      continue;
    }
    CHECK(cell.limits.total() == 0);
    CHECK(cell.missed_ticks == 0);
  }
  CHECK_MESSAGE(known > 0, "the known findings no longer show: remove them from known_finding() and docs/faults.md");
}
