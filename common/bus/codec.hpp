#pragma once
// One codec per topic the clients read: the IDL sample (a DDS loan) to its domain type
// (bus/types.hpp), every member copied. The one place a member's name appears on the client
// side of the bus.
#include "bus/bus.hpp"
#include "bus/types.hpp"
#include "lmt.h"

namespace lmt::bus {

ControllerStatus decode(const lmt_ControllerStatus& s);
AxisState decode(const lmt_AxisState& s);
MirrorStatus decode(const lmt_MirrorStatus& s);
SimClock decode(const lmt_SimClock& s);
RecorderHealth decode(const lmt_RecorderHealth& h);
Weather decode(const lmt_Weather& w);
SkyReadout decode(const lmt_SkyReadout& s);
PointingModelState decode(const lmt_PointingModelState& s);
Event decode(const lmt_Event& e);
Event decode(const lmt_EventMark& m);
CommandAck decode(const lmt_CommandAck& a);
PlanState decode(const lmt_PlanState& p);
Alarm decode(const lmt_AlarmState& a);

/// The writer's side, for the daemon's own text (a string beyond its bound is cut, bus::put's
/// Oversize::truncate): lmt-telemetry publishes its health through it.
void encode(const RecorderHealth& h, lmt_RecorderHealth& out);
/// lmt-weather publishes through it (a source beyond its bound is cut).
void encode(const Weather& w, lmt_Weather& out);
/// lmt-ephemeris publishes the sky readout through it.
void encode(const SkyReadout& s, lmt_SkyReadout& out);
/// lmt-ephemeris publishes the pointing model in force through it (a name or model beyond its
/// bound is refused: ConfigError naming the field; a source is cut).
void encode(const PointingModelState& m, lmt_PointingModelState& out);
/// lmtctl plan publishes its progress through it (texts beyond their bound are cut).
void encode(const PlanState& p, lmt_PlanState& out);
/// lmt-axis-controller publishes its alarm list through it (texts beyond their bound are cut).
void encode(const Alarm& a, lmt_AlarmState& out);
/// An Event back into its sample (texts beyond their bound are cut): its JSON comes from the
/// IDL's reflection of the sample (client/format.cpp).
void encode(const Event& e, lmt_Event& out);

/// A char* member of a sample as a string ("" for null).
inline std::string str_or_empty(const char* s) { return s ? s : ""; }

}  // namespace lmt::bus
