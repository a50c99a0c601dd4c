# lmt-ephemeris: owns TRACK; streams the star's TrackReference samples ahead of time.
add_executable(lmt-ephemeris main.cpp)
target_link_libraries(lmt-ephemeris PRIVATE lmt_config lmt_service lmt_tracking lmt_client lmt_bus lmt_weather)
