# The Python client package: build/python is an importable tree (the
# sources of this folder and the stubs protoc generates from proto/ with
# Debian's grpc_python_plugin), for PYTHONPATH or a .pth file
# (docs/PYTHON.md).
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(NOT GRPC_PYTHON_PLUGIN)
  message(STATUS "grpc_python_plugin not found: no Python client package")
  return()
endif()
set(_py_out ${CMAKE_BINARY_DIR}/python)
file(GLOB_RECURSE _py_sources CONFIGURE_DEPENDS
    ${CMAKE_CURRENT_SOURCE_DIR}/topomap/*.py
    ${CMAKE_CURRENT_SOURCE_DIR}/grpc_health/*.py)
add_custom_command(
    OUTPUT ${_py_out}/topomap/v1/topomap_pb2.py
           ${_py_out}/topomap/v1/topomap_pb2_grpc.py
           ${_py_out}/grpc_health/v1/health_pb2_grpc.py
    COMMAND ${CMAKE_COMMAND} -E rm -rf ${_py_out}
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/generate_stubs.py
            ${_py_out} --proto-dir ${CMAKE_SOURCE_DIR}/proto
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/generate_stubs.py ${_py_sources}
            ${CMAKE_SOURCE_DIR}/proto/topomap/v1/topomap.proto
            ${CMAKE_SOURCE_DIR}/proto/grpc/health/v1/health.proto
    COMMENT "Python package in ${_py_out}")
add_custom_target(topomap_python ALL
    DEPENDS ${_py_out}/topomap/v1/topomap_pb2.py)

if(TOPOMAP_BUILD_TESTS)
  # The package, imported from build/python, and pip-installed offline,
  # against a real topomapd (and one with tokens and mutual TLS).
  add_test(NAME python_client_test
      COMMAND /usr/bin/python3
              ${CMAKE_CURRENT_SOURCE_DIR}/tests/topomap_package_test.py
              $<TARGET_FILE:topomapd> ${CMAKE_SOURCE_DIR}
              ${TOPOMAP_OPENCV_DATA_DIR})
  set_tests_properties(python_client_test PROPERTIES
      TIMEOUT 300 LABELS integration
      ENVIRONMENT "PYTHONPATH=${_py_out};PYTHONDONTWRITEBYTECODE=1")
endif()

# cmake --install: the package into PREFIX/lib/python3.N/dist-packages, the
# folder Debian's /usr/bin/python3 reads for its prefix (for the default
# prefix /usr/local, /usr/local/lib/python3.11/dist-packages is on its
# path). OPTIONAL: a build of the binaries alone (the Dockerfile's) has no
# package to install.
execute_process(
    COMMAND /usr/bin/python3 -c
            "import sys; print('%d.%d' % sys.version_info[:2])"
    OUTPUT_VARIABLE _py_version OUTPUT_STRIP_TRAILING_WHITESPACE)
set(TOPOMAP_PYTHON_INSTALL_DIR "lib/python${_py_version}/dist-packages"
    CACHE STRING "Where cmake --install puts the Python package (under the prefix)")
install(DIRECTORY ${_py_out}/ DESTINATION ${TOPOMAP_PYTHON_INSTALL_DIR}
        OPTIONAL PATTERN __pycache__ EXCLUDE)
