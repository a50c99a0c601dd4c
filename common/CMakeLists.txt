# util: config loading/validation, logging, time formatting.
add_library(lmt_util util/config.cpp util/log.cpp util/time.cpp util/cli.cpp util/histogram.cpp util/gnuplot.cpp)
target_include_directories(lmt_util PUBLIC ${CMAKE_SOURCE_DIR}/common)
target_link_libraries(lmt_util PUBLIC nlohmann_json::nlohmann_json spdlog::spdlog)
target_compile_definitions(lmt_util PUBLIC LMT_DEPLOY_DIR="${LMT_DEPLOY_DIR}")

# model: the mount's Lagrangian / port-Hamiltonian model (paper §2.3, §3.1) and RK4.
add_library(lmt_model model/params.cpp model/mount_model.cpp model/friction.cpp)
target_link_libraries(lmt_model PUBLIC lmt_util Eigen3::Eigen)

# control: the three control laws behind one interface and the bank that switches them.
add_library(lmt_control control/controller.cpp control/tida_pbc.cpp control/idc.cpp
            control/nbc_stsm.cpp control/bank.cpp control/design.cpp control/integral_law.cpp
            control/tida_pbc_i.cpp control/idc_i.cpp control/nbc_stsm_d.cpp control/margins.cpp
            control/load_twist.cpp)
target_link_libraries(lmt_control PUBLIC lmt_model)

# astro: catalogue, site, observed place through ERFA, reference sampling and interpolation,
# the zenith keyhole and the cable-wrap choice.
add_library(lmt_astro astro/catalogue.cpp astro/observer.cpp astro/eop.cpp astro/bodies.cpp astro/reference.cpp astro/keyhole.cpp
            astro/wrap.cpp astro/pointing_model.cpp astro/pointing_fit.cpp astro/coordinates.cpp)
target_link_libraries(lmt_astro PUBLIC lmt_util Eigen3::Eigen PkgConfig::ERFA)

# sim: scenarios, the closed loop plant + controller bank + reference, and the Table 2 metrics.
# lmt-sim runs it in one process; the daemons run the same pieces across DDS.
# The configuration and how it makes the components (config/): what the daemons load. It knows
# nothing of the batch simulator, which is built on it.
add_library(lmt_config config/scenario.cpp config/metrics_config.cpp config/assembly.cpp)
target_link_libraries(lmt_config PUBLIC lmt_control lmt_astro lmt_plant lmt_mirror lmt_motion lmt_supervisor lmt_operator)
add_library(lmt_simulation sim/simulation.cpp sim/metrics.cpp sim/record.cpp)
target_link_libraries(lmt_simulation PUBLIC lmt_config lmt_bus lmt_telemetry lmt_tracking Threads::Threads)

# dds: RAII over the Cyclone DDS C API and every QoS profile (the only DDS code in common/).
add_library(lmt_dds dds/dds.cpp dds/qos.cpp dds/security.cpp)
target_link_libraries(lmt_dds PUBLIC lmt_util lmt_idl CycloneDDS::ddsc PRIVATE OpenSSL::Crypto)

# bus: the DDS edge -- the participant and its topics, created when first used, with their role's QoS.
# Its codecs: each topic's IDL sample to its domain type (bus/types.hpp, what the clients hold).
add_library(lmt_bus bus/codec.cpp)
target_link_libraries(lmt_bus PUBLIC lmt_dds)

# operator commands' arguments, parsed and validated (no DDS: the fuzz target runs them too).
add_library(lmt_operator service/operator_args.cpp)
target_link_libraries(lmt_operator PUBLIC lmt_control lmt_astro)

# The acknowledgement model of operator commands, without transport (the daemons and lmt-sim).
add_library(lmt_commands supervisor/command_desk.cpp)
target_link_libraries(lmt_commands PUBLIC lmt_util)

# tracking: the ephemeris's track manager (validation, keyhole, wrap, resume), no DDS, no clock.
add_library(lmt_tracking tracking/track_manager.cpp)
target_link_libraries(lmt_tracking PUBLIC lmt_astro lmt_operator)

# client: lmtctl's command building and output formatting, the recorders' board and the
# commands sent, over the bus's domain types (no DDS: unit-tested).
add_library(lmt_client client/command.cpp client/format.cpp client/samples.cpp client/night_plan.cpp)
target_link_libraries(lmt_client PUBLIC lmt_util lmt_astro lmt_operator lmt_bus lmt_schema)  # lmt_bus, lmt_schema: JSON from the IDL's reflection  # lmt_operator: a plan's arguments checked as the owners do  # lmt_astro: --ra/--dec parsed by astro/coordinates
# The clients' remote of the mounts on a domain (lmtctl, lmt-web, the INDI driver).
add_library(lmt_remote client/mount_remote.cpp)
target_link_libraries(lmt_remote PUBLIC lmt_client lmt_bus)

# service: what every daemon shares (flags, shutdown, topics, operator commands).
add_library(lmt_service service/daemon.cpp service/component.cpp service/colocation.cpp service/commands.cpp service/events.cpp service/loop_stats.cpp service/one_voice.cpp service/sim_clock_voice.cpp
            service/realtime.cpp)
target_link_libraries(lmt_service PUBLIC lmt_bus lmt_commands Threads::Threads)

# motion: planned motion (jerk-limited profiles, joining a moving target), the soft limits.
add_library(lmt_motion motion/profile.cpp motion/limits.cpp)
target_link_libraries(lmt_motion PUBLIC lmt_astro lmt_model)

# plausible: is a TrackReference sample believable (limits, continuity, seq and id steps)?
add_library(lmt_plausible tracking/plausible.cpp)
target_link_libraries(lmt_plausible PUBLIC lmt_model)

# supervisor: the mount's supervisory state machine without transport (lmt-axis-controller
# carries it on DDS, lmt-sim runs it in one process).
add_library(lmt_supervisor supervisor/axis_supervisor.cpp supervisor/alarms.cpp supervisor/track.cpp supervisor/state_continuity.cpp
            supervisor/track_acks.cpp supervisor/transitions.cpp supervisor/plant_liveliness.cpp)
target_link_libraries(lmt_supervisor PUBLIC lmt_commands lmt_control lmt_motion lmt_operator lmt_plausible)

# mirror: the liquid mirror's spin drive (DC motor + rotating fluid) and its speed control.
add_library(lmt_mirror mirror/drive.cpp mirror/spin_control.cpp mirror/supervisor.cpp)
target_link_libraries(lmt_mirror PUBLIC lmt_model lmt_commands)

# telemetry: the recorder's generic view of idl/lmt.idl (member names from the IDL text, types
# and offsets from idlc's descriptors) and the SQLite record (lmt-telemetry, lmt-sim --db).
file(READ ${CMAKE_SOURCE_DIR}/idl/lmt.idl LMT_IDL_TEXT)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/idl/lmt.idl)
string(REGEX REPLACE "//[^\n]*" "" _idl_code "${LMT_IDL_TEXT}")
string(REGEX MATCHALL "struct[ \t\r\n]+[A-Za-z_][A-Za-z0-9_]*" _idl_structs "${_idl_code}")
set(LMT_IDL_TOPICS "")
foreach(_s IN LISTS _idl_structs)
  string(REGEX REPLACE "struct[ \t\r\n]+" "" _n "${_s}")
  string(APPEND LMT_IDL_TOPICS "    {\"${_n}\", &lmt_${_n}_desc},\n")
endforeach()
configure_file(telemetry/topics.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/telemetry_topics.cpp @ONLY)
# The IDL's reflection (every topic's members, from the IDL text and idlc's descriptors) and any
# sample as JSON from it: the recorder's tables and the clients' JSON, without SQLite.
add_library(lmt_schema telemetry/schema.cpp telemetry/sample_json.cpp ${CMAKE_CURRENT_BINARY_DIR}/telemetry_topics.cpp)
target_link_libraries(lmt_schema PUBLIC lmt_util lmt_idl CycloneDDS::ddsc)
add_library(lmt_telemetry telemetry/database.cpp telemetry/export.cpp telemetry/retention.cpp telemetry/health.cpp)
target_link_libraries(lmt_telemetry PUBLIC lmt_schema SQLite::SQLite3)

# study: laws x conditions over the batch closed loop (lmt-study), reproducible by seed.
add_library(lmt_study study/study.cpp study/rejection.cpp)
target_link_libraries(lmt_study PUBLIC lmt_simulation)

# service (above): sd_notify for Type=notify units: readiness, the watchdog, stopping (libsystemd).
target_sources(lmt_service PRIVATE service/notify.cpp)
target_link_libraries(lmt_service PRIVATE PkgConfig::SYSTEMD)

# The site's weather for refraction: a station's lines, their checks, which atmosphere is used.
add_library(lmt_weather weather/weather.cpp)
target_link_libraries(lmt_weather PUBLIC lmt_astro lmt_bus)

# astro (above): where a mount points on the sky (SkyReadout's computation, lmt-ephemeris).
target_sources(lmt_astro PRIVATE astro/sky.cpp)

# client (above): lmtctl pointing add's observation from the SkyReadout, appended to an OBS.csv.
target_sources(lmt_remote PRIVATE client/pointing_obs.cpp)
target_link_libraries(lmt_remote PUBLIC lmt_astro)
