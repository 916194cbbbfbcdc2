find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB SPH_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(sph_tests ${SPH_TEST_SOURCES})
target_link_libraries(sph_tests PRIVATE sph_engine GTest::gtest GTest::gtest_main)
target_compile_definitions(sph_tests PRIVATE SPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             SPH_BINARY="$<TARGET_FILE:sph>")
gtest_discover_tests(sph_tests DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")

# Snapshots read back by the VTK library (python3-vtk9 from Debian, under Debian's python3).
add_test(NAME vtk_readback COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/vtk_readback.py
                                   $<TARGET_FILE:sph> ${PROJECT_SOURCE_DIR})
