#pragma once
// The participant and every topic of idl/lmt.idl for one daemon, created in one place.
#include <string>

#include "dds/dds.hpp"
#include "dds/qos.hpp"
#include "lmt.h"

namespace lmt::service {

/// A const std::string as the char* the generated C types hold (never written through).
inline char* c_str(const std::string& s) { return const_cast<char*>(s.c_str()); }

struct Bus {
  explicit Bus(int domain, bool realtime)
      : participant(domain),
        realtime(realtime),
        axis_state(participant, lmt_AxisState_desc, "AxisState", dds::qos::axis_state(realtime)),
        axis_command(participant, lmt_AxisCommand_desc, "AxisCommand", dds::qos::axis_command()),
        track_reference(participant, lmt_TrackReference_desc, "TrackReference", dds::qos::track_reference()),
        controller_status(participant, lmt_ControllerStatus_desc, "ControllerStatus", dds::qos::status()),
        operator_command(participant, lmt_OperatorCommand_desc, "OperatorCommand", dds::qos::command()),
        command_ack(participant, lmt_CommandAck_desc, "CommandAck", dds::qos::command()),
        sim_clock(participant, lmt_SimClock_desc, "SimClock", dds::qos::sim_clock()),
        mirror_state(participant, lmt_MirrorState_desc, "MirrorState", dds::qos::axis_state(realtime)),
        mirror_command(participant, lmt_MirrorCommand_desc, "MirrorCommand", dds::qos::axis_command()),
        mirror_status(participant, lmt_MirrorStatus_desc, "MirrorStatus", dds::qos::status()),
        event(participant, lmt_Event_desc, "Event", dds::qos::events()),
        event_mark(participant, lmt_EventMark_desc, "EventMark", dds::qos::event_marks()),
        recorder_health(participant, lmt_RecorderHealth_desc, "RecorderHealth", dds::qos::recorder_health()) {}

  dds::Participant participant;
  bool realtime;
  dds::Topic<lmt_AxisState> axis_state;
  dds::Topic<lmt_AxisCommand> axis_command;
  dds::Topic<lmt_TrackReference> track_reference;
  dds::Topic<lmt_ControllerStatus> controller_status;
  dds::Topic<lmt_OperatorCommand> operator_command;
  dds::Topic<lmt_CommandAck> command_ack;
  dds::Topic<lmt_SimClock> sim_clock;
  dds::Topic<lmt_MirrorState> mirror_state;      ///< QoS as AxisState
  dds::Topic<lmt_MirrorCommand> mirror_command;  ///< QoS as AxisCommand
  dds::Topic<lmt_MirrorStatus> mirror_status;    ///< QoS as ControllerStatus
  dds::Topic<lmt_Event> event;
  dds::Topic<lmt_EventMark> event_mark;  ///< the first and the latest Event of each code
  dds::Topic<lmt_RecorderHealth> recorder_health;  ///< lmt-telemetry's own health
};

}  // namespace lmt::service
