# The plugin SDK (headers only, exported for find_package(spangle)) and the
# standard library of shaders and display drivers, written against it and
# linked into the renderer through the same query function a plugin exports.
add_library(spangle_sdk INTERFACE)
add_library(spangle::sdk ALIAS spangle_sdk)
set_target_properties(spangle_sdk PROPERTIES EXPORT_NAME sdk)
target_include_directories(spangle_sdk INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(spangle_sdk INTERFACE Imath::Imath)
file(STRINGS include/spangle/plugin.h _abi REGEX "^#define SPANGLE_ABI_VERSION")
string(REGEX MATCH "[0-9]+" _abi_num "${_abi}")
set(SPANGLE_ABI "${_abi_num}" PARENT_SCOPE)

add_library(spangle_stdlib STATIC
  stdlib/surfaces.cpp stdlib/lights.cpp stdlib/displacement.cpp stdlib/displays.cpp stdlib/stdlib.cpp)
target_link_libraries(spangle_stdlib PUBLIC spangle_sdk PRIVATE spangle_options OpenImageIO::OpenImageIO)
