# The axis controller component (service/component.hpp), for lmt-axis-controller and for
# lmt-drive (services/drive).
add_library(lmt_axis_controller_daemon axis_controller.cpp)
target_include_directories(lmt_axis_controller_daemon PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(lmt_axis_controller_daemon PUBLIC lmt_config lmt_service lmt_motion lmt_operator)
# lmt-axis-controller: the ControllerBank on DDS; owns SLEW, STOP, SET_CONTROLLER, SET_GAINS.
add_executable(lmt-axis-controller main.cpp)
target_link_libraries(lmt-axis-controller PRIVATE lmt_axis_controller_daemon)
