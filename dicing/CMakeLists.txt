# Surfaces and how they are bound, split and diced into grids.
add_library(spangle_dicing STATIC surface.cpp primvars.cpp quadrics.cpp polygons.cpp blobby.cpp triangulate.cpp patches.cpp patch_mesh.cpp teapot.cpp subdivision.cpp curves.cpp dicer.cpp)
target_link_libraries(spangle_dicing PUBLIC spangle_core PRIVATE OpenSubdiv::osdCPU)
