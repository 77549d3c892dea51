cmake_minimum_required(VERSION 3.18)
project(loflat_colmap VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(LOFLAT_BUILD_TESTS "Build the GoogleTest suite" ON)

find_package(Torch REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d)
find_package(Eigen3 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)
# ATen's at::parallel_for is inline OpenMP code: without -fopenmp it compiles to a serial loop.
find_package(OpenMP REQUIRED COMPONENTS CXX)

# OpenBLAS, linked first by every binary that runs LibTorch (cmake/loflat_targets.cmake).
find_library(LOFLAT_OPENBLAS NAMES libopenblas.so.0 openblas
             PATHS /usr/lib/x86_64-linux-gnu/openblas-pthread /usr/lib/x86_64-linux-gnu)
if(NOT LOFLAT_OPENBLAS)
  message(FATAL_ERROR "OpenBLAS not found: run scripts/install_deps.sh")
endif()

# oneDNN, which LibTorch links itself: its bf16 x bf16 -> float32 GEMM for the coarse similarity
# (kernels/matrix_product.h). Exported by libdnnl2 (a dependency of libtorch1.13), so the -dev
# package is not needed.
find_library(LOFLAT_DNNL NAMES libdnnl.so.2 dnnl)
if(NOT LOFLAT_DNNL)
  message(FATAL_ERROR "oneDNN (libdnnl.so.2, LibTorch's dependency) not found: run scripts/install_deps.sh")
endif()

# The python interpreter that has Debian's python3-torch (the checkpoint converter needs it).
find_program(LOFLAT_TORCH_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# Data shared beside the checkout (../shared); tests skip what needs it when it is absent.
set(LOFLAT_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH "Shared docs and data")

if(LOFLAT_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

# Every executable lands in build/bin, where the tools find each other.
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
include(cmake/loflat_targets.cmake)

# Layers, each depending only on those above it.
add_subdirectory(common)
add_subdirectory(kernels)
add_subdirectory(model)
add_subdirectory(inference)
add_subdirectory(synthetic)
add_subdirectory(training)
add_subdirectory(colmap)
add_subdirectory(evaluation)
add_subdirectory(sfm)
if(LOFLAT_BUILD_TESTS)
  add_subdirectory(tests)
endif()
