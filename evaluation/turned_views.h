// Views turned by quarter turns, with their ground-truth cameras turned alike: test scenes for
// the turn search and for reconstructions of photo collections that mix landscape, portrait and
// upside-down images.
#pragma once

#include <string>
#include <vector>

#include "evaluation/scene_cameras.h"

namespace loflat {

// The camera of an image of width x height turned clockwise by quarter_turns x 90 degrees: the
// turned image shows each world point at the turned position of its pixel in the original
// (pixel centres at integers: one clockwise turn sends (u, v) to (height - 1 - v, u)). Sets the
// turned width and height.
SceneCamera TurnCamera(const SceneCamera& camera, int quarter_turns, int width, int height);

// Writes a Middlebury parameter file (ReadMiddleburyCameras' format) of the cameras' names, K,
// R and t. Throws std::runtime_error naming the file if it cannot be written.
void WriteMiddleburyCameras(const std::string& par_file, const std::vector<SceneCamera>& cameras);

}  // namespace loflat
