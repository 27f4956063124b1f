# The frame driver (buckets on a oneTBB pool) and the command line (with
# --view, whose server is plugins/view's module, loaded only then).
add_library(spangle_render STATIC frame.cpp node_tree.cpp grid_builder.cpp tile_sink.cpp bucket_renderer.cpp make_files.cpp frames.cpp cli.cpp cli_render.cpp cli_inspect.cpp view_server.cpp)
target_link_libraries(spangle_render PUBLIC spangle_io TBB::tbb Threads::Threads
  PRIVATE CLI11::CLI11 fmt::fmt nlohmann_json::nlohmann_json spangle_view_loader spangle_oiio_loader)
add_dependencies(spangle_render spangle_view)  # --view loads it at run time
