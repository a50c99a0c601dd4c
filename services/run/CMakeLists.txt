# lmt-run: any loop daemons' components in one process, by name (service/component.hpp).
add_executable(lmt-run main.cpp)
target_link_libraries(lmt-run PRIVATE lmt_plant_daemon lmt_axis_controller_daemon lmt_mirror_controller_daemon
                      lmt_ephemeris_daemon lmt_recorder_daemon)
