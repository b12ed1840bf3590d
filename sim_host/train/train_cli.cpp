#include "train/train_cli.hpp"

namespace dc {
namespace train {

void add_train_commands(CLI::App& app) {
  CLI::App* train = app.add_subcommand("train", "Train models on demonstrations (libtorch) and export them to model files");
  train->require_subcommand(1);
}

}  // namespace train
}  // namespace dc
