#include "shading/exr_check.h"

#include <OpenEXR/ImfDeepScanLineInputFile.h>
#include <OpenEXR/ImfDeepScanLineInputPart.h>
#include <OpenEXR/ImfDeepScanLineOutputFile.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStandardAttributes.h>
#include <OpenEXR/ImfTiledInputFile.h>
#include <OpenEXR/ImfTiledOutputFile.h>
#include <OpenEXR/ImfDeepTiledInputPart.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputPart.h>
#include <OpenEXR/ImfMultiPartInputFile.h>
#include <OpenEXR/ImfPartType.h>
#include <OpenEXR/ImfTiledInputPart.h>

#include <filesystem>
#include <vector>

namespace spangle {

namespace {

/// Scanlines a chunk of each compression holds (OpenEXR's file layout).
int linesPerChunk(Imf::Compression c) {
  switch (c) {
    case Imf::ZIP_COMPRESSION:
    case Imf::PXR24_COMPRESSION: return 16;
    case Imf::PIZ_COMPRESSION:
    case Imf::B44_COMPRESSION:
    case Imf::B44A_COMPRESSION:
    case Imf::DWAA_COMPRESSION: return 32;
    case Imf::DWAB_COMPRESSION: return 256;
    default: return 1;
  }
}

/// A deep chunk's bytes, refusing a size larger than the file.
void readDeepChunk(uint64_t size, uint64_t fileSize, std::vector<char>& buf) {
  if (size > fileSize) throw std::runtime_error("a chunk is larger than the file");
  buf.resize(size);
}

template <class Part>
void readEveryTile(Part& part, uint64_t fileSize) {
  for (int ly = 0; ly < part.numYLevels(); ++ly)
    for (int lx = 0; lx < part.numXLevels(); ++lx) {
      if (!part.isValidLevel(lx, ly)) continue;
      for (int ty = 0; ty < part.numYTiles(ly); ++ty)
        for (int tx = 0; tx < part.numXTiles(lx); ++tx) {
          int dx = tx, dy = ty, x = lx, y = ly;
          if constexpr (std::is_same_v<Part, Imf::DeepTiledInputPart>) {
            uint64_t size = 0;
            part.rawTileData(dx, dy, x, y, nullptr, size);
            std::vector<char> buf;
            readDeepChunk(size, fileSize, buf);
            part.rawTileData(dx, dy, x, y, buf.data(), size);
          } else {
            const char* data = nullptr;
            int size = 0;
            part.rawTileData(dx, dy, x, y, data, size);
          }
        }
    }
}

}  // namespace

bool exrFileWhole(const std::string& path, std::string* why) {
  try {
    const uint64_t fileSize = std::filesystem::file_size(path);
    std::vector<char> buf;
    Imf::MultiPartInputFile file(path.c_str());
    for (int p = 0; p < file.parts(); ++p) {
      const Imf::Header& h = file.header(p);
      const std::string type = h.hasType() ? h.type() : (h.hasTileDescription() ? Imf::TILEDIMAGE : Imf::SCANLINEIMAGE);
      const int y0 = h.dataWindow().min.y, y1 = h.dataWindow().max.y;
      const int step = linesPerChunk(h.compression());
      if (type == Imf::SCANLINEIMAGE) {
        Imf::InputPart part(file, p);
        for (int y = y0; y <= y1; y += step) {
          const char* data = nullptr;
          int size = 0;
          part.rawPixelData(y, data, size);
        }
      } else if (type == Imf::TILEDIMAGE) {
        Imf::TiledInputPart part(file, p);
        readEveryTile(part, fileSize);
      } else if (type == Imf::DEEPSCANLINE) {
        Imf::DeepScanLineInputPart part(file, p);
        for (int y = y0; y <= y1; y += step) {
          uint64_t size = 0;
          part.rawPixelData(y, nullptr, size);
          readDeepChunk(size, fileSize, buf);
          part.rawPixelData(y, buf.data(), size);
        }
      } else if (type == Imf::DEEPTILE) {
        Imf::DeepTiledInputPart part(file, p);
        readEveryTile(part, fileSize);
      } else {
        if (why) *why = "part " + std::to_string(p) + " is of an unknown type \"" + type + "\"";
        return false;
      }
    }
    return true;
  } catch (const std::exception& e) {
    if (why) *why = e.what();
    return false;
  }
}

bool copyExrAddingFloats(const std::string& from, const std::string& to,
                         const std::vector<std::pair<std::string, float>>& attributes, std::string* why) {
  try {
    Imf::MultiPartInputFile probe(from.c_str());
    if (probe.parts() != 1) {
      if (why) *why = "a multi-part file";
      return false;
    }
    Imf::Header h = probe.header(0);
    for (const auto& [name, value] : attributes) h.insert(name, Imf::FloatAttribute(value));
    const std::string type = h.hasType() ? h.type() : (h.hasTileDescription() ? Imf::TILEDIMAGE : Imf::SCANLINEIMAGE);
    if (type == Imf::DEEPSCANLINE) {
      Imf::DeepScanLineInputFile in(from.c_str());
      Imf::DeepScanLineOutputFile out(to.c_str(), h);
      out.copyPixels(in);
    } else if (type == Imf::TILEDIMAGE) {
      Imf::TiledInputFile in(from.c_str());
      Imf::TiledOutputFile out(to.c_str(), h);
      out.copyPixels(in);
    } else if (type == Imf::SCANLINEIMAGE) {
      Imf::InputFile in(from.c_str());
      Imf::OutputFile out(to.c_str(), h);
      out.copyPixels(in);
    } else {
      if (why) *why = "a " + type + " part";
      return false;
    }
    return true;
  } catch (const std::exception& e) {
    if (why) *why = e.what();
    return false;
  }
}

}  // namespace spangle
