# The ephemeris component (service/component.hpp): owns TRACK; streams the star's TrackReference
# samples ahead of time.
add_library(lmt_ephemeris_daemon ephemeris.cpp)
target_include_directories(lmt_ephemeris_daemon PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(lmt_ephemeris_daemon PUBLIC lmt_config lmt_service lmt_tracking lmt_client lmt_bus lmt_weather)
add_executable(lmt-ephemeris main.cpp)
target_link_libraries(lmt-ephemeris PRIVATE lmt_ephemeris_daemon)
