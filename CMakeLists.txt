# SPDX-License-Identifier: Apache-2.0
cmake_minimum_required(VERSION 3.21)
project(gvla VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Header-only C++20 library for hierarchical vision-language-action robot pipelines")

# ---------------------------------------------------------------------------
# Options. Tests, examples and benchmarks are built only when gvla is the top-level
# project, so add_subdirectory(gvla) in a consumer builds nothing but targets.
# ---------------------------------------------------------------------------
option(GVLA_BUILD_TESTS "Build the doctest suite" ${PROJECT_IS_TOP_LEVEL})
option(GVLA_BUILD_EXAMPLES "Build the gvla CLI and the examples" ${PROJECT_IS_TOP_LEVEL})
option(GVLA_BUILD_BENCHMARKS "Build the Google Benchmark programs" ${PROJECT_IS_TOP_LEVEL})
option(GVLA_BUILD_FUZZERS "Build the libFuzzer targets (clang only)" OFF)
option(GVLA_WITH_FCL "Provide gvla::collision (links FCL + libccd)" ON)
option(GVLA_WITH_IO "Provide gvla::io (PNG via Debian's compiled stb)" ON)
option(GVLA_WITH_HTTP "Provide gvla::http (OpenAI-compatible clients; needs OpenSSL)" ON)
option(GVLA_WERROR "Treat warnings as errors in gvla's own tests and examples" OFF)
option(GVLA_SANITIZE "Build gvla's tests, CLI and examples with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(GVLA_UNITY_BUILD "Compile each test area, and the CLI, as one translation unit (about 2x faster to build)" ON)
option(GVLA_BUILD_COMPILED "Build gvla::compiled, gvla's non-template code as a static library for fast host builds" ON)
option(GVLA_INSTALL "Generate the install target" ${PROJECT_IS_TOP_LEVEL})
# AUTO: build the Python module when gvla is the top-level project and Python 3 (with its
# development files and NumPy) and pybind11 are found; ON: require them; OFF: never.
set(GVLA_BUILD_PYTHON AUTO CACHE STRING "Build the gvla Python module (AUTO, ON or OFF)")
set_property(CACHE GVLA_BUILD_PYTHON PROPERTY STRINGS AUTO ON OFF)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# ---------------------------------------------------------------------------
# Dependencies: Debian packages only; nothing is downloaded.
# ---------------------------------------------------------------------------
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nanoflann 1.4 REQUIRED)  # Debian's nanoflann is the 1.4 API (reports 1.4.2)
find_package(tl-expected REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Threads REQUIRED)

# gvla::core — every header except collision/, io/ and backends/http*.
add_library(gvla_core INTERFACE)
add_library(gvla::core ALIAS gvla_core)
set_target_properties(gvla_core PROPERTIES EXPORT_NAME core)
target_compile_features(gvla_core INTERFACE cxx_std_20)
target_include_directories(gvla_core INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(gvla_core INTERFACE
  Eigen3::Eigen nanoflann::nanoflann tl::expected nlohmann_json::nlohmann_json Threads::Threads)
set(GVLA_EXPORTED_TARGETS gvla_core)

# gvla::collision — the FCL-backed obstacle and swept-path checks. FCL is a compiled
# library; a user who only wants geometry never needs it.
if(GVLA_WITH_FCL)
  find_package(fcl 0.7 REQUIRED)  # Debian's FCL target is a bare `fcl` (brings ccd, octomap)
  add_library(gvla_collision INTERFACE)
  add_library(gvla::collision ALIAS gvla_collision)
  set_target_properties(gvla_collision PROPERTIES EXPORT_NAME collision)
  target_link_libraries(gvla_collision INTERFACE gvla_core fcl)
  list(APPEND GVLA_EXPORTED_TARGETS gvla_collision)
endif()

find_package(PkgConfig)
# gvla::io — PNG / PLY / JSON readers and writers. PNG decoding uses Debian's compiled
# libstb (so gvla never defines STB_*_IMPLEMENTATION in a consumer's build).
if(GVLA_WITH_IO)
  if(NOT PKG_CONFIG_FOUND)
    message(FATAL_ERROR "gvla::io needs pkg-config to find stb (apt-get install pkg-config libstb-dev)")
  endif()
  pkg_check_modules(gvla_stb REQUIRED IMPORTED_TARGET GLOBAL stb)
  add_library(gvla_io INTERFACE)
  add_library(gvla::io ALIAS gvla_io)
  set_target_properties(gvla_io PROPERTIES EXPORT_NAME io)
  target_link_libraries(gvla_io INTERFACE gvla_core PkgConfig::gvla_stb)
  list(APPEND GVLA_EXPORTED_TARGETS gvla_io)
endif()

# gvla::http — the OpenAI-compatible chat/embeddings/vision clients (their own bounded
# HTTP/1.1 transport; OpenSSL for https://).
if(GVLA_WITH_HTTP)
  find_package(OpenSSL 1.1.1 REQUIRED)
  add_library(gvla_http INTERFACE)
  add_library(gvla::http ALIAS gvla_http)
  set_target_properties(gvla_http PROPERTIES EXPORT_NAME http)
  target_link_libraries(gvla_http INTERFACE gvla_core OpenSSL::SSL OpenSSL::Crypto)
  # backends/http_vision.hpp sends the frame as a PNG (gvla::io's encoder).
  if(TARGET gvla_io)
    target_link_libraries(gvla_http INTERFACE gvla_io)
  endif()
  list(APPEND GVLA_EXPORTED_TARGETS gvla_http)
endif()

# gvla::gvla — everything this build provides (header-only; gvla::compiled below is separate).
add_library(gvla_all INTERFACE)
add_library(gvla::gvla ALIAS gvla_all)
set_target_properties(gvla_all PROPERTIES EXPORT_NAME gvla)
target_link_libraries(gvla_all INTERFACE ${GVLA_EXPORTED_TARGETS})
list(APPEND GVLA_EXPORTED_TARGETS gvla_all)

# gvla::compiled — the same headers with gvla's non-template functions, and the stage
# templates for the default backends and both depth types, compiled once into a static
# library (src/gvla_compiled.cpp; see gvla/core/config.hpp). A host that links it instead
# of gvla::core compiles only its own code: ~3x less CPU and memory per translation unit
# (README, "Compile time"). Same results as header-only.
if(GVLA_BUILD_COMPILED)
  # In a consumer's add_subdirectory(gvla) it is built only when something links it.
  if(PROJECT_IS_TOP_LEVEL)
    add_library(gvla_compiled STATIC src/gvla_compiled.cpp)
  else()
    add_library(gvla_compiled STATIC EXCLUDE_FROM_ALL src/gvla_compiled.cpp)
  endif()
  add_library(gvla::compiled ALIAS gvla_compiled)
  set_target_properties(gvla_compiled PROPERTIES EXPORT_NAME compiled POSITION_INDEPENDENT_CODE ON)
  target_compile_definitions(gvla_compiled PUBLIC GVLA_SEPARATE_COMPILATION)
  target_link_libraries(gvla_compiled PUBLIC gvla_core)
  list(APPEND GVLA_EXPORTED_TARGETS gvla_compiled)
endif()

# Warnings for gvla's own programs (never propagated to consumers).
add_library(gvla_warnings INTERFACE)
target_compile_options(gvla_warnings INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>
  # Eigen 3.4 under GCC 12 raises false -Warray-bounds / -Wmaybe-uninitialized /
  # -Wstringop-overflow in its fixed-size kernels (Eigen issue #2506 and friends);
  # they are silenced for GCC only.
  $<$<CXX_COMPILER_ID:GNU>:-Wno-array-bounds -Wno-maybe-uninitialized -Wno-stringop-overflow>
  # GCC 12 at -O3 also raises a false -Wrestrict inside libstdc++'s std::string
  # (char_traits::copy; GCC bug 105329), seen in the Release build of the CLI.
  $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict>
  $<$<BOOL:${GVLA_WERROR}>:-Werror>)

# Sanitizers for gvla's own tests, CLI and examples (never for consumers, never for benchmarks):
# any report aborts the test that triggered it.
# The sanitized programs are compiled at GVLA_SANITIZE_OPT (appended after the build
# type's flags, so it wins): -Og -g1 builds ~3x faster than -O2 -g under ASan, keeps the
# line tables that reports need, and still optimises enough for the tests to run quickly.
# UBSan's `alignment` and `null` checks are left out: they instrument every pointer and
# reference access (nearly all of Eigen's), which doubled the build (126 s -> 70 s of CPU
# for examples/custom_backend under g++ 12), while a null dereference still faults under
# ASan and x86 tolerates the misalignment they report. Every other UBSan check stays on;
# the fuzzers (tests/fuzz) add float-cast-overflow.
set(GVLA_SANITIZE_OPT "-Og;-g1" CACHE STRING "Optimisation and debug flags of the sanitized tests, CLI and examples")
add_library(gvla_sanitize INTERFACE)
if(GVLA_SANITIZE)
  target_compile_options(gvla_sanitize INTERFACE -fsanitize=address,undefined -fno-sanitize=alignment,null
                                                 -fno-sanitize-recover=all -fno-omit-frame-pointer ${GVLA_SANITIZE_OPT})
  target_link_options(gvla_sanitize INTERFACE -fsanitize=address,undefined)
endif()
if(TARGET gvla_compiled)
  target_link_libraries(gvla_compiled PRIVATE $<BUILD_INTERFACE:gvla_warnings> $<BUILD_INTERFACE:gvla_sanitize>)
endif()

# ---------------------------------------------------------------------------
# Install: headers, exported targets, config + version file, pkg-config file.
# ---------------------------------------------------------------------------
if(GVLA_INSTALL)
  install(DIRECTORY include/gvla DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(TARGETS ${GVLA_EXPORTED_TARGETS} EXPORT gvlaTargets)
  set(GVLA_CMAKE_DIR ${CMAKE_INSTALL_DATADIR}/cmake/gvla)
  install(EXPORT gvlaTargets NAMESPACE gvla:: DESTINATION ${GVLA_CMAKE_DIR})
  configure_package_config_file(cmake/gvlaConfig.cmake.in ${PROJECT_BINARY_DIR}/gvlaConfig.cmake
                                INSTALL_DESTINATION ${GVLA_CMAKE_DIR})
  write_basic_package_version_file(${PROJECT_BINARY_DIR}/gvlaConfigVersion.cmake
                                   COMPATIBILITY SameMajorVersion ARCH_INDEPENDENT)
  install(FILES ${PROJECT_BINARY_DIR}/gvlaConfig.cmake ${PROJECT_BINARY_DIR}/gvlaConfigVersion.cmake
          DESTINATION ${GVLA_CMAKE_DIR})
  configure_file(cmake/gvla.pc.in ${PROJECT_BINARY_DIR}/gvla.pc @ONLY)
  install(FILES ${PROJECT_BINARY_DIR}/gvla.pc DESTINATION ${CMAKE_INSTALL_DATADIR}/pkgconfig)
endif()

if(GVLA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GVLA_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(GVLA_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
if(GVLA_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()
if(GVLA_BUILD_PYTHON STREQUAL "ON" OR (GVLA_BUILD_PYTHON STREQUAL "AUTO" AND PROJECT_IS_TOP_LEVEL))
  add_subdirectory(python)
endif()
