// Files a scene asks to be made (MakeShadow): checked here, made by the
// frame driver (render/make_files.cpp) through the builder's file callback.
#include "io/image_output.h"
#include "io/ri.h"

namespace spangle {

void RiBuilder::MakeShadow(const std::string& picture, const std::string& texture, const ParamList& params) {
  for (const Param& p : params.items())
    diag_.warn("MakeShadow " + p.name, p.loc, "MakeShadow has no parameter \"" + p.name + "\"; ignored");
  checkReplaceable(texture, policy_.overwriteAny, loc_, "MakeShadow");
  if (procDepth_ > 0)
    diag_.warn("MakeShadow in an archive", loc_,
               "MakeShadow in a delayed archive is not carried out (archives are read while the frame renders); "
               "put it between frames");
  if (!onFile_ || procDepth_ > 0) {
    ++filesNotMade_;
    return;
  }
  onFile_(FileRequest{"MakeShadow", picture, texture, loc_});
}

}  // namespace spangle
