# lmt-drive: the plant, axis controller and mirror controller components co-located in one
# process (issue 11), by the same runner as each daemon alone (service/component.hpp).
add_executable(lmt-drive main.cpp)
target_link_libraries(lmt-drive PRIVATE lmt_plant_daemon lmt_axis_controller_daemon lmt_mirror_controller_daemon)
