# lmt-drive: lmt-plant, lmt-axis-controller and lmt-mirror-controller co-located in one process
# (issue 11): their own sources, built without their main() (LMT_COLOCATED).
add_executable(lmt-drive main.cpp ${CMAKE_SOURCE_DIR}/plant/daemon/main.cpp
                         ${CMAKE_SOURCE_DIR}/services/axis-controller/main.cpp
                         ${CMAKE_SOURCE_DIR}/services/mirror-controller/main.cpp)
target_compile_definitions(lmt-drive PRIVATE LMT_COLOCATED)
target_link_libraries(lmt-drive PRIVATE lmt_plant lmt_simulation lmt_service lmt_motion lmt_operator)
