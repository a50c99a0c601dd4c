# The robustness study: laws x conditions over the batch closed loop, on every core.
add_executable(lmt-study main.cpp)
target_link_libraries(lmt-study PRIVATE lmt_study)
