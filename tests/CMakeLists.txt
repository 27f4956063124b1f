find_package(GTest CONFIG REQUIRED)
include(GoogleTest)

add_executable(spangle_tests
  test_rib.cpp test_image.cpp test_raster.cpp test_geometry.cpp test_cli.cpp test_fuzz.cpp test_shading.cpp)
target_link_libraries(spangle_tests PRIVATE spangle_core GTest::gtest_main)
target_compile_definitions(spangle_tests PRIVATE
  SPANGLE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SPANGLE_SHARED_SCENES="${PROJECT_SOURCE_DIR}/../shared/scenes"
  SPANGLE_BINARY="$<TARGET_FILE:spangle>")
add_dependencies(spangle_tests spangle)
gtest_discover_tests(spangle_tests DISCOVERY_TIMEOUT 60)
