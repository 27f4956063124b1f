# The folders of spangle and what each may #include: every edge points down.
#   core, plugins        the vocabulary and the hider; the plugin SDK and the
#                        standard library written against it
#   dicing, shading      surfaces, split and dice; shaders, textures, colour
#   rsl                  the RenderMan Shading Language compiler and its grid
#                        machine (emits what shading's plugin layer runs)
#   io                   RIB reader, RI builder, scene, output
#   render               frame driver, CLI
#   benchmarks, tests    on top
set(SPANGLE_LAYER_core core)
set(SPANGLE_LAYER_plugins plugins)
set(SPANGLE_LAYER_dicing core dicing)
set(SPANGLE_LAYER_shading core plugins shading)
set(SPANGLE_LAYER_rsl core plugins shading rsl)
set(SPANGLE_LAYER_io core plugins dicing shading rsl io)
set(SPANGLE_LAYER_render core plugins dicing shading rsl io render)
set(SPANGLE_LAYER_benchmarks core plugins dicing shading rsl io render benchmarks)
set(SPANGLE_LAYER_tests core plugins dicing shading rsl io render benchmarks tests)
set(SPANGLE_LAYERS core plugins dicing shading rsl io render benchmarks tests)

# Fails (FATAL_ERROR at configure time, or a non-zero exit in script mode)
# if a source file includes a folder its own folder may not depend on.
# `#include <spangle/...>` is the plugin SDK (plugins/include).
function(spangle_check_layering root)
  set(bad "")
  foreach(folder ${SPANGLE_LAYERS})
    file(GLOB_RECURSE srcs "${root}/${folder}/*.h" "${root}/${folder}/*.hpp" "${root}/${folder}/*.cpp")
    foreach(src ${srcs})
      file(STRINGS "${src}" lines REGEX "^[ \t]*#[ \t]*include[ \t]*[\"<]")
      foreach(line ${lines})
        string(REGEX MATCH "#[ \t]*include[ \t]*[\"<]([^\">]+)[\">]" _ "${line}")
        set(inc "${CMAKE_MATCH_1}")
        set(target "")
        if(inc MATCHES "^spangle/")
          set(target plugins)
        elseif(inc MATCHES "^([a-z]+)/")
          list(FIND SPANGLE_LAYERS "${CMAKE_MATCH_1}" known)
          if(known GREATER -1)
            set(target "${CMAKE_MATCH_1}")
          endif()
        elseif(inc MATCHES "^\\.\\./")
          set(target "..")
        endif()
        if(target STREQUAL "..")
          file(RELATIVE_PATH rel "${root}" "${src}")
          list(APPEND bad "${rel}: relative include \"${inc}\" (name the folder instead)")
        elseif(target)
          list(FIND SPANGLE_LAYER_${folder} "${target}" ok)
          if(ok EQUAL -1)
            file(RELATIVE_PATH rel "${root}" "${src}")
            list(APPEND bad "${rel}: ${folder}/ may not include ${target}/ (\"${inc}\")")
          endif()
        endif()
      endforeach()
    endforeach()
  endforeach()
  if(bad)
    list(JOIN bad "\n  " msg)
    message(FATAL_ERROR "include edges against the folder layering (cmake/SpangleLayering.cmake):\n  ${msg}")
  endif()
endfunction()

# Script mode: cmake -DROOT=<source dir> -P cmake/SpangleLayering.cmake
if(CMAKE_SCRIPT_MODE_FILE AND ROOT)
  spangle_check_layering("${ROOT}")
  message(STATUS "layering: every include points down")
endif()
