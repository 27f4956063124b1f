#pragma once
/// \file
/// The files a scene asks the frame driver to make between its frames.

namespace spangle {

struct FileRequest;

/// Makes the file `r` asks for: MakeShadow reads a depth image (a "zfile"
/// or "shadow" display of an earlier frame) and writes it as a shadow map,
/// atomically. Throws SceneError at the request's location if the image
/// cannot be read or the map written.
void makeFile(const FileRequest& r);

}  // namespace spangle
