// `dreamchunk train ...`: the training subcommands (libtorch builds only).
#pragma once

#include <CLI/CLI.hpp>

namespace dc {
namespace train {

void add_train_commands(CLI::App& app);
// One per trainer, registered on the `train` subcommand.
void add_train_policy_command(CLI::App* train);

}  // namespace train
}  // namespace dc
