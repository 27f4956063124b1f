// Files a scene asks to be made (MakeShadow).
#include "io/ri.h"

#include "io/image_output.h"
#include "rsl/shaders.h"

#include <filesystem>
#include "shading/shadowmap.h"

#include "io/rib_parser.h"

#include "core/filter.h"
#include "dicing/curves.h"
#include "dicing/polygons.h"
#include "dicing/teapot.h"
#include "shading/registry.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <sstream>

#include "io/ri_internal.h"

namespace spangle {

using namespace ri_detail;

void RiBuilder::MakeShadow(const std::string& picture, const std::string& texture, const ParamList& params) {
  for (const Param& p : params.items())
    diag_.warn("MakeShadow " + p.name, p.loc, "MakeShadow has no parameter \"" + p.name + "\"; ignored");
  checkReplaceable(texture, policy_.overwriteAny, loc_, "MakeShadow");
  if (!policy_.makeFiles) {
    ++filesNotMade_;
    return;
  }
  std::string why;
  std::shared_ptr<const DepthMap> in = readDepthMap(picture, &why);
  if (!in)
    throw SceneError(loc_, "MakeShadow: cannot read the depth image \"" + picture + "\" (" + why +
                               "; a \"zfile\" or \"shadow\" display of an earlier frame makes it)");
  DepthMap map = *in;
  map.kind = "shadow";
  try {
    writeAtomically(texture, [&](const std::string& tmp) {
      writeDepthMap(map, tmp);
      if (std::string bad; !imageFileWhole(tmp, &bad)) throw RenderError("the file written is not whole (" + bad + ")");
    });
  } catch (const std::exception& e) {
    throw SceneError(loc_, "MakeShadow: cannot write \"" + texture + "\": " + e.what());
  }
}

}  // namespace spangle
