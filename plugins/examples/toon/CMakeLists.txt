# An out-of-tree spangle plugin: a toon surface and a head light, built
# against the installed SDK:
#   cmake -S . -B build -Dspangle_DIR=<prefix>/lib/cmake/spangle && cmake --build build
#   spangle render toon.rib --plugin-path build
cmake_minimum_required(VERSION 3.16)
project(toon_plugin LANGUAGES CXX)
find_package(spangle CONFIG REQUIRED)
spangle_add_plugin(toon toon.cpp)
