#include "core/ri.h"
#include "io/rib_parser.h"
#include "shading/registry.h"

#include <gtest/gtest.h>

using namespace spangle;

TEST(Rib, ParsesSphere) {
  Diagnostics diag;
  int frames = 0;
  RiBuilder ri(diag, ShaderRegistry::standard(), [&](Scene& s) {
    ++frames;
    EXPECT_EQ(s.surfaces.size(), 1u);
  });
  RibParser(ri).parseString("WorldBegin\nSphere 1 -1 1 360\nWorldEnd\n", "t.rib");
  EXPECT_EQ(frames, 1);
}
