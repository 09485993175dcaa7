// Checkpoints of a progressive bake: after level r is published, its intersection matrix I is
// written (atomically) so a killed bake resumes at level r+1 reusing level r's rays, with the same
// final result as an uninterrupted run. A fingerprint of the scene and the visibility options ties a
// checkpoint to its bake; a checkpoint that does not match (or is corrupt) is ignored, not trusted.
#pragma once
#include <cstdint>
#include <string>

#include "scene/scene.h"
#include "visibility/visibility.h"

namespace pprt {

std::string checkpointPath(const std::string& prefix, int level);
// The back-face rule enters only when it is not the default (I's entries record its answer), so a
// default bake's fingerprint, and the checkpoints it accepts, are unchanged.
uint64_t checkpointFingerprint(const SceneData& scene, bool skipHorizon, BackFaceRule backFaces = BackFaceRule::Shading);
void writeCheckpoint(const std::string& path, const Visibility& vis, uint64_t fingerprint);
// True and fills vis (level, cells, rowStart, entries) when the file exists, is intact and matches.
bool readCheckpoint(const std::string& path, uint64_t fingerprint, size_t vertexCount, Visibility* vis);

} // namespace pprt
