# lmt-axis-controller: the ControllerBank on DDS; owns SLEW, STOP, SET_CONTROLLER, SET_GAINS.
# Its code compiled once, for lmt-axis-controller and for lmt-drive (services/drive).
add_library(lmt_axis_controller_daemon OBJECT main.cpp)
target_link_libraries(lmt_axis_controller_daemon PUBLIC lmt_config lmt_service lmt_motion lmt_operator)
add_executable(lmt-axis-controller ${CMAKE_SOURCE_DIR}/common/service/entry_main.cpp)
target_compile_definitions(lmt-axis-controller PRIVATE LMT_ENTRY=axis_controller_main)
target_link_libraries(lmt-axis-controller PRIVATE lmt_axis_controller_daemon)
