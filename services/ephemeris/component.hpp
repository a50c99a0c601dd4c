#pragma once
// lmt-ephemeris as a component (service/component.hpp): the track manager on
// DDS, streaming each target's TrackReference ahead of the SimClock
// (services/ephemeris/ephemeris.cpp).
#include "service/component.hpp"

namespace lmt::daemons {

service::ComponentSpec ephemeris_component();

}  // namespace lmt::daemons
