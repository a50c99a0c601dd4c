# The simulated mount: RK4 at 1 ms on the model, disturbances, friction, mismatch, encoders; the
# drive's interlock and the mirror's.
add_library(lmt_plant plant.cpp interlock.cpp mirror_interlock.cpp)
target_include_directories(lmt_plant PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(lmt_plant PUBLIC lmt_model spdlog::spdlog)

# The plant component (service/component.hpp), for lmt-plant and for lmt-drive (services/drive).
add_library(lmt_plant_daemon daemon/plant_daemon.cpp)
target_link_libraries(lmt_plant_daemon PUBLIC lmt_plant lmt_config lmt_service lmt_motion)
add_executable(lmt-plant daemon/main.cpp)
target_link_libraries(lmt-plant PRIVATE lmt_plant_daemon)
