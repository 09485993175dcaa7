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
// The resume of both backends (the single-node bake, the cluster master): the newest level r <
// before whose checkpoint under prefix is intact, matches and names only the scene's triangles;
// fills vis and returns r, or -1 when there is none.
int readNewestCheckpoint(const std::string& prefix, int before, uint64_t fingerprint, const SceneData& scene,
                         Visibility* vis);
// A complete bake: its checkpoints of levels 0..before-1 are no longer needed.
void removeCheckpoints(const std::string& prefix, int before);

} // namespace pprt
