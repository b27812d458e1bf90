# SPDX-License-Identifier: Apache-2.0
# The `gvla` Python module (pybind11 + NumPy, Debian's python3-dev / pybind11-dev /
# python3-numpy). One translation unit, never sanitized (an interpreter cannot load an
# ASan-instrumented extension without LD_PRELOAD), compiled at GVLA_PYTHON_OPT whatever the
# build type. GVLA_BUILD_PYTHON=AUTO skips it, with a note, when something is missing.
if(GVLA_BUILD_PYTHON STREQUAL "ON")
  set(gvla_py_required REQUIRED)
else()
  set(gvla_py_required QUIET)
endif()
# Pass -DPython3_EXECUTABLE=/usr/bin/python3 when another python3 (pyenv, conda) comes first
# on PATH; NumPy must be importable by the interpreter found.
find_package(Python3 3.8 COMPONENTS Interpreter Development.Module NumPy ${gvla_py_required})
if(Python3_FOUND)
  find_package(pybind11 2.6 CONFIG ${gvla_py_required})
endif()
if(NOT Python3_FOUND OR NOT pybind11_FOUND)
  message(STATUS "gvla: the Python module is not built (needs Python 3 with its headers and NumPy, "
                 "and pybind11: apt-get install python3-dev python3-numpy pybind11-dev)")
  return()
endif()
message(STATUS "gvla: Python module for ${Python3_EXECUTABLE} (${Python3_VERSION}, NumPy ${Python3_NumPy_VERSION}), pybind11 ${pybind11_VERSION}")

set(GVLA_PYTHON_OPT "-O2;-g0" CACHE STRING "Optimisation and debug flags of the Python module")
# NO_EXTRAS: no LTO and no stripping (a link-time optimisation of one TU buys nothing).
pybind11_add_module(gvla_python MODULE NO_EXTRAS gvla_module.cpp bind_io.cpp bind_services.cpp)
set_target_properties(gvla_python PROPERTIES OUTPUT_NAME gvla
                                             LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
                                             UNITY_BUILD OFF)
target_link_libraries(gvla_python PRIVATE gvla_core gvla_warnings)
target_compile_options(gvla_python PRIVATE ${GVLA_PYTHON_OPT})
# A value of the wrong type inside a dict or a backend's answer names the types involved
# ("Unable to cast Python instance of type <class 'str'> to C++ type 'double'").
target_compile_definitions(gvla_python PRIVATE PYBIND11_DETAILED_ERROR_MESSAGES)
# The readers, tapes, bank and HTTP clients spend their time in I/O, the kernels live in
# gvla_module.cpp: the other two parts are compiled at -O1 (a third less compile time).
set(GVLA_PYTHON_IO_OPT "-O1" CACHE STRING "Optimisation of the Python module's io and service parts")
set_source_files_properties(bind_io.cpp bind_services.cpp PROPERTIES COMPILE_OPTIONS "${GVLA_PYTHON_IO_OPT}")
# The HTTP clients (gvla.OpenAIChat, gvla.OpenAIEmbedder; gvla.OpenAIVisionLocator also
# needs gvla::io) when gvla::http is built; without it the module has the knowledge bank only.
if(TARGET gvla_http)
  target_link_libraries(gvla_python PRIVATE gvla_http)
  set(gvla_py_http_defs GVLA_PYTHON_WITH_HTTP=1)
  if(TARGET gvla_io)  # the vision locator sends PNGs (gvla::io)
    list(APPEND gvla_py_http_defs GVLA_PYTHON_WITH_VISION=1)
  endif()
  set_source_files_properties(bind_services.cpp PROPERTIES COMPILE_DEFINITIONS "${gvla_py_http_defs}")
endif()
# The frame and PNG readers need gvla::io (stb); without it the module has no load_frame.
if(TARGET gvla_io)
  target_link_libraries(gvla_python PRIVATE gvla_io)
  target_compile_definitions(gvla_python PRIVATE GVLA_PYTHON_WITH_IO=1)
endif()

# Installed into <prefix>/lib/python3.X/site-packages (the posix_prefix layout, which is
# also a virtualenv's and ~/.local's); override with -DGVLA_PYTHON_INSTALL_DIR=<relative dir>
# (e.g. lib/python3/dist-packages for Debian's /usr).
if(NOT DEFINED GVLA_PYTHON_INSTALL_DIR)
  execute_process(COMMAND ${Python3_EXECUTABLE} -c
                          "import sysconfig; print(sysconfig.get_path('platlib', 'posix_prefix', vars={'platbase': '.', 'base': '.'}))"
                  OUTPUT_VARIABLE gvla_py_site OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE gvla_py_rc)
  if(NOT gvla_py_rc EQUAL 0 OR gvla_py_site STREQUAL "")
    set(gvla_py_site "${CMAKE_INSTALL_LIBDIR}/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages")
  endif()
  string(REGEX REPLACE "^\\./" "" gvla_py_site "${gvla_py_site}")
  set(GVLA_PYTHON_INSTALL_DIR "${gvla_py_site}" CACHE STRING "Where `cmake --install` puts the gvla module, relative to the prefix")
endif()
# OPTIONAL: `cmake --install` of a build tree where only headers matter (nothing built, as a
# header-only install is) must not fail for the module; the stubs are copied next to the
# module when it is built, so they are installed with it or not at all.
add_custom_command(TARGET gvla_python POST_BUILD
                   COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/gvla.pyi
                           ${CMAKE_CURRENT_BINARY_DIR}/gvla.pyi)
install(TARGETS gvla_python LIBRARY DESTINATION ${GVLA_PYTHON_INSTALL_DIR} COMPONENT python OPTIONAL)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/gvla.pyi DESTINATION ${GVLA_PYTHON_INSTALL_DIR} COMPONENT python OPTIONAL)

if(GVLA_BUILD_TESTS)
  # The pytest suite against the module in the build tree.
  add_test(NAME python COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python PROPERTIES ENVIRONMENT "PYTHONPATH=$<TARGET_FILE_DIR:gvla_python>;PYTHONDONTWRITEBYTECODE=1"
                                         TIMEOUT 600)
  # `cmake --install --component python` into a scratch prefix, then an import from there.
  add_test(NAME python_install
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DPREFIX=${CMAKE_CURRENT_BINARY_DIR}/install-test
                   -DSITE=${GVLA_PYTHON_INSTALL_DIR} -DPYTHON=${Python3_EXECUTABLE}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
endif()

# The C++ side of python/benchmarks/bench_binding.py (built only when asked for).
add_executable(gvla_python_bench EXCLUDE_FROM_ALL benchmarks/bench_binding.cpp)
set_target_properties(gvla_python_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(gvla_python_bench PRIVATE gvla_core gvla_warnings)
target_compile_options(gvla_python_bench PRIVATE ${GVLA_PYTHON_OPT})
