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

# OpenImageIO's services in a module loaded on first use (oiio/spangle_oiio.h),
# and the loader that finds it.
add_library(spangle_oiio MODULE oiio/module.cpp)
target_link_libraries(spangle_oiio PRIVATE OpenImageIO::OpenImageIO)
set_target_properties(spangle_oiio PROPERTIES PREFIX "" CXX_VISIBILITY_PRESET hidden
                                              LIBRARY_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}")
install(TARGETS spangle_oiio LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/spangle)
# Finding spangle's own modules (module_loader.h).
add_library(spangle_module_loader STATIC module_loader.cpp)
target_link_libraries(spangle_module_loader PUBLIC spangle_options PRIVATE ${CMAKE_DL_LIBS})
add_library(spangle_oiio_loader STATIC oiio/loader.cpp)
target_link_libraries(spangle_oiio_loader PUBLIC spangle_options PRIVATE spangle_module_loader)
target_compile_definitions(spangle_oiio_loader PRIVATE
  SPANGLE_OIIO_BUILD_PATH="$<TARGET_FILE:spangle_oiio>"
  SPANGLE_OIIO_INSTALL_PATH="${CMAKE_INSTALL_FULL_LIBDIR}/spangle/spangle_oiio.so")

# --view's web page server (view/spangle_view.h): cpp-httplib and what it
# brings (OpenSSL, zlib, Brotli) in a module loaded only by --view. Debian's
# cpp-httplib has no CMake config: pkg-config finds it.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_library(spangle_view MODULE view/module.cpp)
target_link_libraries(spangle_view PRIVATE PkgConfig::HTTPLIB Threads::Threads)
set_target_properties(spangle_view PROPERTIES PREFIX "" CXX_VISIBILITY_PRESET hidden
                                              LIBRARY_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}")
install(TARGETS spangle_view LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/spangle)
# Its loader, for the render's --view (render/view_server.cpp).
add_library(spangle_view_loader INTERFACE)
target_link_libraries(spangle_view_loader INTERFACE spangle_module_loader)
target_compile_definitions(spangle_view_loader INTERFACE
  SPANGLE_VIEW_BUILD_PATH="$<TARGET_FILE:spangle_view>"
  SPANGLE_VIEW_INSTALL_PATH="${CMAKE_INSTALL_FULL_LIBDIR}/spangle/spangle_view.so")

add_library(spangle_stdlib STATIC
  stdlib/surfaces.cpp stdlib/lights.cpp stdlib/displacement.cpp stdlib/atmosphere.cpp stdlib/displays.cpp stdlib/stdlib.cpp)
target_link_libraries(spangle_stdlib PUBLIC spangle_sdk PRIVATE spangle_options spangle_oiio_loader OpenEXR::OpenEXR)
