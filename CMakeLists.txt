cmake_minimum_required(VERSION 3.25)
project(spangle VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SPANGLE_BUILD_TESTS "Build the test suite" ON)
option(SPANGLE_BUILD_BENCHMARKS "Build the benchmarks" ON)
option(SPANGLE_SANITIZE "Build with ASan and UBSan" OFF)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(SpangleDependencies)

if(SPANGLE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# Generated headers: the version and the built-in OCIO config.
set(SPANGLE_GEN "${CMAKE_CURRENT_BINARY_DIR}/generated")
configure_file(core/version.h.in "${SPANGLE_GEN}/spangle_version.h" @ONLY)
file(READ io/ocio/config.ocio SPANGLE_OCIO_CONFIG)
configure_file(io/ocio/builtin_config.h.in "${SPANGLE_GEN}/spangle_builtin_ocio.h" @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS io/ocio/config.ocio)

# The renderer as a library (the CLI, tests and benchmarks link it).
add_library(spangle_core STATIC
  core/error.cpp core/params.cpp core/camera.cpp core/stats.cpp core/filter.cpp
  core/hider.cpp core/render.cpp core/ri.cpp
  dicing/surface.cpp dicing/quadrics.cpp dicing/polygons.cpp dicing/dicer.cpp
  shading/shader.cpp shading/registry.cpp shading/shading_system.cpp shading/host.cpp
  plugins/stdlib/surfaces.cpp plugins/stdlib/lights.cpp plugins/stdlib/displacement.cpp
  plugins/stdlib/displays.cpp plugins/stdlib/stdlib.cpp
  io/rib_lexer.cpp io/rib_parser.cpp io/color.cpp io/image_output.cpp io/frame_output.cpp)
include(GNUInstallDirs)
target_include_directories(spangle_core PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}" "${SPANGLE_GEN}"
  "${CMAKE_CURRENT_SOURCE_DIR}/plugins/include")
set(SPANGLE_PLUGIN_DIR "${CMAKE_INSTALL_FULL_LIBDIR}/spangle/plugins")
target_compile_definitions(spangle_core PRIVATE SPANGLE_PLUGIN_INSTALL_DIR="${SPANGLE_PLUGIN_DIR}")
target_compile_options(spangle_core PRIVATE -Wall -Wextra -Wno-unused-parameter)
target_link_libraries(spangle_core PUBLIC
  Imath::Imath TBB::tbb OpenImageIO::OpenImageIO OpenColorIO::OpenColorIO OpenEXR::OpenEXR
  OpenSubdiv::osdCPU CLI11::CLI11 fmt::fmt nlohmann_json::nlohmann_json Threads::Threads ${CMAKE_DL_LIBS})

add_executable(spangle core/main.cpp core/cli.cpp benchmarks/suite.cpp benchmarks/reference.cpp)
target_link_libraries(spangle PRIVATE spangle_core)
target_compile_definitions(spangle PRIVATE SPANGLE_BUILD_TYPE="${CMAKE_BUILD_TYPE}"
  SPANGLE_BENCH_SCENES="${CMAKE_CURRENT_SOURCE_DIR}/benchmarks/scenes")

# The plugin SDK: headers only, exported for find_package(spangle).
add_library(spangle_sdk INTERFACE)
add_library(spangle::sdk ALIAS spangle_sdk)
set_target_properties(spangle_sdk PROPERTIES EXPORT_NAME sdk)
target_include_directories(spangle_sdk INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/plugins/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(spangle_sdk INTERFACE Imath::Imath)
file(STRINGS plugins/include/spangle/plugin.h _abi REGEX "^#define SPANGLE_ABI_VERSION")
string(REGEX MATCH "[0-9]+" SPANGLE_ABI "${_abi}")

install(TARGETS spangle RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS spangle_sdk EXPORT spangleTargets)
install(DIRECTORY plugins/include/spangle DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT spangleTargets NAMESPACE spangle:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/spangle)
install(DIRECTORY DESTINATION ${CMAKE_INSTALL_LIBDIR}/spangle/plugins)
install(DIRECTORY benchmarks/scenes DESTINATION ${CMAKE_INSTALL_DATADIR}/spangle/benchmarks)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/spangleConfig.cmake.in "${CMAKE_CURRENT_BINARY_DIR}/spangleConfig.cmake"
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/spangle)
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/spangleConfigVersion.cmake"
  COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/spangleConfig.cmake" "${CMAKE_CURRENT_BINARY_DIR}/spangleConfigVersion.cmake"
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/spangle)

if(SPANGLE_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

if(SPANGLE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
