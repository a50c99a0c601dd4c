# The recorder component (service/component.hpp) and lmt-telemetry: the recorder (record) and the
# record's readers (export, info).
add_library(lmt_recorder_daemon recorder.cpp)
target_include_directories(lmt_recorder_daemon PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(lmt_recorder_daemon PUBLIC lmt_telemetry lmt_service)
add_executable(lmt-telemetry main.cpp)
target_link_libraries(lmt-telemetry PRIVATE lmt_recorder_daemon)
