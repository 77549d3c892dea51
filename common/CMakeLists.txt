# common/: small utilities shared by the tools of every module (no LibTorch).
add_library(loflat_common command_line.cc file_lock.cc image_files.cc memory_budget.cc patch_ncc.cc
            progress.cc statistics.cc subprocess.cc)
target_include_directories(loflat_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(loflat_common PUBLIC opencv_core Eigen3::Eigen)

if(LOFLAT_BUILD_TESTS)
  add_executable(loflat_common_tests command_line_test.cc file_lock_test.cc image_files_test.cc
                 memory_budget_test.cc patch_ncc_test.cc progress_test.cc statistics_test.cc
                 subprocess_test.cc)
  target_link_libraries(loflat_common_tests PRIVATE loflat_common opencv_imgproc opencv_imgcodecs
                        GTest::gtest GTest::gtest_main)
  gtest_discover_tests(loflat_common_tests)
endif()
