find_package(benchmark CONFIG REQUIRED)
add_executable(spangle_microbench micro.cpp)
target_link_libraries(spangle_microbench PRIVATE spangle_core benchmark::benchmark)
