#pragma once
/// \file
/// Colour management through OpenColorIO: every colour conversion goes
/// through here. The working space is the config's scene_linear role
/// (linear Rec.709 in the shipped config); $OCIO overrides the config.

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace spangle {

class ColorManager {
 public:
  /// The config named by $OCIO if set, else spangle's built-in config.
  /// Throws RenderError if the config cannot be loaded.
  static std::shared_ptr<const ColorManager> fromEnvironment();
  /// A config from a file (tests), or the built-in one if `path` is empty.
  static std::shared_ptr<const ColorManager> fromFile(const std::string& path);
  ~ColorManager();

  /// "built-in" or the file's path.
  const std::string& source() const { return source_; }
  /// Name of the working (scene_linear) colour space.
  const std::string& workingSpace() const { return working_; }

  /// The working space's primaries and white point as CIE xy (red, green,
  /// blue, white), for EXR chromaticities. Known spaces by name or alias
  /// (linear Rec.709/sRGB, ACEScg/AP1, ACES2065-1/AP0, Rec.2020, P3-D65)
  /// give their published values; another space is measured through a
  /// linear Rec.709 space of the config (so its white comes out as the
  /// config's adapted D65). `how` says which; false if neither works.
  bool chromaticities(float xy[8], std::string* how = nullptr) const;

  /// Converts RGB triples of `rgba` (stride 4 floats) in place, between two
  /// colour spaces of the config. Throws RenderError on unknown spaces.
  void convert(float* rgba, size_t pixels, const std::string& from, const std::string& to) const;
  /// Converts packed pixels of `nch` channels (the first three are RGB).
  void convertPacked(float* px, size_t pixels, int nch, const std::string& from, const std::string& to) const;
  /// Premultiplied scene-linear RGBA -> unpremultiplied display-referred
  /// RGBA floats through the default display and view.
  void toDisplayFloat(const float* rgba, size_t pixels, float* out, const std::string& display = "",
                      const std::string& view = "") const;
  /// Premultiplied scene-linear RGBA -> 8-bit display-referred RGBA through
  /// a display and view, the config's defaults when empty (alpha
  /// unpremultiplied, not colour managed).
  void toDisplay(const float* rgba, size_t pixels, std::vector<uint8_t>& out, const std::string& display = "",
                 const std::string& view = "") const;

 private:
  ColorManager() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string source_, working_;
};

}  // namespace spangle
