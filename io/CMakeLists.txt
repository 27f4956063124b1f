# The RIB reader, the RI builder that turns requests into a Scene, and the
# output side (display drivers, atomic writes, stats JSON).
find_package(ZLIB REQUIRED)  # gzip-compressed RIB
add_library(spangle_io STATIC rib_lexer.cpp rib_parser.cpp rib_conditions.cpp rib_requests.cpp ri.cpp ri_options.cpp ri_attributes.cpp ri_geometry.cpp ri_files.cpp
  frame_output.cpp image_output.cpp)
target_link_libraries(spangle_io PUBLIC spangle_dicing spangle_shading spangle_rsl PRIVATE nlohmann_json::nlohmann_json OpenEXR::OpenEXR ZLIB::ZLIB)
