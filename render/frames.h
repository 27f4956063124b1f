#pragma once
/// \file
/// Frame selections for sequences: "1-240", "1-240x10", "1,5,9", "1-3,7,10-20x5".

#include <string>
#include <vector>

namespace spangle {

/// The frames a selection names, ascending, each once. Throws SceneError
/// (with the offending part) for anything malformed: a bad number, an empty
/// part, a range that runs backwards, a step below 1.
std::vector<int> parseFrameList(const std::string& spec);

/// Frames of `all` that `frames` selects, in `all`'s order; throws
/// SceneError naming those of `frames` that `all` does not have.
std::vector<int> selectFrames(const std::vector<int>& all, const std::vector<int>& frames);

/// The share of array task `task` of `count` (0-based): frames
/// task, task + count, ... of the list (round robin, so every task has
/// frames from the whole range).
std::vector<int> chunkOf(const std::vector<int>& frames, int task, int count);

}  // namespace spangle
