# lmt-axis-controller: the ControllerBank on DDS; owns SLEW, STOP, SET_CONTROLLER, SET_GAINS.
add_executable(lmt-axis-controller main.cpp)
target_link_libraries(lmt-axis-controller PRIVATE lmt_simulation lmt_service lmt_motion lmt_operator)
