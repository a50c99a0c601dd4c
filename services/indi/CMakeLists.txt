# indi_lmt_telescope: the INDI driver (Debian libindi-dev 1.9.9, libnova-dev for libastro.h).
# pkg-config libindi gives only the include path; libindidriver provides main().
find_path(INDI_INCLUDE_DIR inditelescope.h PATH_SUFFIXES libindi REQUIRED)
find_library(INDI_DRIVER_LIBRARY indidriver REQUIRED)
add_executable(indi_lmt_telescope main.cpp lmt_telescope.cpp)
target_include_directories(indi_lmt_telescope SYSTEM PRIVATE ${INDI_INCLUDE_DIR})
target_link_libraries(indi_lmt_telescope PRIVATE lmt_remote lmt_service lmt_astro lmt_model lmt_mirror
                      ${INDI_DRIVER_LIBRARY})
