# SPDX-License-Identifier: Apache-2.0
# Installs the python component of BUILD_DIR into a fresh PREFIX and imports gvla from
# PREFIX/SITE with a PYTHONPATH naming only that directory.
file(REMOVE_RECURSE ${PREFIX})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${PREFIX} --component python
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed (${rc})")
endif()
if(NOT EXISTS ${PREFIX}/${SITE}/gvla.pyi)
  message(FATAL_ERROR "the type stubs were not installed next to the module")
endif()
set(ENV{PYTHONPATH} ${PREFIX}/${SITE})
set(ENV{PYTHONDONTWRITEBYTECODE} 1)
execute_process(COMMAND ${PYTHON} -c
                        "import gvla, os, sys; p = os.path.realpath(gvla.__file__); print(p); sys.exit(0 if p.startswith(os.path.realpath(sys.argv[1])) else 1)"
                        ${PREFIX}
                WORKING_DIRECTORY ${PREFIX}  # not the build tree, which holds the module too
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "gvla was not imported from the installed prefix ${PREFIX}/${SITE}")
endif()
file(REMOVE_RECURSE ${PREFIX})
