#include "train/train_cli.hpp"

#include "train/policy_train.hpp"
#include "train/world_model_train.hpp"

namespace dc {
namespace train {

void add_train_commands(CLI::App& app) {
  CLI::App* train = app.add_subcommand("train", "Train models on demonstrations (libtorch) and export them to model files");
  train->require_subcommand(1);
  add_train_policy_command(train);
  add_world_model_command(train);
}

}  // namespace train
}  // namespace dc
