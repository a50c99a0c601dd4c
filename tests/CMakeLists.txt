find_package(GTest REQUIRED)
include(GoogleTest)

# Unit tests: one executable per module, labelled "unit" (also run under ASan+UBSan).
add_custom_target(unit_tests)  # every unit-test executable (what the sanitizer tree builds)
function(lmt_unit_test name)
  add_executable(${name} unit/${name}.cpp)
  add_dependencies(unit_tests ${name})
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_SOURCE_DIR})
  gtest_discover_tests(${name} PROPERTIES LABELS unit DISCOVERY_TIMEOUT 60)
endfunction()

lmt_unit_test(test_util lmt_util)
lmt_unit_test(test_model lmt_model)
lmt_unit_test(test_control lmt_control)
lmt_unit_test(test_astro lmt_astro)
lmt_unit_test(test_pointing lmt_astro)
lmt_unit_test(test_eop lmt_astro)
lmt_unit_test(test_pointing_model lmt_astro)
lmt_unit_test(test_bodies lmt_astro)
lmt_unit_test(test_coordinates lmt_astro)
lmt_unit_test(test_track_manager lmt_tracking)
lmt_unit_test(test_lmtctl lmt_remote lmt_client lmt_bus lmt_dds)
lmt_unit_test(test_night_plan lmt_client)
lmt_unit_test(test_alarms lmt_supervisor)
lmt_unit_test(test_web lmt_web_api)
lmt_unit_test(test_bounds lmt_client lmt_bus lmt_dds)
lmt_unit_test(test_bus lmt_remote)
lmt_unit_test(test_weather lmt_weather)
lmt_unit_test(test_sky lmt_astro lmt_bus)
lmt_unit_test(test_plant lmt_plant)
lmt_unit_test(test_mirror_interlock lmt_plant lmt_mirror)
lmt_unit_test(test_sim lmt_simulation)
lmt_unit_test(test_laws lmt_simulation)
lmt_unit_test(test_real_mount lmt_study)
lmt_unit_test(test_study lmt_study)
lmt_unit_test(test_mirror lmt_mirror)
lmt_unit_test(test_mirror_supervisor lmt_mirror)
lmt_unit_test(test_motion lmt_motion)
lmt_unit_test(test_slew_closed_loop lmt_motion lmt_control lmt_plant)
lmt_unit_test(test_limits lmt_motion)
lmt_unit_test(test_telemetry lmt_telemetry lmt_dds)
lmt_unit_test(test_supervisor lmt_simulation)
lmt_unit_test(test_operations lmt_simulation)
lmt_unit_test(test_transitions lmt_simulation)
target_compile_definitions(test_transitions PRIVATE LMT_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
lmt_unit_test(test_realtime lmt_service)
lmt_unit_test(test_keystore lmt_dds)
target_compile_definitions(test_keystore PRIVATE LMT_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
lmt_unit_test(test_defence lmt_service lmt_plausible lmt_simulation)
lmt_unit_test(test_colocation lmt_service)
lmt_unit_test(test_component lmt_service)
lmt_unit_test(test_inlet lmt_service)
lmt_unit_test(test_notify lmt_service)  # sd_notify against a socket the test binds

if(LMT_BUILD_BENCH AND NOT LMT_SANITIZE)
  find_package(benchmark REQUIRED)
  add_executable(bench_sim bench/bench_sim.cpp)
  target_link_libraries(bench_sim PRIVATE lmt_study benchmark::benchmark)
  # A smoke run so the benchmark cannot rot; the numbers themselves are read from its output.
  add_test(NAME bench_sim_smoke COMMAND bench_sim --benchmark_min_time=0.05)
  set_tests_properties(bench_sim_smoke PROPERTIES LABELS bench)
  add_executable(bench_telemetry bench/bench_telemetry.cpp)
  target_link_libraries(bench_telemetry PRIVATE lmt_telemetry lmt_dds benchmark::benchmark)
  add_test(NAME bench_telemetry_smoke COMMAND bench_telemetry --benchmark_min_time=0.05)
  set_tests_properties(bench_telemetry_smoke PROPERTIES LABELS bench)
endif()

# Integration tests: real executables, as a user runs them (Release tree only).
if(NOT LMT_SANITIZE)
  add_executable(test_lmt_sim integration/test_lmt_sim.cpp)
  target_link_libraries(test_lmt_sim PRIVATE lmt_astro GTest::gtest_main)
  target_compile_definitions(test_lmt_sim PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_lmt_sim lmt-sim)
  gtest_discover_tests(test_lmt_sim PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)
  add_executable(test_lmt_pointing integration/test_lmt_pointing.cpp)
  target_link_libraries(test_lmt_pointing PRIVATE lmt_astro GTest::gtest_main)
  target_compile_definitions(test_lmt_pointing PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_lmt_pointing lmt-pointing lmt-sim)
  gtest_discover_tests(test_lmt_pointing PROPERTIES LABELS integration TIMEOUT 120)
  add_executable(test_lmt_study integration/test_lmt_study.cpp)
  target_link_libraries(test_lmt_study PRIVATE lmt_util GTest::gtest_main)
  target_compile_definitions(test_lmt_study PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_lmt_study lmt-study)
  gtest_discover_tests(test_lmt_study PROPERTIES LABELS integration TIMEOUT 120)
endif()

# Multi-process tests of the distributed system: each on its own DDS domain (111-130).
if(NOT LMT_SANITIZE)
  add_executable(test_stack integration/test_stack.cpp)
  target_link_libraries(test_stack PRIVATE lmt_simulation lmt_service lmt_weather GTest::gtest_main)
  target_compile_definitions(test_stack PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_stack lmt-plant lmt-ephemeris lmt-axis-controller lmt-mirror-controller lmtctl lmt-weather lmt-telemetry lmt-report)
  gtest_discover_tests(test_stack PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)

  # DDS Security (issue 14, domains 20-39): the secured stack, refusals, expiry, restarts; Event
  # sources and revocation (issue 22; lmt-web on HTTP port 18025).
  add_executable(lmt-intruder integration/intruder.cpp)
  target_link_libraries(lmt-intruder PRIVATE lmt_service)
  add_executable(test_security integration/test_security.cpp)
  target_link_libraries(test_security PRIVATE lmt_simulation lmt_service GTest::gtest_main)
  target_compile_definitions(test_security PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
                             LMT_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  add_dependencies(test_security lmt-plant lmt-drive lmt-ephemeris lmt-axis-controller lmt-mirror-controller lmt-telemetry
                   lmtctl lmt-intruder lmt-web)
  gtest_discover_tests(test_security PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)

  # Voices that silence cannot steal (issue 22, domains 221-222): lmt-intruder forges AxisState, SimClock.
  add_executable(test_voices integration/test_voices.cpp)
  target_link_libraries(test_voices PRIVATE lmt_simulation lmt_service GTest::gtest_main)
  target_compile_definitions(test_voices PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_voices lmt-plant lmt-ephemeris lmt-axis-controller lmtctl lmt-intruder)
  gtest_discover_tests(test_voices PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)

  # lmt-mirror-controller killed and restarted with --state-file (domain 160).
  add_executable(test_mirror_restart integration/test_mirror_restart.cpp)
  target_link_libraries(test_mirror_restart PRIVATE lmt_simulation lmt_service GTest::gtest_main)
  target_compile_definitions(test_mirror_restart PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_mirror_restart lmt-plant lmt-axis-controller lmt-mirror-controller lmtctl)
  gtest_discover_tests(test_mirror_restart PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)

  # Safe pointing with real daemons: keyhole, parked / estop, cable wrap, default duration
  # (domains 140-149).
  add_executable(test_pointing_stack integration/test_pointing.cpp)
  target_link_libraries(test_pointing_stack PRIVATE lmt_simulation lmt_service GTest::gtest_main)
  target_compile_definitions(test_pointing_stack PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_pointing_stack lmt-plant lmt-ephemeris lmt-axis-controller lmtctl)
  gtest_discover_tests(test_pointing_stack PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)

  # The telemetry recorder with real daemons (domains 131-135; recording as a duty: 201-203).
  add_executable(test_telemetry_stack integration/test_telemetry_stack.cpp)
  target_link_libraries(test_telemetry_stack PRIVATE lmt_simulation lmt_telemetry lmt_service GTest::gtest_main)
  target_compile_definitions(test_telemetry_stack PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_telemetry_stack lmt-plant lmt-ephemeris lmt-axis-controller lmt-telemetry lmtctl)
  gtest_discover_tests(test_telemetry_stack PROPERTIES LABELS integration TIMEOUT 600 RUN_SERIAL TRUE)

  # Safe operations: limits, slews, lost references, daemons killed and restarted (domains 150-159).
  add_executable(test_safety integration/test_safety.cpp)
  target_link_libraries(test_safety PRIVATE lmt_simulation lmt_service GTest::gtest_main)
  target_compile_definitions(test_safety PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_safety lmt-plant lmt-ephemeris lmt-axis-controller lmtctl lmt-intruder)
  gtest_discover_tests(test_safety PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)
  # Faults and hostile inputs: a rogue participant against a tracking stack (domains 1-19).
  add_executable(test_bounds_stack integration/test_bounds.cpp)
  target_link_libraries(test_bounds_stack PRIVATE lmt_client lmt_bus lmt_service GTest::gtest_main)
  target_compile_definitions(test_bounds_stack PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_bounds_stack lmt-ephemeris lmt-web lmtctl)
  gtest_discover_tests(test_bounds_stack PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)
  add_executable(test_defence_stack integration/test_defence.cpp)
  target_link_libraries(test_defence_stack PRIVATE lmt_simulation lmt_telemetry lmt_service GTest::gtest_main)
  target_compile_definitions(test_defence_stack PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_defence_stack lmt-plant lmt-ephemeris lmt-axis-controller lmt-telemetry lmtctl)
  gtest_discover_tests(test_defence_stack PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)
endif()

# A daemon under a notification socket the test binds, as systemd runs a Type=notify unit with
# WatchdogSec: READY=1, WATCHDOG=1, none while held, STOPPING=1 (domain 213; issue 26).
if(NOT LMT_SANITIZE)
  add_executable(test_notify_stack integration/test_notify_stack.cpp)
  target_link_libraries(test_notify_stack PRIVATE lmt_util GTest::gtest_main)
  target_compile_definitions(test_notify_stack PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_notify_stack lmt-drive)
  gtest_discover_tests(test_notify_stack PROPERTIES LABELS integration TIMEOUT 60 RUN_SERIAL TRUE)
endif()

# indi_lmt_telescope under a real indiserver, driven by indi_setprop / indi_eval / indi_getprop
# (DDS domain 40, TCP port 17600). One process shares the stack across its cases: one ctest entry.
if(NOT LMT_SANITIZE)
  add_executable(test_indi integration/test_indi.cpp)
  target_link_libraries(test_indi PRIVATE lmt_simulation lmt_service GTest::gtest_main)
  target_compile_definitions(test_indi PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_indi indi_lmt_telescope lmt-plant lmt-ephemeris lmt-axis-controller lmtctl)
  add_test(NAME indi_driver COMMAND test_indi)
  set_tests_properties(indi_driver PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)
endif()

# An operator timeline in lmt-sim and in the stack in lockstep: the same state, acks and Events
# (domain 200), and with the plant and the controller co-located in lmt-drive (domain 185).
if(NOT LMT_SANITIZE)
  add_executable(test_timeline integration/test_timeline.cpp)
  target_link_libraries(test_timeline PRIVATE lmt_simulation lmt_service GTest::gtest_main)
  target_compile_definitions(test_timeline PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_timeline lmt-plant lmt-ephemeris lmt-axis-controller lmt-drive)
  gtest_discover_tests(test_timeline PROPERTIES LABELS integration TIMEOUT 400 RUN_SERIAL TRUE)
endif()

# deploy/ scripts: stack.sh end to end (domain 126), systemd units through systemd-analyze.
if(NOT LMT_SANITIZE)
  add_test(NAME stack_sh COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/stack_sh.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
  set_tests_properties(stack_sh PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)
  add_test(NAME systemd_units COMMAND ${CMAKE_SOURCE_DIR}/deploy/systemd/verify.sh)
  set_tests_properties(systemd_units PROPERTIES LABELS integration
                       ENVIRONMENT LMT_BIN=${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
  # The architecture diagram names every topic and daemon, and its SVG is rendered from it.
  add_test(NAME docs_diagram COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/docs/check_diagram.sh)
  set_tests_properties(docs_diagram PROPERTIES LABELS unit)
endif()

# lmt-web against a running stack (DDS domain 60, HTTP 18000-18001): the API, then the page in
# headless Chromium (Debian's chromium, chromium-driver, python3-selenium: /usr/bin/python3);
# screenshots in <build>/web-artifacts.
if(NOT LMT_SANITIZE)
  find_program(LMT_SYSTEM_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH REQUIRED)
  add_test(NAME web_console COMMAND ${LMT_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/web/test_web_console.py
           --bin ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} --out ${CMAKE_BINARY_DIR}/web-artifacts --domain 60 --port 18000 --budget 480)
  set_tests_properties(web_console PROPERTIES LABELS integration TIMEOUT 600 RUN_SERIAL TRUE)
endif()

# lmt-sim --db and lmt-report: the report of a record against lmt-sim's summary, batch and
# distributed lockstep (DDS domain 136), figures, bad input (Release tree only).
if(NOT LMT_SANITIZE)
  add_executable(test_report integration/test_report.cpp)
  target_link_libraries(test_report PRIVATE lmt_simulation GTest::gtest_main)
  target_compile_definitions(test_report PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_report lmt-sim lmt-report lmt-plant lmt-ephemeris lmt-axis-controller lmt-telemetry)
  gtest_discover_tests(test_report PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)
endif()

# libFuzzer over every parser of outside input (LMT_FUZZ=ON, clang; deploy/test.sh builds it in
# build/fuzz and runs it for a short time; longer runs: tests/fuzz/README.md).
if(LMT_FUZZ)
  add_executable(fuzz_inputs fuzz/fuzz_inputs.cpp)
  target_link_libraries(fuzz_inputs PRIVATE lmt_simulation lmt_operator lmt_web_api lmt_dds lmt_weather)
  target_link_options(fuzz_inputs PRIVATE -fsanitize=fuzzer)
  # New inputs go to the first directory (the build tree's), never into the seed corpus.
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/fuzz-corpus)
  add_test(NAME fuzz_inputs_short COMMAND fuzz_inputs -max_total_time=60 -rss_limit_mb=4096
           -dict=${CMAKE_CURRENT_SOURCE_DIR}/fuzz/inputs.dict ${CMAKE_CURRENT_BINARY_DIR}/fuzz-corpus
           ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus)
  set_tests_properties(fuzz_inputs_short PROPERTIES LABELS fuzz TIMEOUT 300)
endif()

# A fleet: two mounts on one domain, each its own daemons, one recorder (domains 81-82); and
# deploy/stack.sh up --mounts (domain 83). Issue 15.
if(NOT LMT_SANITIZE)
  add_executable(test_fleet integration/test_fleet.cpp)
  target_link_libraries(test_fleet PRIVATE lmt_simulation lmt_telemetry lmt_service GTest::gtest_main)
  target_compile_definitions(test_fleet PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(test_fleet lmt-plant lmt-ephemeris lmt-axis-controller lmt-telemetry lmt-report lmt-sim lmtctl)
  gtest_discover_tests(test_fleet PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)
  # stack.sh up --shm (issue 26): the loop over iceoryx's shared memory, in a network and a mount
  # namespace of its own (its own lo, /tmp and /dev/shm: RouDi's), against loopback UDP (domain 188).
  add_test(NAME shm_stack COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/shm_stack.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
  set_tests_properties(shm_stack PROPERTIES LABELS integration TIMEOUT 240 RUN_SERIAL TRUE)
  add_test(NAME fleet_stack_sh COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/fleet_stack_sh.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
  set_tests_properties(fleet_stack_sh PROPERTIES LABELS integration TIMEOUT 120 RUN_SERIAL TRUE)
endif()

# The stack across three hosts as network namespaces (root; tests/integration/netns): lockstep,
# loss, shaping and a partition on the links. Its own domain inside the namespaces. Issue 15.
if(NOT LMT_SANITIZE)
  add_executable(test_netns integration/netns/test_netns.cpp)
  target_link_libraries(test_netns PRIVATE lmt_simulation lmt_telemetry lmt_service GTest::gtest_main)
  target_compile_definitions(test_netns PRIVATE LMT_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
                             LMT_NETNS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/integration/netns")
  add_dependencies(test_netns lmt-plant lmt-ephemeris lmt-axis-controller lmt-mirror-controller lmt-telemetry lmtctl)
  gtest_discover_tests(test_netns PROPERTIES LABELS integration TIMEOUT 300 RUN_SERIAL TRUE)
  # indiserver's port kept to loopback by stack.sh's nftables table (root; issue 22; domain 84).
  add_test(NAME indi_loopback COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/netns/indi_loopback.sh
           ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
  set_tests_properties(indi_loopback PROPERTIES LABELS integration TIMEOUT 120 RUN_SERIAL TRUE)
endif()
