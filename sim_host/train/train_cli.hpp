// `dreamchunk train ...`: the training subcommands (libtorch builds only).
#pragma once

#include <CLI/CLI.hpp>

namespace dc {
namespace train {

void add_train_commands(CLI::App& app);

}  // namespace train
}  // namespace dc
