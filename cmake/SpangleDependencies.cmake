# Finds the fixed dependencies of spangle and repairs the three Debian 12
# packages whose CMake configs are broken (see ../shared/DEPENDENCIES.md):
# OpenColorIO (wrong include dir), OpenImageIO (names /usr/include/opencv4),
# OpenSubdiv (config names static libraries Debian does not ship).

find_package(Threads REQUIRED)
find_package(TBB CONFIG REQUIRED)
find_package(Imath CONFIG REQUIRED)
find_package(OpenEXR CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(fmt CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)

# OpenImageIO: drop the opencv4 include directory that only exists with
# libopencv-dev installed (no OIIO header needs it).
find_package(OpenImageIO CONFIG REQUIRED)
foreach(prop INTERFACE_INCLUDE_DIRECTORIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES)
  get_target_property(_dirs OpenImageIO::OpenImageIO ${prop})
  if(_dirs)
    list(FILTER _dirs EXCLUDE REGEX "opencv")
    set_target_properties(OpenImageIO::OpenImageIO PROPERTIES ${prop} "${_dirs}")
  endif()
endforeach()

# OpenColorIO: the config lives in /usr/share/cmake and declares /include.
find_package(OpenColorIO CONFIG REQUIRED PATHS /usr/share/cmake)
find_path(SPANGLE_OCIO_INCLUDE OpenColorIO/OpenColorIO.h REQUIRED)
set_target_properties(OpenColorIO::OpenColorIO PROPERTIES
  INTERFACE_INCLUDE_DIRECTORIES "${SPANGLE_OCIO_INCLUDE}")

# OpenSubdiv: find the header and libosdCPU (Far, Sdc, Vtr, Bfr) ourselves.
find_package(OpenSubdivLocal REQUIRED)
