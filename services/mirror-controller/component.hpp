#pragma once
// lmt-mirror-controller as a component (service/component.hpp): the liquid
// mirror's spin law, run by lmt-mirror-controller alone and by lmt-drive beside
// the plant (mirror_controller.cpp).
#include "service/component.hpp"

namespace lmt::daemons {

service::ComponentSpec mirror_controller_component();

}  // namespace lmt::daemons
