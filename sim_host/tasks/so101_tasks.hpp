// Constructors of the SO-101 tasks and their experts (one file per task).
#pragma once

#include <memory>

#include "tasks/so101_task.hpp"

namespace dc {
namespace sim {

std::unique_ptr<So101Task> make_so101_pick_insert(MjModelPtr model);
std::unique_ptr<Expert> make_so101_pick_insert_expert(MjModelPtr model);
std::unique_ptr<So101Task> make_so101_catch_rolling(MjModelPtr model);
std::unique_ptr<Expert> make_so101_catch_rolling_expert(MjModelPtr model);
std::unique_ptr<So101Task> make_so101_usb_insert(MjModelPtr model);
std::unique_ptr<Expert> make_so101_usb_insert_expert(MjModelPtr model);

}  // namespace sim
}  // namespace dc
