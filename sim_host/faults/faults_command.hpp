// `dreamchunk faults` (docs/faults.md): the fault-injection study's command line.
#pragma once

namespace CLI {
class App;
}

namespace dc {
namespace sim {

void add_faults_command(CLI::App& app);

}  // namespace sim
}  // namespace dc
