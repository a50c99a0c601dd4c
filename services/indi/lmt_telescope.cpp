#include "lmt_telescope.hpp"

#include <indicom.h>
#include <indilogger.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <thread>

#include "client/format.hpp"
#include "mirror/spin_control.hpp"
#include "dds/dds.hpp"
#include "dds/security.hpp"
#include "service/notify.hpp"
#include "util/clock.hpp"
#include "util/config.hpp"
#include "util/log.hpp"

namespace lmt::indi {
namespace {

constexpr double kDeg = M_PI / 180.0;
constexpr double kArcsec = kDeg / 3600.0;
constexpr std::int64_t kMs = 1'000'000;
/// No ControllerStatus for this long: the stack is gone (it publishes at about 10 Hz; a loaded host
/// has stalled the daemons for over 2 s here).
constexpr std::int64_t kStackLostNs = 5000 * kMs;
/// How long Connect() waits for the first ControllerStatus.
constexpr std::int64_t kConnectWaitNs = 5000 * kMs;
/// A goto has arrived when the controller tracks, on target, a reference this close to the target's place.
constexpr double kArrivedRad = 60 * kArcsec;

constexpr int kNumLaws = 6;  // control::controller_names(), in order
const char* const kLaws[kNumLaws] = {"tida-pbc", "idc", "nbc-stsm", "tida-pbc-i", "idc-i", "nbc-stsm-d"};
const char* const kLawElements[kNumLaws] = {"TIDA_PBC", "IDC", "NBC_STSM", "TIDA_PBC_I", "IDC_I", "NBC_STSM_D"};
const char* const kLmtTab = "LMT";
/// TELESCOPE_SLEW_RATE's four rates as multiples of the sidereal rate (`jog`'s rate, at most 64).
constexpr double kJogRates[4] = {1, 8, 32, 64};
/// A manual motion ends when released, or after this long (the jog's bound).
constexpr double kJogTimeoutMs = 10000;
/// A client's GEOGRAPHIC_COORD within this of the stack's site is its site (KStars's city list
/// gives arcminutes: 0.0167 deg; 0.02 deg is 2.2 km of latitude), in latitude, longitude and height.
constexpr double kSiteToleranceDeg = 0.02;
constexpr double kSiteToleranceM = 500;
const char* const kMirrorTab = "Mirror";

std::string env_or(const char* name, const char* fallback) {
  const char* v = std::getenv(name);
  return v != nullptr && *v != '\0' ? v : fallback;
}

/// UTC as INDI's TIME_UTC writes it: ISO 8601 without a zone.
std::string indi_utc(TimeNs t) {
  std::string s = format_utc_iso8601(t, 0);
  if (!s.empty() && s.back() == 'Z') s.pop_back();
  return s;
}

const char* state_name(IPState s) { return pstateStr(s); }

}  // namespace

LmtTelescope::LmtTelescope() {
  setVersion(1, 0);
  setTelescopeConnection(CONNECTION_NONE);
  // SYNC: an index correction of the stack's pointing model (pointing-sync; see README).
  // Four slew rates (Guide, Centering, Find, Max: kJogRates times sidereal) for manual motion.
  SetTelescopeCapability(TELESCOPE_CAN_GOTO | TELESCOPE_CAN_SYNC | TELESCOPE_CAN_ABORT | TELESCOPE_CAN_PARK |
                             TELESCOPE_HAS_TIME | TELESCOPE_HAS_LOCATION | TELESCOPE_CAN_CONTROL_TRACK,
                         4);
  // stdout carries indiserver's XML: logs go to stderr (spdlog, Cyclone).
  try {
    setup_logging("indi_lmt_telescope", env_or("LMT_LOG_LEVEL", "info"));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "indi_lmt_telescope: LMT_LOG_LEVEL: %s; using info\n", e.what());
    setup_logging("indi_lmt_telescope", "info");
  }
  dds::use_loopback_config();
}

const char* LmtTelescope::getDefaultName() { return "LMT"; }

bool LmtTelescope::initProperties() {
  INDI::Telescope::initProperties();
  setDefaultPollingPeriod(200);
  SetParkDataType(PARK_AZ_ALT);
  addDebugControl();

  // The stack's configuration: the same directory its daemons read.
  const std::filesystem::path cfg = env_or("LMT_CONFIG", (default_deploy_dir() / "config").c_str());
  try {
    limits_ = model::TelescopeConfig::load(cfg / "telescope.json").limits;
    site_ = astro::Site::load(cfg / "site.json");
    observer_ = std::make_unique<astro::ErfaObserver>(site_);
  } catch (const std::exception& e) {
    config_error_ = std::string("cannot read the stack's configuration in ") + cfg.string() + ": " + e.what() +
                    " (set LMT_CONFIG to the directory the daemons use)";
    spdlog::error("{}", config_error_);
  }
  // Guiding: TELESCOPE_TIMED_GUIDE_NS/WE (INDI::GuiderInterface) and GUIDE_RATE, as indilib's
  // telescope_simulator has them (0 to 1 times sidereal, 0.5 by default).
  initGuiderProperties(getDeviceName(), MOTION_TAB);
  // Rates above 0 (the stack's guide takes (0, 1]): 0 is refused with the range.
  IUFillNumber(&GuideRateN[0], "GUIDE_RATE_WE", "W/E Rate", "%g", 0.01, 1, 0.1, 0.5);
  IUFillNumber(&GuideRateN[1], "GUIDE_RATE_NS", "N/S Rate", "%g", 0.01, 1, 0.1, 0.5);
  IUFillNumberVector(&GuideRateNP, GuideRateN, 2, getDeviceName(), "GUIDE_RATE", "Guiding Rate", MOTION_TAB, IP_RW, 0,
                     IPS_IDLE);
  setDriverInterface(getDriverInterface() | GUIDER_INTERFACE);
  // TELESCOPE_INFO: the liquid mirror's aperture and focal length (mirror.json); the focal length
  // follows MirrorStatus once the mirror spins. There is no separate guide scope.
  try {
    const mirror::MirrorParams m = mirror::MirrorConfig::load(cfg / "mirror.json").params;
    ScopeParametersN[0].value = ScopeParametersN[2].value = m.diameter_m * 1000;
    ScopeParametersN[1].value = ScopeParametersN[3].value = m.focal_length_m * 1000;
  } catch (const std::exception& e) {
    if (config_error_.empty())
      config_error_ = std::string("cannot read the stack's mirror.json in ") + cfg.string() + ": " + e.what();
    spdlog::error("{}", config_error_);
  }
  // The site and the time come from the stack, never from a snooped GPS.
  IUSaveText(&ActiveDeviceT[0], "");
  ParkPositionN[AXIS_RA].value = limits_.park_deg[0];
  ParkPositionN[AXIS_DE].value = limits_.park_deg[1];
  ParkPositionNP.p = IP_RO;
  LocationN[LOCATION_LATITUDE].value = site_.latitude_deg;
  LocationN[LOCATION_LONGITUDE].value = site_.longitude_deg < 0 ? site_.longitude_deg + 360 : site_.longitude_deg;
  LocationN[LOCATION_ELEVATION].value = site_.height_m;
  LocationNP.s = IPS_OK;

  // LMT_BUS: where the stack is. Defaults from LMT_DOMAIN / LMT_MOUNT_ID.
  IUFillText(&BusT[0], "DOMAIN", "DDS domain", env_or("LMT_DOMAIN", "0").c_str());
  IUFillText(&BusT[1], "MOUNT_ID", "Mount id", env_or("LMT_MOUNT_ID", "lmt1").c_str());
  IUFillTextVector(&BusTP, BusT, 2, getDeviceName(), "LMT_BUS", "Stack", CONNECTION_TAB, IP_RW, 60, IPS_IDLE);

  IUFillNumber(&HorizontalN[0], "AZ", "Az (deg, N through E)", "%.6f", 0, 360, 0, 0);
  IUFillNumber(&HorizontalN[1], "ALT", "Alt (deg)", "%.6f", -90, 90, 0, 0);
  IUFillNumberVector(&HorizontalNP, HorizontalN, 2, getDeviceName(), "HORIZONTAL_COORD", "Horizontal",
                     MAIN_CONTROL_TAB, IP_RW, 60, IPS_IDLE);

  for (int i = 0; i < kNumLaws; ++i) IUFillSwitch(&LawS[i], kLawElements[i], kLaws[i], ISS_OFF);
  IUFillSwitchVector(&LawSP, LawS, kNumLaws, getDeviceName(), "LMT_LAW", "Control law", kLmtTab, IP_RW, ISR_1OFMANY, 60,
                     IPS_IDLE);
  IUFillSwitch(&SafetyS[0], "ESTOP", "Emergency stop", ISS_OFF);
  IUFillSwitch(&SafetyS[1], "RESET", "Reset", ISS_OFF);
  IUFillSwitchVector(&SafetySP, SafetyS, 2, getDeviceName(), "LMT_SAFETY", "Safety", MAIN_CONTROL_TAB, IP_RW,
                     ISR_ATMOST1, 60, IPS_IDLE);
  IUFillNumber(&OffsetN[0], "DAZ", "dAz (arcsec)", "%.2f", -limits_.max_offset_arcsec, limits_.max_offset_arcsec, 0, 0);
  IUFillNumber(&OffsetN[1], "DALT", "dAlt (arcsec)", "%.2f", -limits_.max_offset_arcsec, limits_.max_offset_arcsec, 0,
               0);
  IUFillNumberVector(&OffsetNP, OffsetN, 2, getDeviceName(), "LMT_OFFSET", "Pointing offset", kLmtTab, IP_RW, 60,
                     IPS_IDLE);

  IUFillNumber(&MirrorTargetN[0], "FOCAL_LENGTH_M", "Focal length (m)", "%.4f", 0.01, 100, 0, 0);
  IUFillNumberVector(&MirrorTargetNP, MirrorTargetN, 1, getDeviceName(), "LMT_MIRROR_TARGET", "Spin to", kMirrorTab,
                     IP_RW, 60, IPS_IDLE);
  IUFillSwitch(&MirrorStopS[0], "STOP", "Spin down", ISS_OFF);
  IUFillSwitchVector(&MirrorStopSP, MirrorStopS, 1, getDeviceName(), "LMT_MIRROR_STOP", "Spin down", kMirrorTab,
                     IP_RW, ISR_ATMOST1, 60, IPS_IDLE);
  IUFillNumber(&MirrorN[0], "FOCAL_LENGTH_M", "Focal length (m)", "%.6f", 0, 1e9, 0, 0);
  IUFillNumber(&MirrorN[1], "FOCAL_ERROR_UM", "Focal error (um)", "%.3f", -1e9, 1e9, 0, 0);
  IUFillNumber(&MirrorN[2], "DEPTH_OF_FOCUS_UM", "Depth of focus (um)", "%.3f", 0, 1e9, 0, 0);
  IUFillNumber(&MirrorN[3], "OMEGA_RAD_S", "Rate (rad/s)", "%.6f", -1e9, 1e9, 0, 0);
  IUFillNumberVector(&MirrorNP, MirrorN, 4, getDeviceName(), "LMT_MIRROR", "Mirror", kMirrorTab, IP_RO, 60,
                     IPS_IDLE);
  IUFillLight(&MirrorReadyL[0], "READY", "Ready", IPS_IDLE);
  IUFillLightVector(&MirrorReadyLP, MirrorReadyL, 1, getDeviceName(), "LMT_MIRROR_READY", "Mirror ready", kMirrorTab,
                    IPS_IDLE);

  IUFillNumber(&LoopN[0], "STEPS", "Control steps", "%.0f", 0, 1e18, 0, 0);
  IUFillNumber(&LoopN[1], "DEADLINE_MISSES", "Deadline misses", "%.0f", 0, 1e18, 0, 0);
  IUFillNumber(&LoopN[2], "LATENCY_P50_US", "Latency p50 (us)", "%.1f", 0, 1e12, 0, 0);
  IUFillNumber(&LoopN[3], "LATENCY_P99_US", "Latency p99 (us)", "%.1f", 0, 1e12, 0, 0);
  IUFillNumber(&LoopN[4], "LATENCY_MAX_US", "Latency max (us)", "%.1f", 0, 1e12, 0, 0);
  IUFillNumberVector(&LoopNP, LoopN, 5, getDeviceName(), "LMT_LOOP", "Loop health", kLmtTab, IP_RO, 60, IPS_IDLE);

  const char* const state_fields[5][2] = {
      {"MODE", "Mode"}, {"CONTROLLER", "Law"}, {"TARGET", "Target"}, {"FAULT_CODE", "Fault"}, {"FAULT_REASON", "Fault reason"}};
  const char* const event_fields[5][2] = {
      {"UTC", "UTC"}, {"SOURCE", "Source"}, {"SEVERITY", "Severity"}, {"CODE", "Code"}, {"TEXT", "Text"}};
  for (int i = 0; i < 5; ++i) {
    IUFillText(&StateT[i], state_fields[i][0], state_fields[i][1], "");
    IUFillText(&EventT[i], event_fields[i][0], event_fields[i][1], "");
  }
  IUFillTextVector(&StateTP, StateT, 5, getDeviceName(), "LMT_STATE", "Controller", kLmtTab, IP_RO, 60, IPS_IDLE);
  IUFillTextVector(&EventTP, EventT, 5, getDeviceName(), "LMT_EVENT", "Last event", kLmtTab, IP_RO, 60, IPS_IDLE);
  return true;
}

void LmtTelescope::ISGetProperties(const char* dev) {
  INDI::Telescope::ISGetProperties(dev);
  defineProperty(&BusTP);
  // systemd (lmt-indi.service: Type=notify, NotifyAccess=all; indiserver is the unit's main
  // process): ready once indiserver asks for the properties, the watchdog fed from INDI's event
  // loop (a timer), so that a hung driver gets the unit restarted.
  static service::Notifier::Part notify("indi_lmt_telescope", service::Notifier::process(true));
  static const int feed = IEAddPeriodicTimer(1000, [](void*) { notify.alive(); }, nullptr);
  notify.ready(feed >= 0 ? "" : "no timer for the watchdog");
}

bool LmtTelescope::updateProperties() {
  INDI::Telescope::updateProperties();
  INumberVectorProperty* numbers[] = {&HorizontalNP, &OffsetNP, &MirrorTargetNP, &MirrorNP, &LoopNP};
  ISwitchVectorProperty* switches[] = {&LawSP, &SafetySP, &MirrorStopSP};
  ITextVectorProperty* texts[] = {&StateTP, &EventTP};
  if (isConnected()) {
    for (auto* p : numbers) defineProperty(p);
    for (auto* p : switches) defineProperty(p);
    for (auto* p : texts) defineProperty(p);
    defineProperty(&MirrorReadyLP);
    defineProperty(&GuideNSNP);
    defineProperty(&GuideWENP);
    defineProperty(&GuideRateNP);
  } else {
    for (auto* p : numbers) deleteProperty(p->name);
    for (auto* p : switches) deleteProperty(p->name);
    for (auto* p : texts) deleteProperty(p->name);
    deleteProperty(MirrorReadyLP.name);
    deleteProperty(GuideNSNP.name);
    deleteProperty(GuideWENP.name);
    deleteProperty(GuideRateNP.name);
    last_sent_.clear();
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
// Connection

bool LmtTelescope::Connect() {
  if (!config_error_.empty()) {
    LOG_ERROR(config_error_.c_str());
    return false;
  }
  const std::string domain_text = BusT[0].text, mount_id = BusT[1].text;
  char* end = nullptr;
  const long domain = std::strtol(domain_text.c_str(), &end, 10);
  if (domain_text.empty() || *end != '\0' || domain < 0 || domain > 232) {
    LOGF_ERROR("LMT_BUS.DOMAIN '%s' is not a DDS domain id: an integer in [0, 232]", domain_text.c_str());
    return false;
  }
  try {
    // DDS Security from LMT_KEYSTORE (identity LMT_IDENTITY, default `indi`), once per process.
    if (!dds::security_identity())
      if (const auto ks = dds::keystore_from(std::nullopt, std::nullopt, "indi")) dds::use_security(ks->dir, ks->identity);
  } catch (const std::exception& e) {
    LOGF_ERROR("DDS Security: %s", e.what());
    return false;
  }
  try {
    client::MountRemote::Config c;
    c.domain = static_cast<int>(domain);
    c.mount_id = mount_id;
    c.events = true;
    c.commands = true;
    c.id_prefix = "indi-";
    c.operator_name = "indi";  // who commands: INDI has no users of its own (the clients are its users)
    link_ = std::make_unique<client::MountRemote>(c);
  } catch (const std::exception& e) {
    LOGF_ERROR("cannot join DDS domain %ld: %s", domain, e.what());
    return false;
  }
  // The first ControllerStatus (transient-local: it comes with discovery).
  const std::int64_t deadline = Clock::monotonic_ns() + kConnectWaitNs;
  while (!link_->me().status && Clock::monotonic_ns() < deadline) {
    link_->poll();
    if (!link_->me().status) link_->wait(deadline, std::chrono::milliseconds(50));
  }
  if (!link_->me().status) {
    LOGF_ERROR("No ControllerStatus of mount '%s' on DDS domain %ld within %lld s: is the stack running there "
               "(deploy/stack.sh up --domain %ld)? LMT_BUS sets the domain and the mount id.",
               mount_id.c_str(), domain, static_cast<long long>(kConnectWaitNs / 1'000'000'000), domain);
    link_.reset();
    return false;
  }
  stack_alive_ = true;
  pending_.clear();
  goto_.reset();
  eq_alert_.reset();
  estop_seen_ = fault_seen_ = false;
  LOGF_INFO("Connected to mount '%s' on DDS domain %ld (law %s).", mount_id.c_str(), domain,
            link_->me().status->controller.c_str());
  SetTimer(getCurrentPollingPeriod());
  return true;
}

bool LmtTelescope::Disconnect() {
  link_.reset();
  pending_.clear();
  goto_.reset();
  LOG_INFO("Disconnected from the stack.");
  return true;
}

// ---------------------------------------------------------------------------------------------
// Commands

bool LmtTelescope::send(Purpose purpose, const std::function<client::Plan()>& make, const char* property) {
  if (!link_ || !stack_alive_) {
    LOGF_ERROR("%s: the stack is not reachable (no ControllerStatus); nothing sent.", property);
    return false;
  }
  client::Plan plan;
  try {
    plan = make();
  } catch (const std::exception& e) {
    LOGF_ERROR("%s: %s; nothing sent.", property, e.what());
    return false;
  }
  std::optional<std::string> id;
  if (link_->command_readers() > 0) id = link_->send(plan).command_id;
  if (!id) {
    LOGF_ERROR("%s: no daemon of the stack reads OperatorCommand on domain %d; nothing sent.", property,
               link_->domain());
    return false;
  }
  pending_[*id] = Pending{purpose, plan.command};
  spdlog::info("sent {} {} ({})", plan.command, plan.args.dump(), *id);
  return true;
}

void LmtTelescope::supersede_motion() {
  for (auto& [id, p] : pending_)
    if (p.purpose == Purpose::Goto || p.purpose == Purpose::Horizontal || p.purpose == Purpose::Park ||
        p.purpose == Purpose::StopAtTarget)
      p.superseded = true;
}

void LmtTelescope::start_track(const astro::RaDec& jnow, bool keep_tracking) {
  const astro::RaDec icrs = astro::icrs_from_jnow(jnow, link_->now(link_->me()));
  supersede_motion();
  if (!send(Purpose::Goto, [&] { return client::build::track_radec(icrs.ra_rad / kDeg, icrs.dec_rad / kDeg); },
            "EQUATORIAL_EOD_COORD")) {
    EqNP.s = IPS_ALERT;
    publish(EqNP);
    return;
  }
  goto_ = GotoTarget{jnow, icrs, keep_tracking};
  eq_alert_.reset();
  TrackState = SCOPE_SLEWING;
  EqNP.s = IPS_BUSY;
  TargetN[AXIS_RA].value = jnow.ra_rad / kDeg / 15;
  TargetN[AXIS_DE].value = jnow.dec_rad / kDeg;
  IDSetNumber(&TargetNP, nullptr);
  publish(EqNP);
  LOGF_INFO("%s to JNow RA %.6f h Dec %.6f deg (ICRS %.6f / %.6f deg).", keep_tracking ? "Track" : "Slew",
            TargetN[AXIS_RA].value, TargetN[AXIS_DE].value, icrs.ra_rad / kDeg, icrs.dec_rad / kDeg);
}

// SYNC (a plate solve's answer, as Ekos's alignment sends it): the mount points at this JNow place
// now. lmt-ephemeris turns it into an index correction of the pointing model (pointing-sync:
// IA and IE change so that the axis angles read back there) and restarts a current track on it, so
// the mount stays where it is; a later goto lands by the corrected model.
void LmtTelescope::sync(const astro::RaDec& jnow) {
  const astro::RaDec icrs = astro::icrs_from_jnow(jnow, link_->now(link_->me()));
  if (!send(Purpose::Sync, [&] { return client::build::pointing_sync(icrs.ra_rad / kDeg, icrs.dec_rad / kDeg); },
            "EQUATORIAL_EOD_COORD (SYNC)")) {
    EqNP.s = IPS_ALERT;
    publish(EqNP);
    return;
  }
  synced_ = GotoTarget{jnow, icrs};  // the goto's target once the stack has COMPLETEd the sync
  EqNP.s = IPS_BUSY;
  publish(EqNP);
  LOGF_INFO("Sync to JNow RA %.6f h Dec %.6f deg (ICRS %.6f / %.6f deg) sent.", jnow.ra_rad / kDeg / 15,
            jnow.dec_rad / kDeg, icrs.ra_rad / kDeg, icrs.dec_rad / kDeg);
}

// Guiding and manual motion: corrections on the sky while the stack tracks (`guide`, `jog`: the
// supervisor turns RA/Dec into az/alt at the mount's place). A guide pulse is Busy until its
// COMPLETE (GuideComplete), a jog lasts until released or kJogTimeoutMs.
IPState LmtTelescope::pulse(Purpose purpose, const char* direction, double ms, double rate, const char* property) {
  const bool jog = purpose == Purpose::JogNS || purpose == Purpose::JogWE || purpose == Purpose::JogStop;
  if (!send(purpose, [&] { return client::build::guide(jog ? "jog" : "guide", direction, ms, rate); }, property))
    return IPS_ALERT;
  spdlog::info("{} {} {} ms at {} x sidereal", jog ? "jog" : "guide", direction, ms, rate);
  return IPS_BUSY;
}

IPState LmtTelescope::GuideNorth(uint32_t ms) {
  return pulse(Purpose::GuideNS, "north", ms, GuideRateN[1].value, "TELESCOPE_TIMED_GUIDE_NS");
}
IPState LmtTelescope::GuideSouth(uint32_t ms) {
  return pulse(Purpose::GuideNS, "south", ms, GuideRateN[1].value, "TELESCOPE_TIMED_GUIDE_NS");
}
IPState LmtTelescope::GuideEast(uint32_t ms) {
  return pulse(Purpose::GuideWE, "east", ms, GuideRateN[0].value, "TELESCOPE_TIMED_GUIDE_WE");
}
IPState LmtTelescope::GuideWest(uint32_t ms) {
  return pulse(Purpose::GuideWE, "west", ms, GuideRateN[0].value, "TELESCOPE_TIMED_GUIDE_WE");
}

bool LmtTelescope::MoveNS(INDI_DIR_NS dir, TelescopeMotionCommand command) {
  const int i = std::max(0, IUFindOnSwitchIndex(&SlewRateSP));
  return pulse(command == MOTION_START ? Purpose::JogNS : Purpose::JogStop, dir == DIRECTION_NORTH ? "north" : "south", command == MOTION_START ? kJogTimeoutMs : 0,
               kJogRates[std::min(i, 3)], "TELESCOPE_MOTION_NS") == IPS_BUSY;
}

bool LmtTelescope::MoveWE(INDI_DIR_WE dir, TelescopeMotionCommand command) {
  const int i = std::max(0, IUFindOnSwitchIndex(&SlewRateSP));
  return pulse(command == MOTION_START ? Purpose::JogWE : Purpose::JogStop, dir == DIRECTION_WEST ? "west" : "east", command == MOTION_START ? kJogTimeoutMs : 0,
               kJogRates[std::min(i, 3)], "TELESCOPE_MOTION_WE") == IPS_BUSY;
}

bool LmtTelescope::Abort() {
  supersede_motion();
  goto_.reset();
  return send(Purpose::Abort, [] { return client::build::bare("stop"); }, "TELESCOPE_ABORT_MOTION");
}

// ---------------------------------------------------------------------------------------------
// Clients' writes

std::optional<std::string> LmtTelescope::bad_values(const INumberVectorProperty& p, const double values[],
                                                    char* names[], int n) {
  for (int i = 0; i < n; ++i) {
    const INumber* e = IUFindNumber(&p, names[i]);
    char b[400];
    if (e == nullptr) {
      std::snprintf(b, sizeof b, "%s has no element '%s'", p.name, names[i]);
      return b;
    }
    if (!std::isfinite(values[i]) || values[i] < e->min || values[i] > e->max) {
      std::snprintf(b, sizeof b, "%s.%s = %g is outside [%g, %g]", p.name, e->name, values[i], e->min, e->max);
      return b;
    }
  }
  return std::nullopt;
}

void LmtTelescope::refuse(INumberVectorProperty& p, const std::string& why) {
  LOGF_ERROR("%s; nothing changed.", why.c_str());
  p.s = IPS_ALERT;
  publish(p);
}

void LmtTelescope::refuse(ISwitchVectorProperty& p, const std::string& why) {
  LOGF_ERROR("%s; nothing changed.", why.c_str());
  p.s = IPS_ALERT;
  publish(p);
}

bool LmtTelescope::ISNewNumber(const char* dev, const char* name, double values[], char* names[], int n) {
  if (dev == nullptr || std::strcmp(dev, getDeviceName()) != 0)
    return INDI::Telescope::ISNewNumber(dev, name, values, names, n);
  const std::string prop = name;
  if (prop == EqNP.name) {
    if (auto bad = bad_values(EqNP, values, names, n)) {
      refuse(EqNP, *bad);
      return false;
    }
    double ra_h = EqN[AXIS_RA].value, dec = EqN[AXIS_DE].value;
    for (int i = 0; i < n; ++i) {
      if (IUFindNumber(&EqNP, names[i]) == &EqN[AXIS_RA]) ra_h = values[i];
      else dec = values[i];
    }
    if (!isConnected() || !link_) {
      refuse(EqNP, "EQUATORIAL_EOD_COORD: not connected to the stack");
      return false;
    }
    if (IUFindOnSwitch(&CoordSP) != nullptr && std::strcmp(IUFindOnSwitch(&CoordSP)->name, "SYNC") == 0) {
      sync({std::fmod(ra_h, 24.0) * 15 * kDeg, dec * kDeg});
      return true;
    }
    const bool keep = std::strcmp(IUFindOnSwitch(&CoordSP)->name, "TRACK") == 0;
    start_track({std::fmod(ra_h, 24.0) * 15 * kDeg, dec * kDeg}, keep);
    return true;
  }
  if (prop == HorizontalNP.name) {
    if (auto bad = bad_values(HorizontalNP, values, names, n)) {
      refuse(HorizontalNP, *bad);
      return false;
    }
    double az = HorizontalN[0].value, alt = HorizontalN[1].value;
    for (int i = 0; i < n; ++i) {
      if (IUFindNumber(&HorizontalNP, names[i]) == &HorizontalN[0]) az = values[i];
      else alt = values[i];
    }
    supersede_motion();
    if (!send(Purpose::Horizontal, [&] { return client::build::slew(std::fmod(az, 360.0), alt); },
              "HORIZONTAL_COORD")) {
      HorizontalNP.s = IPS_ALERT;
      publish(HorizontalNP);
      return false;
    }
    goto_.reset();
    eq_alert_.reset();
    HorizontalNP.s = IPS_BUSY;
    publish(HorizontalNP);
    LOGF_INFO("Slew to az %.6f alt %.6f deg.", az, alt);
    return true;
  }
  if (prop == OffsetNP.name) {
    if (auto bad = bad_values(OffsetNP, values, names, n)) {
      refuse(OffsetNP, *bad);
      return false;
    }
    double d[2] = {OffsetN[0].value, OffsetN[1].value};
    for (int i = 0; i < n; ++i) d[IUFindNumber(&OffsetNP, names[i]) == &OffsetN[0] ? 0 : 1] = values[i];
    if (!send(Purpose::Offset, [&] { return client::build::offset(d[0], d[1]); }, "LMT_OFFSET")) {
      refuse(OffsetNP, "LMT_OFFSET not sent");
      return false;
    }
    OffsetNP.s = IPS_BUSY;
    publish(OffsetNP);
    return true;
  }
  if (prop == MirrorTargetNP.name) {
    if (auto bad = bad_values(MirrorTargetNP, values, names, n)) {
      refuse(MirrorTargetNP, *bad);
      return false;
    }
    if (!send(Purpose::MirrorFocus, [&] { return client::build::mirror_focal_length(values[0]); }, "LMT_MIRROR_TARGET")) {
      refuse(MirrorTargetNP, "LMT_MIRROR_TARGET not sent");
      return false;
    }
    MirrorTargetN[0].value = values[0];
    MirrorTargetNP.s = IPS_BUSY;
    publish(MirrorTargetNP);
    return true;
  }
  if (prop == LocationNP.name) {
    // The site is the mount's (the stack's site.json). A client that sends it (KStars does on
    // connect, from its city list, to about an arcminute) is answered Ok within kSiteTolerance;
    // another one is refused. Either way the message says which site the stack uses.
    double want[3] = {LocationN[0].value, LocationN[1].value, LocationN[2].value};
    for (int i = 0; i < n; ++i)
      if (INumber* e = IUFindNumber(&LocationNP, names[i])) want[e - LocationN] = values[i];
    const double dlat = std::abs(want[0] - LocationN[0].value);
    const double dlon = std::abs(std::remainder(want[1] - LocationN[1].value, 360.0));
    const double dh = std::abs(want[2] - LocationN[2].value);
    const bool same = dlat <= kSiteToleranceDeg && dlon <= kSiteToleranceDeg && dh <= kSiteToleranceM;
    if (same) {
      LocationNP.s = IPS_OK;
      IDSetNumber(&LocationNP,
                  "The client's site is within %.2f deg and %.0f m of the stack's (%s: lat %.6f, long %.6f E, elev "
                  "%.0f m, site.json), which the stack uses.",
                  kSiteToleranceDeg, kSiteToleranceM, site_.name.c_str(), LocationN[0].value, LocationN[1].value,
                  LocationN[2].value);
      return true;
    }
    LOGF_ERROR("GEOGRAPHIC_COORD is the mount's site (%s: lat %.6f, long %.6f E, elev %.0f m, from the stack's "
               "site.json), which the stack uses; the client's is %.4f deg, %.4f deg and %.0f m away, beyond the "
               "%.2f deg / %.0f m a client's site may differ by; a client cannot move it; nothing changed.",
               site_.name.c_str(), LocationN[0].value, LocationN[1].value, LocationN[2].value, dlat, dlon, dh,
               kSiteToleranceDeg, kSiteToleranceM);
    LocationNP.s = IPS_ALERT;
    IDSetNumber(&LocationNP, nullptr);
    return false;
  }
  if (prop == GuideRateNP.name) {
    if (auto bad = bad_values(GuideRateNP, values, names, n)) {
      refuse(GuideRateNP, *bad);
      return false;
    }
    IUUpdateNumber(&GuideRateNP, values, names, n);
    GuideRateNP.s = IPS_OK;
    IDSetNumber(&GuideRateNP, nullptr);
    return true;
  }
  if (prop == GuideNSNP.name || prop == GuideWENP.name) {
    processGuiderProperties(name, values, names, n);
    return true;
  }
  if (prop == ScopeParametersNP.name) {
    // The LMT's optics are the stack's (mirror.json, the mirror's focal length): the same values
    // are answered Ok, others refused.
    for (int i = 0; i < n; ++i)
      if (INumber* e = IUFindNumber(&ScopeParametersNP, names[i]); e && std::abs(values[i] - e->value) > 0.5) {
        refuse(ScopeParametersNP, std::string("TELESCOPE_INFO.") + e->name + " is the LMT's own (" +
                                      format_number(e->value) + " mm: the liquid mirror, mirror.json and its spin); a "
                                      "client cannot change it");
        return false;
      }
    ScopeParametersNP.s = IPS_OK;
    IDSetNumber(&ScopeParametersNP, nullptr);
    return true;
  }
  if (prop == ParkPositionNP.name) {
    refuse(ParkPositionNP, "TELESCOPE_PARK_POSITION is the stack's (telescope.json limits.park), not a client's");
    return false;
  }
  return INDI::Telescope::ISNewNumber(dev, name, values, names, n);
}

bool LmtTelescope::ISNewSwitch(const char* dev, const char* name, ISState* states, char* names[], int n) {
  if (dev == nullptr || std::strcmp(dev, getDeviceName()) != 0)
    return INDI::Telescope::ISNewSwitch(dev, name, states, names, n);
  const std::string prop = name;
  auto on = [&](const char* element) {
    for (int i = 0; i < n; ++i)
      if (std::strcmp(names[i], element) == 0 && states[i] == ISS_ON) return true;
    return false;
  };
  if (prop == AbortSP.name) {
    IUResetSwitch(&AbortSP);
    if (!Abort()) {
      refuse(AbortSP, "TELESCOPE_ABORT_MOTION not sent");
      return false;
    }
    AbortSP.s = IPS_BUSY;
    publish(AbortSP);
    if (ParkSP.s == IPS_BUSY) {
      ParkSP.s = IPS_ALERT;
      publish(ParkSP);
      LOG_INFO("Parking aborted.");
    }
    if (HorizontalNP.s == IPS_BUSY) {
      HorizontalNP.s = IPS_IDLE;
      publish(HorizontalNP);
    }
    return true;
  }
  if (prop == ParkSP.name) {
    const bool park = on("PARK"), unpark = on("UNPARK");
    if (park == unpark) {
      refuse(ParkSP, "TELESCOPE_PARK: set exactly one of PARK, UNPARK");
      return false;
    }
    if (!send(park ? Purpose::Park : Purpose::Unpark, [&] { return client::build::bare(park ? "park" : "unpark"); }, "TELESCOPE_PARK")) {
      refuse(ParkSP, "TELESCOPE_PARK not sent");
      return false;
    }
    if (park) {
      supersede_motion();
      goto_.reset();
      eq_alert_.reset();
    }
    IUResetSwitch(&ParkSP);
    ParkS[park ? 0 : 1].s = ISS_ON;
    ParkSP.s = IPS_BUSY;
    publish(ParkSP);
    LOG_INFO(park ? "Parking." : "Unparking.");
    return true;
  }
  if (prop == TrackStateSP.name) {
    const bool want_on = on("TRACK_ON");
    if (want_on) {
      if (!goto_ && TargetN[AXIS_RA].value == 0 && TargetN[AXIS_DE].value == 0) {
        refuse(TrackStateSP, "TELESCOPE_TRACK_STATE: no target to track; send EQUATORIAL_EOD_COORD first");
        return false;
      }
      start_track({TargetN[AXIS_RA].value * 15 * kDeg, TargetN[AXIS_DE].value * kDeg}, true);
    } else {
      supersede_motion();
      goto_.reset();
      if (!send(Purpose::TrackOff, [] { return client::build::bare("stop"); }, "TELESCOPE_TRACK_STATE")) {
        refuse(TrackStateSP, "TELESCOPE_TRACK_STATE not sent");
        return false;
      }
    }
    TrackStateSP.s = IPS_BUSY;
    publish(TrackStateSP);
    return true;
  }
  if (prop == LawSP.name) {
    for (int i = 0; i < kNumLaws; ++i)
      if (on(kLawElements[i])) {
        if (!send(Purpose::Law, [&] { return client::build::controller(kLaws[i]); }, "LMT_LAW")) {
          refuse(LawSP, "LMT_LAW not sent");
          return false;
        }
        IUResetSwitch(&LawSP);
        LawS[i].s = ISS_ON;
        LawSP.s = IPS_BUSY;
        publish(LawSP);
        return true;
      }
    refuse(LawSP, "LMT_LAW: set one of TIDA_PBC, IDC, NBC_STSM, TIDA_PBC_I, IDC_I, NBC_STSM_D");
    return false;
  }
  if (prop == SafetySP.name) {
    const bool estop = on("ESTOP"), reset = on("RESET");
    if (estop == reset) {
      refuse(SafetySP, "LMT_SAFETY: set exactly one of ESTOP, RESET");
      return false;
    }
    if (estop) {
      supersede_motion();
      goto_.reset();
    }
    if (!send(estop ? Purpose::Estop : Purpose::Reset, [&] { return client::build::bare(estop ? "estop" : "reset"); }, "LMT_SAFETY")) {
      refuse(SafetySP, "LMT_SAFETY not sent");
      return false;
    }
    IUResetSwitch(&SafetySP);
    SafetyS[estop ? 0 : 1].s = ISS_ON;
    SafetySP.s = IPS_BUSY;
    publish(SafetySP);
    return true;
  }
  if (prop == MirrorStopSP.name) {
    if (!send(Purpose::MirrorStop, [] { return client::build::bare("mirror-stop"); }, "LMT_MIRROR_STOP")) {
      refuse(MirrorStopSP, "LMT_MIRROR_STOP not sent");
      return false;
    }
    MirrorStopS[0].s = ISS_ON;
    MirrorStopSP.s = IPS_BUSY;
    publish(MirrorStopSP);
    return true;
  }
  if (prop == ParkOptionSP.name) {
    refuse(ParkOptionSP, "TELESCOPE_PARK_OPTION: the park position is the stack's (telescope.json limits.park)");
    return false;
  }
  return INDI::Telescope::ISNewSwitch(dev, name, states, names, n);
}

bool LmtTelescope::ISNewText(const char* dev, const char* name, char* texts[], char* names[], int n) {
  if (dev == nullptr || std::strcmp(dev, getDeviceName()) != 0)
    return INDI::Telescope::ISNewText(dev, name, texts, names, n);
  const std::string prop = name;
  if (prop == BusTP.name) {
    if (isConnected()) {
      LOG_ERROR("LMT_BUS: disconnect first; the bus of a connected driver does not change; nothing changed.");
      BusTP.s = IPS_ALERT;
      IDSetText(&BusTP, nullptr);
      return false;
    }
    for (int i = 0; i < n; ++i) {
      const std::string v = texts[i] ? texts[i] : "";
      if (std::strcmp(names[i], "DOMAIN") == 0) {
        char* end = nullptr;
        const long d = std::strtol(v.c_str(), &end, 10);
        if (v.empty() || *end != '\0' || d < 0 || d > 232) {
          LOGF_ERROR("LMT_BUS.DOMAIN = '%s' is not a DDS domain id: an integer in [0, 232]; nothing changed.",
                     v.c_str());
          BusTP.s = IPS_ALERT;
          IDSetText(&BusTP, nullptr);
          return false;
        }
      } else if (std::strcmp(names[i], "MOUNT_ID") == 0) {
        if (v.empty() || v.size() > 64) {
          LOG_ERROR("LMT_BUS.MOUNT_ID must have 1 to 64 characters; nothing changed.");
          BusTP.s = IPS_ALERT;
          IDSetText(&BusTP, nullptr);
          return false;
        }
      } else {
        LOGF_ERROR("LMT_BUS has no element '%s' (DOMAIN, MOUNT_ID); nothing changed.", names[i]);
        BusTP.s = IPS_ALERT;
        IDSetText(&BusTP, nullptr);
        return false;
      }
    }
    IUUpdateText(&BusTP, texts, names, n);
    BusTP.s = IPS_OK;
    IDSetText(&BusTP, nullptr);
    return true;
  }
  if (prop == TimeTP.name) {
    // The time is the stack's (its SimClock in sim modes). A client that sends the same time
    // (within 5 s; KStars does on connect) is answered Ok; another one is refused.
    for (int i = 0; link_ && i < n; ++i) {
      if (std::strcmp(names[i], "UTC") != 0 || texts[i] == nullptr) continue;
      std::string utc = texts[i];
      if (!utc.empty() && utc.back() != 'Z') utc += 'Z';
      try {
        if (std::abs(parse_utc_iso8601(utc) - link_->now(link_->me())) < 5 * kNsPerSecond) {
          TimeTP.s = IPS_OK;
          IDSetText(&TimeTP, nullptr);
          return true;
        }
      } catch (const std::exception&) {
        // not a time: refused below
      }
    }
    LOGF_ERROR("TIME_UTC is the stack's clock (now %s UTC); a client cannot set it; nothing changed.",
               link_ ? indi_utc(link_->now(link_->me())).c_str() : "unknown: not connected");
    TimeTP.s = IPS_ALERT;
    IDSetText(&TimeTP, nullptr);
    return false;
  }
  return INDI::Telescope::ISNewText(dev, name, texts, names, n);
}

bool LmtTelescope::updateLocation(double latitude, double longitude, double elevation) {
  LOGF_ERROR("GEOGRAPHIC_COORD is the mount's site (from the stack's site.json); %.6f / %.6f / %.0f m refused.",
             latitude, longitude, elevation);
  return false;
}

bool LmtTelescope::updateTime(ln_date* utc, double utc_offset) {
  INDI_UNUSED(utc);
  INDI_UNUSED(utc_offset);
  LOG_ERROR("TIME_UTC is the stack's clock; a client cannot set it.");
  return false;
}

// ---------------------------------------------------------------------------------------------
// The poll

void LmtTelescope::stack_lost() {
  stack_alive_ = false;
  const std::string why = "the LMT stack went away: no ControllerStatus of mount '" + link_->mount_id() +
                          "' on DDS domain " + std::to_string(link_->domain()) +
                          " for 5 s; the driver reconnects by itself when it is back";
  LOGF_ERROR("%s.", why.c_str());
  for (const auto& [id, p] : pending_) link_->forget(id);
  pending_.clear();
  goto_.reset();
  eq_alert_ = why;
  for (auto* p : {&HorizontalNP, &OffsetNP, &MirrorTargetNP})
    if (p->s == IPS_BUSY) p->s = IPS_ALERT;
  for (auto* p : {&ParkSP, &LawSP, &SafetySP, &AbortSP, &TrackStateSP, &MirrorStopSP})
    if (p->s == IPS_BUSY) p->s = IPS_ALERT;
}

void LmtTelescope::handle_ack(const bus::CommandAck& a) {
  const auto it = pending_.find(a.command_id);
  if (it == pending_.end()) return;
  const int st = a.state;
  if (st == bus::kAckInProgress && a.expected_duration_s > 0 && std::isfinite(a.expected_duration_s)) {
    // The owner's ETA (the plan's): the property stays Busy, with the message lmtctl prints.
    std::string msg = client::progress_line(it->second.name, a.command_id, a);
    if (!msg.empty() && msg.back() == '\n') msg.pop_back();
    switch (it->second.purpose) {
      case Purpose::Goto: EqNP.s = IPS_BUSY; IDSetNumber(&EqNP, "%s", msg.c_str()); break;
      case Purpose::Horizontal: HorizontalNP.s = IPS_BUSY; IDSetNumber(&HorizontalNP, "%s", msg.c_str()); break;
      case Purpose::Park: ParkSP.s = IPS_BUSY; IDSetSwitch(&ParkSP, "%s", msg.c_str()); break;
      case Purpose::MirrorFocus: MirrorTargetNP.s = IPS_BUSY; IDSetNumber(&MirrorTargetNP, "%s", msg.c_str()); break;
      default: LOGF_INFO("%s", msg.c_str()); break;
    }
    return;
  }
  if (st == bus::kAckAccepted || st == bus::kAckInProgress) return;
  const Pending p = it->second;
  pending_.erase(it);
  const bool ok = st == bus::kAckComplete;
  const std::string reason = a.reason.empty() ? "no reason given" : a.reason;
  // A guide pulse or a jog replaced by the next one on its axis is how guiding goes, not an error.
  const bool pulse = p.purpose == Purpose::GuideNS || p.purpose == Purpose::GuideWE || p.purpose == Purpose::JogNS ||
                     p.purpose == Purpose::JogWE;
  if (!ok && (p.superseded || (pulse && st == bus::kAckSuperseded))) {
    spdlog::info("{} ended {} after a newer command: {}", p.name, client::ack_name(st), reason);
    // Replaced by the next pulse or jog on its axis, that one answers the property; by anything
    // else (a new track, a guide over a jog) this one's property ends here.
    const bool same_kind = reason.rfind(std::string("superseded by ") + p.name + " ", 0) == 0;
    if (pulse && !same_kind) {
      if (p.purpose == Purpose::GuideNS || p.purpose == Purpose::GuideWE) {
        GuideComplete(p.purpose == Purpose::GuideNS ? AXIS_DE : AXIS_RA);
      } else {
        ISwitchVectorProperty& m = p.purpose == Purpose::JogNS ? MovementNSSP : MovementWESP;
        IUResetSwitch(&m);
        m.s = IPS_IDLE;
        IDSetSwitch(&m, nullptr);
      }
    }
    if (p.purpose == Purpose::Horizontal) HorizontalNP.s = IPS_IDLE;
    return;
  }
  if (!ok)
    LOGF_ERROR("The stack %s '%s' (%s): %s",
               st == bus::kAckRejected     ? "refused"
               : st == bus::kAckSuperseded ? "superseded"
                                              : "failed",
               p.name.c_str(), a.owner.c_str(), reason.c_str());
  const IPState done = ok ? IPS_OK : IPS_ALERT;
  switch (p.purpose) {
    case Purpose::Goto:
      if (!ok) {
        goto_.reset();
        eq_alert_ = reason;
        TrackStateSP.s = IPS_ALERT;
      }
      break;
    case Purpose::Horizontal:
      HorizontalNP.s = done;
      if (!ok) eq_alert_ = reason;
      break;
    case Purpose::StopAtTarget:
      break;
    case Purpose::JogStop:
      break;
    case Purpose::GuideNS:
    case Purpose::GuideWE: {
      const INDI_EQ_AXIS axis = p.purpose == Purpose::GuideNS ? AXIS_DE : AXIS_RA;
      if (ok) {
        GuideComplete(axis);
      } else {
        INumberVectorProperty& g = p.purpose == Purpose::GuideNS ? GuideNSNP : GuideWENP;
        g.np[0].value = g.np[1].value = 0;
        g.s = IPS_ALERT;
        IDSetNumber(&g, nullptr);
      }
      break;
    }
    case Purpose::JogNS:
    case Purpose::JogWE: {
      // Its end (released, the timeout, the offset bound) or its refusal: the switch off.
      ISwitchVectorProperty& m = p.purpose == Purpose::JogNS ? MovementNSSP : MovementWESP;
      if (!ok || a.reason.rfind("ended by", 0) != 0) {
        IUResetSwitch(&m);
        m.s = ok ? IPS_IDLE : IPS_ALERT;
        IDSetSwitch(&m, nullptr);
      }
      break;
    }
    case Purpose::Sync:
      // The stack tracks the synced place from now (a current track restarted on it).
      if (ok && goto_ && synced_) goto_->jnow = synced_->jnow, goto_->icrs = synced_->icrs;
      synced_.reset();
      EqNP.s = done;
      if (ok) LOG_INFO("Synced: the pointing model's index terms now put the mount where the client said.");
      break;
    case Purpose::Abort:
      AbortSP.s = done;
      if (ok) LOG_INFO("Stopped: the mount holds.");
      break;
    case Purpose::TrackOff:
      TrackStateSP.s = ok ? IPS_IDLE : IPS_ALERT;
      break;
    case Purpose::Park:
    case Purpose::Unpark:
      IUResetSwitch(&ParkSP);
      // On failure the switch shows what the stack says (parked or not), below.
      if (ok) ParkS[p.purpose == Purpose::Park ? 0 : 1].s = ISS_ON;
      else ParkS[link_->me().status && link_->me().status->parked ? 0 : 1].s = ISS_ON;
      ParkSP.s = done;
      if (ok) LOG_INFO(p.purpose == Purpose::Park ? "Mount parked." : "Mount unparked.");
      break;
    case Purpose::Law:
      LawSP.s = done;
      break;
    case Purpose::Estop:
    case Purpose::Reset:
      SafetySP.s = done;
      IUResetSwitch(&SafetySP);
      if (ok && p.purpose == Purpose::Reset) {  // what was refused before is cleared with the fault
        eq_alert_.reset();
        if (HorizontalNP.s == IPS_ALERT) HorizontalNP.s = IPS_IDLE;
      }
      break;
    case Purpose::Offset:
      OffsetNP.s = done;
      break;
    case Purpose::MirrorFocus:
      MirrorTargetNP.s = done;
      break;
    case Purpose::MirrorStop:
      MirrorStopSP.s = done;
      IUResetSwitch(&MirrorStopSP);
      break;
  }
}

void LmtTelescope::handle_event(const bus::Event& e) {
  IUSaveText(&EventT[0], format_utc_iso8601(e.t_ns, 3).c_str());
  IUSaveText(&EventT[1], e.source.c_str());
  IUSaveText(&EventT[2], client::severity_name(e.severity));
  IUSaveText(&EventT[3], e.code.c_str());
  IUSaveText(&EventT[4], e.text.c_str());
  EventTP.s = e.severity == 2 ? IPS_ALERT : e.severity == 1 ? IPS_BUSY : IPS_OK;
  publish(EventTP);
  if (e.severity >= 1) LOGF_WARN("%s %s: %s", e.source.c_str(), e.code.c_str(), e.text.c_str());
}

void LmtTelescope::update_state() {
  const bus::ControllerStatus& s = *link_->me().status;
  const bool park_pending = std::any_of(pending_.begin(), pending_.end(), [](const auto& kv) {
    return kv.second.purpose == Purpose::Park && !kv.second.superseded;
  });
  // The latched conditions: Alert with the stack's reason, once per occurrence.
  if (s.estop && !estop_seen_) {
    eq_alert_ = "emergency stop latched: the axes are braked; LMT_SAFETY.RESET releases them";
    LOGF_ERROR("%s.", eq_alert_->c_str());
    goto_.reset();
  }
  if (s.mode == bus::kModeFault && !s.estop && !fault_seen_) {
    eq_alert_ = std::string("the mount is in FAULT (") + client::fault_code_name(s.fault_code) +
                "): " + (s.fault_reason.empty() ? "no reason given" : s.fault_reason) + "; LMT_SAFETY.RESET clears it";
    LOGF_ERROR("%s.", eq_alert_->c_str());
    goto_.reset();
  }
  if (!s.estop && estop_seen_ && eq_alert_ && eq_alert_->rfind("emergency stop", 0) == 0) eq_alert_.reset();
  if (s.mode != bus::kModeFault && fault_seen_ && eq_alert_ && eq_alert_->rfind("the mount is in FAULT", 0) == 0)
    eq_alert_.reset();
  estop_seen_ = s.estop;
  fault_seen_ = s.mode == bus::kModeFault && !s.estop;
  // A motion the fault or the estop ended is over, whatever its owner still says: never left Busy.
  if (s.estop || s.mode == bus::kModeFault) {
    for (auto it = pending_.begin(); it != pending_.end();) {
      const Purpose p = it->second.purpose;
      if (p != Purpose::Goto && p != Purpose::Horizontal && p != Purpose::Park && p != Purpose::StopAtTarget) {
        ++it;
        continue;
      }
      if (p == Purpose::Horizontal) HorizontalNP.s = IPS_ALERT;
      if (p == Purpose::Park) {
        ParkSP.s = IPS_ALERT;
        IUResetSwitch(&ParkSP);
        ParkS[s.parked ? 0 : 1].s = ISS_ON;
      }
      link_->forget(it->first);
      it = pending_.erase(it);
    }
  }

  // Goto: Busy until the controller tracks the new target on target; SLEW then stops.
  if (goto_ && !goto_->arrived && s.mode == bus::kModeTracking && s.on_target && observer_) {
    const astro::Star target = astro::star_from_radec(goto_->icrs.ra_rad / kDeg, goto_->icrs.dec_rad / kDeg);
    const astro::HorizontalPlace want = observer_->observe(target, s.t_ns);
    const double daz = std::remainder(s.ref[0] - want.az_rad, 2 * M_PI) * std::cos(want.alt_rad);
    if (std::hypot(daz, s.ref[1] - want.alt_rad) < kArrivedRad) {
      goto_->arrived = true;
      LOGF_INFO("On target (error %.3f\" / %.3f\").", s.err_arcsec[0], s.err_arcsec[1]);
      if (!goto_->keep_tracking) {
        goto_->stopping = send(Purpose::StopAtTarget, [] { return client::build::bare("stop"); }, "EQUATORIAL_EOD_COORD");
      }
    }
  }
  if (goto_ && goto_->stopping && (s.mode == bus::kModeHolding || s.mode == bus::kModeIdle)) goto_.reset();

  if (s.parked && !park_pending) TrackState = SCOPE_PARKED;
  else if (park_pending) TrackState = SCOPE_PARKING;
  else if (goto_ && (!goto_->arrived || goto_->stopping)) TrackState = SCOPE_SLEWING;
  else if (s.mode == bus::kModeSlewing) TrackState = SCOPE_SLEWING;
  else if (s.mode == bus::kModeTracking) TrackState = SCOPE_TRACKING;
  else TrackState = SCOPE_IDLE;

  // A goto the stack accepted but that ended otherwise (the target set, an estop, a stop by lmtctl).
  if (goto_ && goto_->arrived && !goto_->stopping && s.mode != bus::kModeTracking) goto_.reset();
}

bool LmtTelescope::ReadScopeStatus() {
  if (!link_) return true;
  const client::MountRemote::Arrivals in = link_->poll();
  const bool fresh = link_->me().status && Clock::monotonic_ns() - link_->me().status_rx_ns < kStackLostNs;
  if (stack_alive_ && !fresh) stack_lost();
  else if (!stack_alive_ && fresh && in.status > 0) {
    stack_alive_ = true;
    eq_alert_.reset();
    estop_seen_ = fault_seen_ = false;
    LOGF_INFO("The LMT stack is back on DDS domain %d: reconnected.", link_->domain());
  }
  for (const auto& a : in.answers) handle_ack(a.ack);
  for (const auto& e : in.events) handle_event(e);
  if (stack_alive_) update_state();
  update_readouts();
  return true;
}

void LmtTelescope::update_readouts() {
  if (!link_->me().status) return;
  const bus::ControllerStatus& s = *link_->me().status;
  // Where the mount points on the sky: lmt-ephemeris's SkyReadout (the axis angles through the
  // pointing model's inverse, refracted with the stack's weather; common/astro/sky.hpp). Without a
  // fresh one (no ephemeris): the axis angles as the sky, and JNow computed here from site.json.
  const auto& seen = link_->me();
  const bool sky_fresh = seen.sky && Clock::monotonic_ns() - seen.sky_rx_ns < kStackLostNs;
  astro::HorizontalPlace here{client::wrap360(s.q[0] / kDeg) * kDeg, s.q[1]};
  astro::RaDec jnow;
  if (sky_fresh) {
    here = {seen.sky->az_deg * kDeg, seen.sky->alt_deg * kDeg};
    jnow = {seen.sky->ra_app_deg * kDeg, seen.sky->dec_app_deg * kDeg};
  } else {
    jnow = astro::jnow_from_observed(here, site_, s.t_ns);
    if (const auto eop = eop_warnings_.check(site_, s.t_ns, s.t_ns)) LOGF_WARN("%s", eop->c_str());
  }
  EqN[AXIS_RA].value = jnow.ra_rad / kDeg / 15;
  EqN[AXIS_DE].value = jnow.dec_rad / kDeg;
  if (eq_alert_ || !stack_alive_) EqNP.s = IPS_ALERT;
  else
    switch (TrackState) {
      case SCOPE_SLEWING:
      case SCOPE_PARKING: EqNP.s = IPS_BUSY; break;
      case SCOPE_TRACKING: EqNP.s = IPS_OK; break;
      default: EqNP.s = IPS_IDLE;
    }
  publish(EqNP);

  HorizontalN[0].value = here.az_rad / kDeg;
  HorizontalN[1].value = here.alt_rad / kDeg;
  if (!stack_alive_) HorizontalNP.s = IPS_ALERT;
  else if (HorizontalNP.s == IPS_ALERT && !eq_alert_) HorizontalNP.s = IPS_IDLE;
  publish(HorizontalNP);

  const bool tracking = s.mode == bus::kModeTracking;
  TrackStateS[TRACK_ON].s = tracking ? ISS_ON : ISS_OFF;
  TrackStateS[TRACK_OFF].s = tracking ? ISS_OFF : ISS_ON;
  if (TrackStateSP.s != IPS_ALERT || !eq_alert_) TrackStateSP.s = tracking ? IPS_BUSY : IPS_IDLE;
  publish(TrackStateSP);

  const bool park_busy = ParkSP.s == IPS_BUSY;
  if (!park_busy) {
    IUResetSwitch(&ParkSP);
    ParkS[s.parked ? 0 : 1].s = ISS_ON;
  }
  publish(ParkSP);

  const bool law_busy = LawSP.s == IPS_BUSY;
  if (!law_busy) {
    IUResetSwitch(&LawSP);
    for (int i = 0; i < kNumLaws; ++i) LawS[i].s = s.controller == kLaws[i] ? ISS_ON : ISS_OFF;
  }
  publish(LawSP);

  if (SafetySP.s != IPS_BUSY) SafetySP.s = s.estop ? IPS_ALERT : (SafetySP.s == IPS_ALERT ? IPS_IDLE : SafetySP.s);
  publish(SafetySP);

  if (OffsetNP.s != IPS_BUSY) {
    OffsetN[0].value = s.offset_arcsec[0];
    OffsetN[1].value = s.offset_arcsec[1];
  }
  publish(OffsetNP);
  if (AbortSP.s != IPS_BUSY) publish(AbortSP);

  IUSaveText(&StateT[0], client::mode_name(s.mode));
  IUSaveText(&StateT[1], s.controller.c_str());
  IUSaveText(&StateT[2], s.target.c_str());
  IUSaveText(&StateT[3], client::fault_code_name(s.fault_code));
  IUSaveText(&StateT[4], s.fault_reason.c_str());
  StateTP.s = !stack_alive_ || s.mode == bus::kModeFault ? IPS_ALERT : IPS_OK;
  publish(StateTP);

  if (link_->me().axis) {
    const bus::AxisState& a = *link_->me().axis;
    LoopN[0].value = static_cast<double>(s.steps);
    LoopN[1].value = static_cast<double>(a.deadline_misses);
    LoopN[2].value = a.latency_us_p50;
    LoopN[3].value = a.latency_us_p99;
    LoopN[4].value = a.latency_us_max;
    LoopNP.s = stack_alive_ ? IPS_OK : IPS_ALERT;
    publish(LoopNP);
  }
  if (link_->me().mirror) {
    const bus::MirrorStatus& m = *link_->me().mirror;
    MirrorN[0].value = m.focal_length;
    MirrorN[1].value = m.focal_error_um;
    MirrorN[2].value = m.dof_um;
    MirrorN[3].value = m.omega;
    MirrorNP.s = m.fault ? IPS_ALERT : IPS_OK;
    publish(MirrorNP);
    MirrorReadyL[0].s = m.fault ? IPS_ALERT : m.ready ? IPS_OK : IPS_IDLE;
    MirrorReadyLP.s = MirrorReadyL[0].s;
    publish(MirrorReadyLP);
    if (MirrorTargetNP.s != IPS_BUSY && m.focal_target > 0) MirrorTargetN[0].value = m.focal_target;
    publish(MirrorTargetNP);
    // TELESCOPE_INFO's focal length is the spinning mirror's (eq. 82), once it is known.
    if (m.focal_length > 0 && std::abs(ScopeParametersN[1].value - m.focal_length * 1000) > 1) {
      ScopeParametersN[1].value = ScopeParametersN[3].value = m.focal_length * 1000;
      IDSetNumber(&ScopeParametersNP, nullptr);
    }
    publish(MirrorStopSP);
  }

  // Site and time: the stack's.
  IUSaveText(&TimeT[0], indi_utc(link_->now(link_->me())).c_str());
  IUSaveText(&TimeT[1], "0");
  if (TimeTP.s != IPS_ALERT) TimeTP.s = IPS_OK;
  publish(TimeTP);
}

// ---------------------------------------------------------------------------------------------
// Sending properties to clients: only what changed.

void LmtTelescope::publish(INumberVectorProperty& p) {
  std::string key = state_name(p.s);
  for (int i = 0; i < p.nnp; ++i) {
    char b[64];
    std::snprintf(b, sizeof b, " %.9g", p.np[i].value);
    key += b;
  }
  if (auto& last = last_sent_[p.name]; last != key) {
    last = key;
    IDSetNumber(&p, nullptr);
  }
}

void LmtTelescope::publish(ISwitchVectorProperty& p) {
  std::string key = state_name(p.s);
  for (int i = 0; i < p.nsp; ++i) key += p.sp[i].s == ISS_ON ? '1' : '0';
  if (auto& last = last_sent_[p.name]; last != key) {
    last = key;
    IDSetSwitch(&p, nullptr);
  }
}

void LmtTelescope::publish(ITextVectorProperty& p) {
  std::string key = state_name(p.s);
  for (int i = 0; i < p.ntp; ++i) key += std::string("\x1f") + (p.tp[i].text ? p.tp[i].text : "");
  if (auto& last = last_sent_[p.name]; last != key) {
    last = key;
    IDSetText(&p, nullptr);
  }
}

void LmtTelescope::publish(ILightVectorProperty& p) {
  std::string key = state_name(p.s);
  for (int i = 0; i < p.nlp; ++i) key += state_name(p.lp[i].s);
  if (auto& last = last_sent_[p.name]; last != key) {
    last = key;
    IDSetLight(&p, nullptr);
  }
}

}  // namespace lmt::indi
