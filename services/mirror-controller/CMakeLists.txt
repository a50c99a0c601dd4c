# The mirror controller component (service/component.hpp), for lmt-mirror-controller and for
# lmt-drive (services/drive).
add_library(lmt_mirror_controller_daemon mirror_controller.cpp)
target_include_directories(lmt_mirror_controller_daemon PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(lmt_mirror_controller_daemon PUBLIC lmt_config lmt_service)
# lmt-mirror-controller: the liquid mirror's spin law on DDS; owns mirror-focal-length, mirror-stop.
add_executable(lmt-mirror-controller main.cpp)
target_link_libraries(lmt-mirror-controller PRIVATE lmt_mirror_controller_daemon)
