#pragma once
// indi_lmt_telescope: the LMT as an INDI telescope (libindi 1.9.9, INDI::Telescope). It is a client
// of the stack like lmtctl: OperatorCommands built by common/client, acks and status through
// StackLink, read only in ReadScopeStatus() (the poll). How INDI's properties map onto the
// stack's commands and states: services/indi/README.md.
#include <indiguiderinterface.h>
#include <inditelescope.h>

#include <map>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "astro/observer.hpp"
#include "client/command.hpp"
#include "model/params.hpp"
#include "client/mount_remote.hpp"

namespace lmt::indi {

class LmtTelescope : public INDI::Telescope, public INDI::GuiderInterface {
 public:
  LmtTelescope();

  const char* getDefaultName() override;
  bool initProperties() override;
  bool updateProperties() override;
  void ISGetProperties(const char* dev) override;
  bool ISNewNumber(const char* dev, const char* name, double values[], char* names[], int n) override;
  bool ISNewSwitch(const char* dev, const char* name, ISState* states, char* names[], int n) override;
  bool ISNewText(const char* dev, const char* name, char* texts[], char* names[], int n) override;

 protected:
  bool Connect() override;
  bool Disconnect() override;
  bool ReadScopeStatus() override;
  bool Abort() override;
  bool updateLocation(double latitude, double longitude, double elevation) override;
  bool updateTime(ln_date* utc, double utc_offset) override;
  // Manual motion (TELESCOPE_MOTION_NS/WE at TELESCOPE_SLEW_RATE): `jog`.
  bool MoveNS(INDI_DIR_NS dir, TelescopeMotionCommand command) override;
  bool MoveWE(INDI_DIR_WE dir, TelescopeMotionCommand command) override;
  // Guiding (TELESCOPE_TIMED_GUIDE_NS/WE at GUIDE_RATE): `guide`.
  IPState GuideNorth(uint32_t ms) override;
  IPState GuideSouth(uint32_t ms) override;
  IPState GuideEast(uint32_t ms) override;
  IPState GuideWest(uint32_t ms) override;

 private:
  /// What a command sent was for: how its acks change the properties.
  enum class Purpose { Goto, Horizontal, StopAtTarget, Abort, Park, Unpark, TrackOff, Law, Estop, Reset, Offset,
                       MirrorFocus, MirrorStop, Sync, GuideNS, GuideWE, JogNS, JogWE, JogStop };
  struct Pending {
    Purpose purpose;
    std::string name;  ///< the OperatorCommand's name
    bool superseded = false;  ///< an abort (or a newer motion) interrupted it: its FAILED is expected
  };
  /// The target of the last EQUATORIAL_EOD_COORD goto (or TRACK_ON).
  struct GotoTarget {
    astro::RaDec jnow, icrs;
    bool keep_tracking = true;  ///< TRACK; SLEW stops on arrival
    bool arrived = false;
    bool stopping = false;  ///< SLEW: the stop on arrival was sent
  };

  std::optional<GotoTarget> synced_;  ///< a SYNC sent, not yet answered

  // The stack's side.
  bool send(Purpose purpose, const std::function<client::Plan()>& make, const char* property);
  void handle_ack(const bus::CommandAck& a);
  void handle_event(const bus::Event& e);
  void stack_lost();
  void update_state();
  void update_readouts();
  void start_track(const astro::RaDec& jnow, bool keep_tracking);
  void sync(const astro::RaDec& jnow);
  /// A guide pulse (`guide`) or a jog (`jog`; 0 ms: its release) on the sky.
  IPState pulse(Purpose purpose, const char* direction, double ms, double rate, const char* property);
  void supersede_motion();

  // Properties.
  void publish(INumberVectorProperty& p);
  void publish(ISwitchVectorProperty& p);
  void publish(ITextVectorProperty& p);
  void publish(ILightVectorProperty& p);
  /// A message naming the first element of a write that is unknown, not finite or outside its
  /// [min, max]; nullopt when every value is fine.
  static std::optional<std::string> bad_values(const INumberVectorProperty& p, const double values[], char* names[],
                                                int n);
  void refuse(INumberVectorProperty& p, const std::string& why);
  void refuse(ISwitchVectorProperty& p, const std::string& why);

  // Configuration of the stack (its config directory: LMT_CONFIG, default deploy/config).
  std::string config_error_;
  astro::Site site_;
  model::MountLimits limits_;
  std::unique_ptr<astro::ErfaObserver> observer_;
  astro::EopWarnings eop_warnings_;  ///< site.json's eop_file not covering the readback: said once

  std::unique_ptr<client::MountRemote> link_;
  bool stack_alive_ = false;
  std::map<std::string, Pending> pending_;
  std::optional<GotoTarget> goto_;
  std::optional<std::string> eq_alert_;  ///< the reason EQUATORIAL_EOD_COORD shows Alert (until the next command)
  bool estop_seen_ = false, fault_seen_ = false;
  std::map<std::string, std::string> last_sent_;  ///< per property: what was last sent to clients

  ITextVectorProperty BusTP;
  IText BusT[2]{};
  INumber GuideRateN[2];
  INumberVectorProperty GuideRateNP;  ///< GUIDE_RATE: WE, NS in multiples of the sidereal rate
  INumberVectorProperty HorizontalNP;
  INumber HorizontalN[2];
  ISwitchVectorProperty LawSP;
  ISwitch LawS[6];  ///< one per control::controller_names()
  ISwitchVectorProperty SafetySP;
  ISwitch SafetyS[2];
  INumberVectorProperty OffsetNP;
  INumber OffsetN[2];
  INumberVectorProperty MirrorTargetNP;
  INumber MirrorTargetN[1];
  ISwitchVectorProperty MirrorStopSP;
  ISwitch MirrorStopS[1];
  INumberVectorProperty MirrorNP;
  INumber MirrorN[4];
  ILightVectorProperty MirrorReadyLP;
  ILight MirrorReadyL[1];
  INumberVectorProperty LoopNP;
  INumber LoopN[5];
  ITextVectorProperty StateTP;
  IText StateT[5]{};
  ITextVectorProperty EventTP;
  IText EventT[5]{};
};

}  // namespace lmt::indi
