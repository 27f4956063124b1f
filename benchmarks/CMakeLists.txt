# The scene suite (`spangle bench`: it registers the subcommand with the CLI)
# with its independent ray-cast reference, and the micro-benchmarks.
add_library(spangle_bench STATIC suite.cpp suite_sections.cpp reference.cpp)
target_link_libraries(spangle_bench PUBLIC spangle_render PRIVATE spangle_oiio_loader OpenEXR::OpenEXR CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(spangle_bench PRIVATE SPANGLE_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
  SPANGLE_BENCH_SCENES="${CMAKE_CURRENT_SOURCE_DIR}/scenes"
  SPANGLE_SCENES="${PROJECT_SOURCE_DIR}/scenes"
  SPANGLE_SHARED_SCENES="${PROJECT_SOURCE_DIR}/../shared/scenes")

find_package(benchmark CONFIG REQUIRED)
add_executable(spangle_microbench micro.cpp)
target_link_libraries(spangle_microbench PRIVATE spangle_render benchmark::benchmark)
target_compile_definitions(spangle_microbench PRIVATE SPANGLE_RSL_SHADERS="${PROJECT_SOURCE_DIR}/rsl/shaders")
