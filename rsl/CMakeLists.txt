# The RenderMan Shading Language: preprocessor and parser, the compiler
# (checks and lowers to programs), the library of RISpec's functions, the
# grid machine that runs programs, and the loader that makes them plugins.
add_library(spangle_rsl STATIC source.cpp parser.cpp compiler.cpp compile_statements.cpp compile_expressions.cpp program.cpp library.cpp library_host.cpp vm.cpp shaders.cpp)
target_link_libraries(spangle_rsl PUBLIC spangle_shading spangle_core spangle_sdk)
