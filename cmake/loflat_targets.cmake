# Helpers that every folder's CMakeLists uses to declare its tools and test binaries.

# LibTorch's fp32 GEMM is ~5x slower on ATLAS than on OpenBLAS, and ATLAS libraries pulled in by
# other dependencies (Ceres) shadow OpenBLAS symbols, so every binary that runs LibTorch links
# OpenBLAS first.
function(loflat_link_openblas_first target)
  target_link_libraries(${target} PRIVATE "-Wl,--no-as-needed" ${LOFLAT_OPENBLAS} "-Wl,--as-needed")
endfunction()

# loflat_tool(NAME [TORCH] LIBS lib...): the executable tools/NAME.cc of the calling folder,
# installed to bin/. TORCH: it runs LibTorch (OpenBLAS first, the shared precompiled header).
function(loflat_tool name)
  cmake_parse_arguments(ARG "TORCH" "" "LIBS" ${ARGN})
  add_executable(${name} tools/${name}.cc)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} loflat_common)
  if(ARG_TORCH)
    loflat_link_openblas_first(${name})
    target_precompile_headers(${name} REUSE_FROM loflat_kernels)
  endif()
  install(TARGETS ${name} RUNTIME DESTINATION bin)
endfunction()

# loflat_add_test(NAME [TORCH] SOURCES file... LIBS lib... [DISCOVERY_TIMEOUT s]
#                 [ENVIRONMENT VAR=value...]): a GoogleTest binary whose tests CTest discovers.
# Every test binary knows where ../shared is (LOFLAT_SHARED_DIR_DEFAULT) and skips what needs it
# when it is absent.
function(loflat_add_test name)
  if(NOT LOFLAT_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "TORCH" "DISCOVERY_TIMEOUT" "SOURCES;LIBS;ENVIRONMENT" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE LOFLAT_SHARED_DIR_DEFAULT="${LOFLAT_SHARED_DIR}")
  if(ARG_TORCH)
    loflat_link_openblas_first(${name})
    get_property(pch_owner GLOBAL PROPERTY LOFLAT_TORCH_TEST_PCH)
    if(pch_owner)
      target_precompile_headers(${name} REUSE_FROM ${pch_owner})
    else()
      # The first LibTorch test binary compiles the header every other one reuses.
      target_precompile_headers(${name} PRIVATE <torch/torch.h> <gtest/gtest.h>)
      set_property(GLOBAL PROPERTY LOFLAT_TORCH_TEST_PCH ${name})
    endif()
  endif()
  if(NOT ARG_DISCOVERY_TIMEOUT)
    set(ARG_DISCOVERY_TIMEOUT 60)
  endif()
  if(ARG_ENVIRONMENT)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT ${ARG_DISCOVERY_TIMEOUT}
                         PROPERTIES ENVIRONMENT "${ARG_ENVIRONMENT}")
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT ${ARG_DISCOVERY_TIMEOUT})
  endif()
endfunction()

# loflat_cli_test(NAME CODE REGEX command...): the command exits with CODE and prints REGEX.
function(loflat_cli_test name code regex)
  add_test(NAME cli.${name}
           COMMAND bash ${PROJECT_SOURCE_DIR}/tests/expect_exit.sh ${code} ${regex} ${ARGN})
endfunction()
