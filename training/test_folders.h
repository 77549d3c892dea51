// Temporary folders for the training tests: one per test, since CTest runs the tests of a file in
// parallel processes, and folders of procedural photographs to train on.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "synthetic/procedural_texture.h"
#include "training/photo_split.h"

namespace loflat {

inline std::filesystem::path TestDir(const std::string& what) {
  const auto* info = testing::UnitTest::GetInstance()->current_test_info();
  return std::filesystem::temp_directory_path() /
         ("loflat_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" + what);
}

// TestDir("data") holding at least `count` procedural textures of `size`, named by `name_of(i)`
// (relative paths), and at least one in the validation split.
inline std::filesystem::path MakeTextureFolder(int count, cv::Size size,
                                               const std::function<std::string(int)>& name_of) {
  const std::filesystem::path dir = TestDir("data");
  std::filesystem::remove_all(dir);
  int validation = 0;
  for (int i = 0; i < count || validation == 0; ++i) {
    const std::string name = name_of(i);
    validation += IsValidationFile(name);
    const std::filesystem::path path = dir / name;
    std::filesystem::create_directories(path.parent_path());
    cv::imwrite(path.string(), ProceduralTexture(size, static_cast<uint32_t>(i)));
  }
  return dir;
}

}  // namespace loflat
