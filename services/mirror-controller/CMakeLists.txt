# lmt-mirror-controller: the liquid mirror's spin law on DDS; owns mirror-focal-length, mirror-stop.
# Its code compiled once, for lmt-mirror-controller and for lmt-drive (services/drive).
add_library(lmt_mirror_controller_daemon OBJECT main.cpp)
target_link_libraries(lmt_mirror_controller_daemon PUBLIC lmt_config lmt_service)
add_executable(lmt-mirror-controller ${CMAKE_SOURCE_DIR}/common/service/entry_main.cpp)
target_compile_definitions(lmt-mirror-controller PRIVATE LMT_ENTRY=mirror_controller_main)
target_link_libraries(lmt-mirror-controller PRIVATE lmt_mirror_controller_daemon)
