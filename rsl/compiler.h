#pragma once
/// \file
/// The RSL compiler: preprocesses and parses a .sl file, checks it (types,
/// uniform and varying, every name and call), and lowers each shader in it
/// to a Program for the grid machine. Errors throw SceneError with
/// file.sl:line:column, the line and a caret.

#include "rsl/program.h"
#include "rsl/source.h"

#include <string>
#include <vector>

namespace spangle::rsl {

struct CompileResult {
  std::vector<Program> shaders;     ///< every shader the file defines
  std::vector<std::string> files;   ///< the source and everything it included
};

CompileResult compileFile(const std::string& path, const PreprocessOptions& opts = {});
CompileResult compileText(const std::string& text, const std::string& name, const PreprocessOptions& opts = {});

}  // namespace spangle::rsl
