#pragma once
/// \file
/// A rendered frame to files: every Display of the scene through its display
/// driver plugin (openexr, png, ...), an optional preview, and the frame's
/// stats as JSON.

#include "core/framebuffer.h"
#include "io/scene.h"

#include <nlohmann/json_fwd.hpp>

#include <string>
#include <vector>

namespace spangle {

class PluginRegistry;
class ShadingHost;

struct OutputSettings {
  std::string outputOverride;  ///< -o: replaces the first display's file name
  std::string preview;         ///< --preview: a PNG through the default view
  std::string sceneFile;       ///< for metadata and default names
  int frameCount = 1;          ///< frames in the scene file (for naming)
};

/// The file name for `pattern` at `frame`: runs of '#' become the zero-padded
/// frame number; with several frames and no '#', ".NNNN" goes before the
/// extension.
std::string frameFileName(const std::string& pattern, int frame, int frameCount);

/// Writes the frame's images; returns the paths written. Throws RenderError.
std::vector<std::string> writeFrameImages(const Scene& scene, const FrameResult& r, const OutputSettings& s,
                                          const PluginRegistry& drivers, const ShadingHost& host,
                                          Diagnostics& diag);

/// The frame's counters, times and memory as JSON.
nlohmann::json frameStatsJson(const Scene& scene, const FrameResult& r);

}  // namespace spangle
