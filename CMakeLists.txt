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
option(SPANGLE_TSAN "Build with ThreadSanitizer (run with TSAN_OPTIONS from tests/tsan.supp, see README)" OFF)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(SpangleDependencies)
include(GNUInstallDirs)

# The folders depend on each other one way only (README, Layout). The build
# refuses an #include that points up or sideways.
include(SpangleLayering)
spangle_check_layering("${CMAKE_CURRENT_SOURCE_DIR}")

if(SPANGLE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(SPANGLE_TSAN)
  if(SPANGLE_SANITIZE)
    message(FATAL_ERROR "SPANGLE_TSAN and SPANGLE_SANITIZE cannot be combined")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

set(SPANGLE_GEN "${CMAKE_CURRENT_BINARY_DIR}/generated")
set(SPANGLE_PLUGIN_DIR "${CMAKE_INSTALL_FULL_LIBDIR}/spangle/plugins")

# Options every library of the renderer shares.
add_library(spangle_options INTERFACE)
target_include_directories(spangle_options INTERFACE "${CMAKE_CURRENT_SOURCE_DIR}" "${SPANGLE_GEN}")
# -fno-trapping-math: spangle never traps floating-point exceptions; saying
# so lets the compiler turn selects on floats into vector blends (the SDK's
# lighting loops). Results are unchanged.
# -fno-math-errno: nothing reads errno after a math call, so sqrt() is one
# instruction. Results are unchanged.
target_compile_options(spangle_options INTERFACE -Wall -Wextra -Wno-unused-parameter -fno-trapping-math -fno-math-errno)
# The instruction set: x86-64-v2 (SSSE3, SSE4.1/4.2, every x86-64 CPU since
# 2009) lets the shading loops load three-float vectors. No FMA (v3), so
# the arithmetic, and the pixels, are those of a plain x86-64 build.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  set(SPANGLE_ARCH "x86-64-v2" CACHE STRING "-march for spangle's own code (empty: the compiler's default)")
else()
  set(SPANGLE_ARCH "" CACHE STRING "-march for spangle's own code (empty: the compiler's default)")
endif()
if(SPANGLE_ARCH)
  target_compile_options(spangle_options INTERFACE -march=${SPANGLE_ARCH})
endif()

# One library per folder, each linking only the ones below it:
#   core, plugins  <-  dicing, shading  <-  rsl  <-  io  <-  render  <-  benchmarks
add_subdirectory(core)
add_subdirectory(plugins)
add_subdirectory(dicing)
add_subdirectory(shading)
add_subdirectory(rsl)
add_subdirectory(io)
add_subdirectory(render)

# The program: the CLI, with the benchmark suite's `bench` subcommand linked
# in (it registers itself, so render/ does not know about benchmarks/).
add_executable(spangle render/main.cpp)
target_link_libraries(spangle PRIVATE spangle_render)
if(SPANGLE_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
  target_link_libraries(spangle PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,spangle_bench>")
endif()

install(TARGETS spangle RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(PROGRAMS farm/spangle-farm DESTINATION ${CMAKE_INSTALL_BINDIR})  # beside the program, which it runs
install(TARGETS spangle_sdk EXPORT spangleTargets)
install(DIRECTORY plugins/include/spangle DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT spangleTargets NAMESPACE spangle:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/spangle)
install(DIRECTORY DESTINATION ${CMAKE_INSTALL_LIBDIR}/spangle/plugins)
install(DIRECTORY benchmarks/scenes DESTINATION ${CMAKE_INSTALL_DATADIR}/spangle/benchmarks)
include(CMakePackageConfigHelpers)
set(SPANGLE_PLUGIN_REL "${CMAKE_INSTALL_LIBDIR}/spangle/plugins")
configure_package_config_file(cmake/spangleConfig.cmake.in "${CMAKE_CURRENT_BINARY_DIR}/spangleConfig.cmake"
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/spangle PATH_VARS SPANGLE_PLUGIN_REL)
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/spangleConfigVersion.cmake"
  COMPATIBILITY SameMinorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/spangleConfig.cmake" "${CMAKE_CURRENT_BINARY_DIR}/spangleConfigVersion.cmake"
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/spangle)

if(SPANGLE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# A ThreadSanitizer build carries its suppressions (tests/tsan.supp: TBB's
# uninstrumented internals) in its programs, so every run uses them.
if(SPANGLE_TSAN)
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/tests/tsan.supp")
  file(READ "${CMAKE_CURRENT_SOURCE_DIR}/tests/tsan.supp" spangle_tsan_supp)
  file(WRITE "${SPANGLE_GEN}/tsan_suppressions.cpp"
       "extern \"C\" const char* __tsan_default_suppressions() {\n  return R\"supp(${spangle_tsan_supp})supp\";\n}\n")
  foreach(t spangle spangle_tests)
    if(TARGET ${t})
      target_sources(${t} PRIVATE "${SPANGLE_GEN}/tsan_suppressions.cpp")
    endif()
  endforeach()
endif()
