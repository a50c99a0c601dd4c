#pragma once
// lmt-axis-controller as a component (service/component.hpp): the mount's
// supervisor, its laws and commands, run by lmt-axis-controller alone and by
// lmt-drive beside the plant (axis_controller.cpp).
#include "service/component.hpp"

namespace lmt::daemons {

service::ComponentSpec axis_controller_component();

}  // namespace lmt::daemons
