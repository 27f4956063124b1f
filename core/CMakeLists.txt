# The vocabulary (math, errors, parameters, options and camera, attributes,
# grids, stats, filters) and the hider. Depends on no other folder.
configure_file(version.h.in "${SPANGLE_GEN}/spangle_version.h" @ONLY)
add_library(spangle_core STATIC
  error.cpp names.cpp checkpoint.cpp once.cpp params.cpp camera.cpp stats.cpp filter.cpp sample_pattern.cpp hider.cpp raster_still.cpp raster_motion.cpp sample_store.cpp
  hider_resolve.cpp)
target_link_libraries(spangle_core PUBLIC spangle_options Imath::Imath)
