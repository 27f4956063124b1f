# The scene suite (spangle bench, benchmarks/suite.cpp) is compiled into the
# spangle binary; these are the micro-benchmarks.
find_package(benchmark CONFIG REQUIRED)
add_executable(spangle_microbench micro.cpp)
target_link_libraries(spangle_microbench PRIVATE spangle_core benchmark::benchmark)
