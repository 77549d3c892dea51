// The training loop: supervision from known geometry, LoFTR's losses, AdamW with warm-up and
// cosine decay, gradient clipping, validation, a CSV log, and checkpoints that resume exactly
// (model, optimizer, step; the data are a pure function of the step).
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "training/scene_dataset.h"

namespace loflat {

struct TrainerOptions {
  std::string data_dir;  // photographs for homographic pairs
  std::string run_dir;   // checkpoint/, log.csv, best.safetensors, last.safetensors
  std::string config = "loflat-s";
  std::string init_weights;  // optional starting weights (new tensors allowed)
  cv::Size size{320, 240};
  int batch = 4;
  double lr = 4e-4;  // peak rate (LoFTR's 6e-3 per 64 pairs would be 3.75e-4 at batch 4)
  double weight_decay = 0.1;
  double clip_norm = 0.5;
  int warmup_steps = 1000;       // linear from 10% of lr
  int64_t total_steps = 300000;  // cosine decay to 5% of lr at this step
  int64_t max_steps = -1;        // stop at this step (-1: total_steps)
  double max_minutes = -1;       // stop this run after this wall time (-1: no limit)
  double checkpoint_minutes = 5;
  int validate_every = 500;
  int validation_pairs = 48;
  uint64_t seed = 66;
  int log_every = 10;
  bool bf16 = false;  // bf16 autocast for the forward pass
  // Shares of batch elements drawn from synthetic 3D scenes of each kind (scene_dataset.h);
  // the rest are homographic pairs. The source is decided per element from (seed, element
  // index) over the kinds in kSceneKinds order, so {courtyard: F} is the data of earlier
  // versions' scene_fraction F. Each kind is validated into run_dir/<kind>_val.csv
  // (courtyards: scene_val.csv). Empty leaves the data exactly as without scenes.
  std::vector<std::pair<SceneKind, double>> scene_mix;
  // Rotations up to 180 degrees, relighting, exposure and vignetting in every source
  // (HardTrainingDataOptions, HardSceneDataOptions).
  bool hard_cases = false;
  // Validate the loaded weights on every source, print and write nothing, and stop.
  bool validate_only = false;
  // > 0: run this many steps from the loaded state (checkpoint or init), print per-phase times
  // and an operator profile, and write nothing (the run directory may not exist).
  int profile_steps = 0;
  bool profile_shapes = false;  // operators told apart by input shapes too
};

// Runs (or resumes, if run_dir/checkpoint exists) until max_steps, max_minutes or SIGINT/SIGTERM,
// then writes a checkpoint. Throws std::runtime_error on bad data or a foreign checkpoint.
void Train(const TrainerOptions& options);

// Learning rate at `step`: linear warm-up from 0.1 lr, then cosine from lr to 0.05 lr.
double LearningRate(const TrainerOptions& options, int64_t step);

}  // namespace loflat
