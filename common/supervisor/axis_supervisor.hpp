#pragma once
// The mount's supervisor: the axis controller without transport. It holds the control laws
// (ControllerBank), the planned motions, the soft limits and the track, and decides each control
// step what the axes do. Inputs are plain values: the measured state, TrackReference samples,
// operator commands (through a CommandDesk) and the plant's liveliness; outputs are the torque
// command, the status, Events and acknowledgements. It has no DDS and no clock of its own: its
// time is the measured state's. lmt-axis-controller carries it on DDS; lmt-sim runs it in one
// process (docs/ARCHITECTURE.md §1: the same code path).
//
// Its modes are one state machine (State). Which changes of state exist is data
// (transitions.hpp: from-state -> allowed to-states, each with its reason), and enter() checks
// every change against it; a refused one brakes (FAULT, or ESTOP kept) and is logged critical
// (see there why that is the safe answer). What takes each transition, state x event -> new state
// [action]; "moving states" are slewing, parking, stopping, acquiring, tracking, holding,
// reference_lost:
//
//   any but estop, parked   slew (valid)            -> slewing         [plan; the previous slew SUPERSEDED]
//   any but estop, parked   park                    -> parking         [plan to limits.park_deg]
//   estop, parked           slew | park | stop      refused ("send 'reset' / 'unpark' first")
//   moving, at speed        stop                    -> stopping        [planned deceleration to rest]
//   idle, fault, at rest    stop                    -> holding         [hold where the mount is]
//   any                     estop                   -> estop           [brake; the plant latches it]
//   fault, estop            reset                   -> holding         [re-arm; hold where it is]
//   other                   reset                   refused ("nothing to reset")
//   tracking                offset                  tracking           [offset added to the track]
//   other                   offset                  refused ("only while tracking")
//   parked                  unpark                  -> holding
//   other                   unpark                  refused
//   any                     controller | gains      (same)             [law switched / reconfigured]
//   estop, parked           a new track             (same)             [track not followed]
//   other                   a new track             -> acquiring       [slew SUPERSEDED; re-arm a fault]
//   acquiring               reference covers now    acquiring          [join planned in error space]
//   acquiring               join cannot be planned  -> stopping        [Event acquire_failed]
//   acquiring               join ended              -> tracking
//   slewing                 motion ended            -> holding         [slew COMPLETE]
//   parking                 motion ended            -> parked          [park COMPLETE]
//   stopping                motion ended            -> holding
//   tracking                last sample passed      -> stopping        [Event track_complete]
//   tracking, acquiring     reference timed out     -> reference_lost  [planned stop; Event reference_lost]
//   tracking                track leaves the limits -> stopping        [Event target_set | soft_limit]
//   reference_lost          reference returns       -> acquiring       [Event reference_back]
//   moving                  soft-limit violation    -> fault           [brake; Event soft_limit]
//   moving                  plant watchdog fault    (re-planned)       [re-arm, Event recovered;
//                                                                       3 in 10 min, then -> fault
//                                                                       STALL, Event stall_fault;
//                                                                       re-planned again when the
//                                                                       plant releases (0.2 s)]
//   moving                  other plant fault, or   -> fault           [brake; wait for an operator]
//                           one the plant holds for
//                           an operator (escalated)
//   re-armed                plant still latched     -> fault           [Event plant_not_released;
//                           after 2 s                                   no more clear_fault]
//   moving                  plant restarted         (re-planned)       [Event plant_restarted]
//   (first state)           plant's estop latched   -> estop           [Event estop_latched]
//   (first state)           plant's watchdog fault  -> holding         [re-arm; Event recovered]
//   enabled, plant braked   (each step)             (same)             [answer: hold the measured state,
//                                                                       the law re-seeded on it]
//   enabled, brakes released (first step)           see below          [resume from the measured state]
//
// Bumpless brake release: while the plant's brakes hold the axes (Measured::braked, a latched
// fault, or this supervisor's last answer disabled them) and the supervisor is enabled, its
// answer holds the measured state: the reference is the measured position at rest and the law
// is activated afresh on it, seeded with the torque that holds it (ControllerBank::brake). The
// releasing command is therefore the hold, whatever law, switch or stale state came before. At
// the first step the brakes no longer hold the axes, what was being followed resumes from the
// measured state: a slew or park is planned again from it to its end, a stop has ended (at
// rest: holding where it is), a track is acquired again, a hold away from its position
// restores it by a planned motion.
//
// "Re-planned" re-plans what was being followed from the measured state: a track is acquired
// again; a slew, park, stop or hold slews again to where it was going. A scenario run (the
// paper's experiment, `direct_track`) starts in tracking and drives the law straight onto the
// track, without joins or re-planning.
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <unordered_set>

#include "astro/pointing_model.hpp"
#include "control/bank.hpp"
#include "control/load_twist.hpp"
#include "motion/limits.hpp"
#include "motion/profile.hpp"
#include "supervisor/command_desk.hpp"
#include "supervisor/fault.hpp"
#include "supervisor/plant_liveliness.hpp"
#include "supervisor/track.hpp"
#include "supervisor/track_acks.hpp"
#include "supervisor/transitions.hpp"
#include "tracking/plausible.hpp"

namespace lmt::supervisor {

/// idl ControllerMode: what operators see.
enum class Mode { idle, slewing, tracking, holding, fault };
const char* mode_name(Mode m);

/// idl EventSeverity.
enum class Severity { info, warning, error };

/// What the plant reports each step (idl AxisState, the fields the supervisor reads).
struct Measured {
  TimeNs t_ns = 0;
  std::uint64_t seq = 0;  ///< the plant's step k; the law runs at t = k h
  model::AxisState x;
  bool fault = false;
  FaultCode fault_code = FaultCode::none;
  std::string fault_reason;
  bool operator_needed = false;  ///< the plant's latch holds until an operator's re-arm it receives itself
  std::uint64_t commands_received = 0;  ///< by the plant, from any controller
  bool braked = false;  ///< the plant's brakes hold the axes (idl AxisState.braked)
};

/// The answer to one state (idl AxisCommand).
struct Drive {
  TimeNs t_ns = 0;
  std::uint64_t seq = 0;
  Eigen::Vector2d tau = Eigen::Vector2d::Zero();  ///< N m, |tau_i| <= u_max,i
  bool enable = false;       ///< false: the plant brakes the axes
  bool clear_fault = false;  ///< re-armed by an operator's command (or a recovery)
  bool estop = false;        ///< the operator's emergency stop, latched in the plant
};

/// idl ControllerStatus.
struct Status {
  TimeNs t_ns = 0;
  State state = State::idle;
  Mode mode = Mode::idle;
  std::string controller, target;
  Eigen::Vector2d q = Eigen::Vector2d::Zero(), qd = Eigen::Vector2d::Zero();
  Eigen::Vector2d ref = Eigen::Vector2d::Zero(), err_arcsec = Eigen::Vector2d::Zero();
  bool on_target = false;
  bool fault = false;  ///< the plant reports one
  std::string fault_reason;
  FaultCode fault_code = FaultCode::none;
  std::uint64_t steps = 0, switches = 0;
  bool parked = false, estop = false;
  Eigen::Vector2d offset_arcsec = Eigen::Vector2d::Zero();
  double eta_s = -1;           ///< the planned motion's remaining time, from its plan (-1: none planned)
  std::string motion_command;  ///< the slew / park command that motion answers ("" for a stop or a join)
  std::uint64_t track_id = 0;  ///< the track followed or being acquired (0: none)
  std::int64_t pointing_model_id = 0;  ///< the pointing model slews go through (set_pointing_model)
  std::string pointing_model;          ///< its name, or "none"
  /// The guiding accumulated on this track (`guide`, `jog`), on the sky: east (RA+), north (Dec+).
  Eigen::Vector2d guide_arcsec = Eigen::Vector2d::Zero();
};

/// What a track's command follows of a status (TrackAcks).
TrackProgress track_progress(const Status& s);

/// Where the supervisor's Events and status go (DDS in the daemon, a list in lmt-sim).
class Outputs {
 public:
  virtual ~Outputs() = default;
  virtual void event(TimeNs t_ns, Severity severity, const std::string& code, const std::string& text) = 0;
  virtual void status(const Status& status) = 0;
};

struct SupervisorConfig {
  model::TelescopeConfig telescope;
  control::ControllersConfig controllers;
  double step_s = 0.001;
  /// The paper's experiment (a scenario without a timeline): tracking from t = 0, the law
  /// driven straight onto the track, no join, no recovery, no re-planning.
  bool direct_track = false;
  /// false only for a scenario with "limits": false.
  bool limits = true;
  std::size_t stall_recoveries = 3;  ///< automatic recoveries from a stall ...
  double stall_window_s = 600.0;     ///< ... within this much time
  /// With a structural mode, the load-twist compensation (control::LoadTwist, a scenario's
  /// "load_twist_compensation"): while tracking, the law follows the track's reference plus the
  /// twist the tube's load leaves (ControllerStatus.ref stays the track's, err is against what
  /// the law follows). Empty: off (the paper's scenario).
  std::optional<control::LoadTwistConfig> load_twist;
  /// The mount's pointing model (site.json's "pointing_model"): a slew's az/alt are on the sky and
  /// go through its forward map to axis angles; park and the soft limits are axis angles. Empty: none.
  std::shared_ptr<const astro::PointingModel> pointing_model;
  /// The site's latitude (site.json): `guide` and `jog` turn RA/Dec into az/alt with it.
  double latitude_deg = 0;
};

class AxisSupervisor {
 public:
  /// Its commands are owned on `desk` (slew, stop, estop, reset, offset, park, unpark,
  /// controller, gains); acks go through the desk's sink.
  AxisSupervisor(const SupervisorConfig& config, const model::MountModel& model, CommandDesk& desk, Outputs& out);

  enum class Outcome {
    answered,      ///< `drive` holds the answer
    invalid,       ///< the state is not finite: not answered
    no_reference,  ///< the track does not cover this instant yet (wait and call again)
  };
  struct Step {
    Outcome outcome = Outcome::invalid;
    Drive drive;
  };
  /// One control step on state s. With `hold_without_reference` (realtime) a state the track
  /// does not cover yet is answered by holding where the mount is; without it (lockstep, batch)
  /// the answer waits: no_reference, and nothing of the step is done. A refused transition
  /// within it (transitions.hpp) is answered with the brakes on.
  Step step(const Measured& s, bool hold_without_reference);

  /// After this many refused samples in a row the current track cannot be followed: the mount
  /// stops (Event track_unfollowable) and the track is not followed again.
  static constexpr std::uint64_t kMaxRefusedInARow = 10;
  /// A TrackReference sample. An implausible one (tracking::PlausibleReference) is refused with
  /// an Event reference_refused; in its slot the track continues from its last valid sample.
  /// A refused transition within it (transitions.hpp) drops the sample (braked).
  void reference(const TrackSample& r);
  /// The plant's AxisState writers alive (liveliness, PlantLiveliness): a lost plant, and its
  /// return, are Events. `now_ns`: the caller's monotonic clock (only compared with own_stall's).
  void plant_liveliness(int alive, std::int64_t now_ns = 0);
  /// This controller itself was not running for gap_s (held by the OS, SIGSTOP): an Event
  /// controller_stalled that says so. The plant's liveliness may lapse as seen from here
  /// meanwhile; for kOwnStallGrace_s after it, a lapse is this stall, not a lost plant (a plant
  /// still not alive after that is reported lost).
  void own_stall(double gap_s, std::int64_t now_ns);
  /// The state followed cannot be believed (StateContinuity: it jumped): an ERROR Event
  /// `state_jump` (each jump), and the mount brakes in FAULT with `why` until an operator's
  /// command (in FAULT or ESTOP already, it stays braked with its first reason).
  void state_jump(const std::string& why);
  static constexpr double kOwnStallGrace_s = PlantLiveliness::kOwnStallGrace_s;
  /// A re-arm that the plant has not followed within this long is given up (no spinning on a
  /// latch that only an operator's re-arm, received by the plant itself, releases).
  static constexpr double kPlantReleaseTimeout_s = 2.0;

  /// The pointing model later slews go through (the ephemeris's PointingModelState, `id`); null or
  /// empty: none. A slew under way keeps the axis angles it was planned to.
  void set_pointing_model(std::shared_ptr<const astro::PointingModel> m, std::int64_t id);
  std::int64_t pointing_model_id() const { return pointing_model_id_; }

  State state() const { return state_; }
  Mode mode() const { return mode_of(state_); }
  const Status& status();
  const control::ControllerBank& bank() const { return bank_; }
  control::ControllerBank& bank() { return bank_; }
  /// The reference the last answer followed.
  const control::Reference& last_reference() const { return r_; }
  std::uint64_t steps() const { return steps_; }
  const Track& track() const { return track_; }
  const PlantLiveliness& plant_alive() const { return plant_alive_; }

 private:
  struct Motion {
    motion::JoinPlan plan;
    bool onto_track;
    std::string purpose;  ///< slew, park, stop, restore, acquire
  };

  static Mode mode_of(State s);
  bool enabled() const { return state_ != State::idle && state_ != State::fault && state_ != State::estop; }
  double t_law(const Measured& s) const { return static_cast<double>(s.seq) * config_.step_s; }
  double track_time(const Measured& s) const;
  std::optional<astro::ReferencePoint> track_point(const Measured& s);

  // the control step
  Step control_step(const Measured& s, bool hold_without_reference);
  Step braked_answer(const Measured& s);
  void take_reference(const TrackSample& r);
  std::optional<control::Reference> follow(const Measured& s);
  std::optional<control::Reference> follow_motion(const Measured& s);
  void first_state(const Measured& s);
  void plant_restarted(const Measured& s);
  bool recover_from_stall(const Measured& s);
  void replan(const Measured& s, const std::string& why);
  void resume_after_brakes(const Measured& s);

  // planned motion
  void refuse_reference(const TrackSample& r, const std::string& why);
  void begin_acquire(const std::string& why);
  bool start_acquire(const Measured& s);
  void plan_fixed(const Measured& s, const Eigen::Vector2d& to, const std::string& purpose);
  control::Reference begin_stop(const Measured& s, State then, const std::string& why);

  // operator commands, one handler each
  double do_slew(const std::string& id, const Json& args);
  void do_stop(const Json& args);
  void do_estop(const Json& args);
  void do_reset(const Json& args);
  void do_offset(const Json& args);
  double do_park(const std::string& id, const Json& args);
  void do_unpark(const Json& args);
  void do_controller(const Json& args);
  void do_gains(const Json& args);
  double do_guide(const std::string& id, const Json& args, const std::string& name);
  /// A guide's or jog's rate on either axis is at most this share of v_max_deg_s.
  static constexpr double kMaxCorrectionFraction = 0.1;
  const Measured& require_state() const;
  void require_movable(const std::string& what) const;
  /// az_deg, alt_deg: axis angles; `sky` names a slew's target on the sky (its status text) when
  /// a pointing model made the axis angles from it.
  double start_slew(const std::string& id, double az_deg, double alt_deg, State to_state, const std::string& sky = {});
  void end_slew_command(AckState state, const std::string& reason);
  void announce_replanned();

  // state and outputs
  /// The one way the state changes: checked against the table (transitions.hpp) first.
  void enter(State s, const std::string& why);
  /// Throws IllegalTransition after braking if the table has no state_ -> to.
  void require_transition(State to, const std::string& why);
  [[noreturn]] void refuse_transition(State to, const std::string& why);
  void latch_fault(FaultCode code, const std::string& why);
  void latch_estop(const std::string& why);
  void rearm(const std::string& by);
  void event(Severity severity, const std::string& code, const std::string& text);
  void publish_status();

  // guiding: corrections on the sky while tracking (guide, jog)
  /// Integrates the corrections under way up to law time t_s; answers those that ended.
  void advance_corrections(double t_s);
  /// Ends every correction under way with `state` (the sky offset reached stays for the track).
  void end_corrections(AckState state, const std::string& reason);
  /// What the track's reference gets added at axis angles q: the offset and the guiding turned
  /// into az/alt there (astro::sky_offset_frame); `rate`, if given, the corrections' az/alt rate.
  /// `frame`: the frame at q when the caller has it (guard_corrections' of this step), else computed.
  Eigen::Vector2d track_offset(const Eigen::Vector2d& q, Eigen::Vector2d* rate = nullptr,
                               const Eigen::Matrix2d* frame = nullptr) const;
  /// Each tracking step, before track_offset: where turning the guiding into az/alt would itself
  /// move the axes faster than kMaxCorrectionFraction of v_max (the frame's 1 / cos alt swinging
  /// near the zenith), or the frame is singular, the guiding is kept as a fixed az/alt offset from
  /// then on (folded into offset_, an Event guide_folded) and the corrections under way FAIL.
  void guard_corrections(const Eigen::Vector2d& q, double h_s);

  SupervisorConfig config_;
  std::int64_t pointing_model_id_ = 0;
  control::ControllerBank bank_;
  const model::MountModel& model_;
  std::optional<control::LoadTwist> load_twist_;
  motion::SoftLimits limits_;
  std::array<motion::AxisLimits, 2> limits_plan_;  ///< the planner's v, a, j per axis (rad)
  CommandDesk& desk_;
  Outputs& out_;
  RecoveryBudget stall_budget_;

  State state_ = State::idle;
  FaultCode fault_code_ = FaultCode::none;  ///< in fault / estop: what latched it
  Track track_;
  tracking::PlausibleReference plausible_;
  std::uint64_t refused_in_a_row_ = 0;
  std::unordered_set<std::uint64_t> ignored_tracks_;
  std::optional<Motion> motion_;  ///< slewing, parking, stopping, reference_lost (its stop), acquiring once planned
  Eigen::Vector2d hold_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d offset_ = Eigen::Vector2d::Zero();  ///< rad, added to the track's reference
  /// A `guide` or `jog` under way on one sky axis (0: east-west, 1: north-south).
  struct SkyCorrection {
    std::string id;           ///< its command (long: COMPLETE at its end)
    std::string name;         ///< guide or jog
    double rate_rad_s = 0;    ///< on the sky, signed: east and north positive
    double end_s = 0;         ///< law time
  };
  std::array<std::optional<SkyCorrection>, 2> corrections_;
  Eigen::Vector2d sky_offset_ = Eigen::Vector2d::Zero();  ///< rad on the sky (east, north), this track's
  double corrections_t_s_ = 0;  ///< the law time they are integrated to
  std::optional<Eigen::Matrix2d> frame_;  ///< the sky-to-axis frame at the last step (guard_corrections)
  std::string target_;
  std::string slew_command_;  ///< the slew or park in progress (answered COMPLETE when it ends)
  std::optional<Measured> last_;
  std::optional<TimeNs> first_state_ns_;
  TimeNs run_start_ns_ = 0;
  bool rearm_pending_ = false;        ///< ask the plant to clear its fault until it has
  std::optional<TimeNs> rearm_since_ns_;  ///< the plant's time the pending re-arm was first refused
  bool answered_enable_ = false;      ///< the last answer's enable
  bool release_pending_ = false;      ///< held by the brakes while enabled: resume when released
  bool plant_fault_seen_ = false;     ///< the plant's fault at the last step (logged on change)
  bool started_by_restart_ = false;   ///< the plant had been commanded before this supervisor started
  bool logged_extrapolation_ = false;
  PlantLiveliness plant_alive_;
  control::Reference r_;
  bool ref_valid_ = false;  ///< the last answer followed a real reference (not a stand-in hold)
  Eigen::Vector2d err_ = Eigen::Vector2d::Zero();
  std::uint64_t steps_ = 0, bad_states_ = 0, old_samples_ = 0;
  Status status_;

  friend struct AxisSupervisorProbe;  ///< tests/unit/test_transitions.cpp: every pair of the table
};

}  // namespace lmt::supervisor
