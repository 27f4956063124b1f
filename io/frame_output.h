#pragma once
/// \file
/// A rendered frame to files: every Display of the scene through its display
/// driver plugin (openexr, png, ...), an optional preview, and the frame's
/// stats as JSON.

#include "core/framebuffer.h"
#include "io/scene.h"

#include <nlohmann/json_fwd.hpp>

#include <memory>
#include <mutex>
#include <string>
#include <map>
#include <vector>

namespace spangle {

class PluginRegistry;
class ShadingHost;

struct OutputSettings {
  std::string outputOverride;  ///< -o: replaces the first display's file name
  std::string preview;         ///< --preview: a PNG through the default view
  std::string sceneFile;       ///< for metadata and default names
  int frameCount = 1;          ///< frames in the scene file (for naming)
  /// How many frames of the file display to each name of their own: a name
  /// only one frame writes (a shadow pass's depth map, which a later frame
  /// reads by that name) is not numbered. Names not listed (-o, --preview,
  /// or all when empty) count as shared by every frame.
  std::map<std::string, int> nameFrames;
  /// --overwrite-any: displays may replace files that are not images.
  bool overwriteAny = false;
  /// --tiff-view: TIFF displays write the display view (as the PNG
  /// preview) instead of the quantized values, unless the display says.
  bool tiffDisplayView = false;
  /// Where and when in OpenEXR headers: Full writes capDate and utcOffset
  /// (the frame's start, local time: OIIO's DateTime), HostComputer and,
  /// when the image is done, spangle:renderSeconds; Date writes only the
  /// date of `dateEpoch` (SOURCE_DATE_EPOCH), in UTC; None (--reproducible)
  /// none of them, so the same scene gives the same bytes anywhere.
  enum class Provenance { Full, Date, None } provenance = Provenance::Full;
  long long dateEpoch = 0;
  int framesWriting(const std::string& name) const {
    auto it = nameFrames.find(name);
    return it == nameFrames.end() ? frameCount : it->second;
  }
};

/// The file name for `pattern` at `frame`: a printf "%d" / "%04d", else runs
/// of '#', become the (zero-padded) frame number; with several frames and
/// neither, ".NNNN" goes before the extension.
std::string frameFileName(const std::string& pattern, int frame, int frameCount);

/// The files a frame's displays will write (after -o, frame numbers and
/// driver extensions), without opening anything: for --skip-existing.
std::vector<std::string> plannedImageFiles(const Scene& scene, const OutputSettings& s, const PluginRegistry& drivers);

/// A complete, readable image (imageFileWhole in io/image_output.h).
bool imageFileComplete(const std::string& path);

/// A frame's images, written as its buckets finish: every display is opened
/// (to a temporary beside its file) at construction, receives each tile as
/// it comes (thread-safe), and is renamed onto its file at finish(). If it
/// is destroyed unfinished (an error), the temporaries go and no file is
/// touched. Throws RenderError.
class FrameWriter {
 public:
  FrameWriter(const Scene& scene, const OutputSettings& s, const PluginRegistry& drivers, const ShadingHost& host,
              Diagnostics& diag);
  ~FrameWriter();
  FrameWriter(const FrameWriter&) = delete;
  /// Pixels of the frame (any rectangle of it, each pixel once).
  void write(const FrameBuffer& tile);
  /// Closes and renames; returns the paths written. `renderSeconds` (the
  /// frame's time) goes into OpenEXR headers under Provenance::Full.
  std::vector<std::string> finish(double renderSeconds = -1);

 private:
  struct Out;
  struct Metadata;
  /// Opens display d's driver on its temporary file, with the frame's
  /// metadata (as every driver gets it).
  std::unique_ptr<Out> open(const Display& d, const Scene& scene, const OutputSettings& s,
                            const PluginRegistry& drivers, const ShadingHost& host, const Metadata& meta);
  /// Display d's channel names for its driver (and out's kind: deep, an
  /// output variable, colour channels, extra variables).
  std::vector<std::string> channels(const Display& d, const std::string& driverName, Out& out) const;
  void abandon();
  OutputSettings::Provenance provenance_ = OutputSettings::Provenance::Full;
  void writeDeep(Out& out, const FrameBuffer& fb, int x0, int y0, int x1, int y1);
  const Options& opts_;
  Camera cam_;
  Diagnostics& diag_;
  std::vector<std::unique_ptr<Out>> outs_;
  std::vector<float> px_;
  std::vector<int> deepCounts_;
  bool exposureWarned_ = false;
  std::string idNames_;  // the object ids' names, for the metadata
  std::mutex mu_;
};

/// Writes a whole rendered frame's images; returns the paths written.
std::vector<std::string> writeFrameImages(const Scene& scene, const FrameResult& r, const OutputSettings& s,
                                          const PluginRegistry& drivers, const ShadingHost& host,
                                          Diagnostics& diag);

/// The frame's counters, times and memory as JSON.
nlohmann::json frameStatsJson(const Scene& scene, const FrameResult& r);

}  // namespace spangle
