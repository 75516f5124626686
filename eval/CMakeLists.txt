# The evaluation: a scene generator with ground truth and the papers'
# experiments, run through a real topomapd (docs/EVALUATION.md).
find_package(gRPC CONFIG QUIET)
find_package(nlohmann_json 3 REQUIRED)

add_library(topomap_eval_scene STATIC
    scene/water_conditions.cc
    scene/scenario.cc)
target_link_libraries(topomap_eval_scene PUBLIC
    topomap_testing topomap_common opencv_core opencv_imgproc absl::statusor
    absl::strings)
target_include_directories(topomap_eval_scene PUBLIC ${CMAKE_SOURCE_DIR})

add_library(topomap_eval_lib STATIC
    experiment_util.cc
    metrics.cc
    reference_chain.cc
    revisit_oracle.cc
    service_runner.cc
    experiments.cc
    generalise_experiment.cc
    loop_closure_experiments.cc)
target_link_libraries(topomap_eval_lib PUBLIC
    topomap_eval_scene topomap_client topomap_engine topomap_storage
    opencv_features2d opencv_calib3d opencv_imgcodecs
    nlohmann_json::nlohmann_json)

add_executable(topomap_eval topomap_eval_main.cc)
target_link_libraries(topomap_eval PRIVATE topomap_eval_lib)

topomap_add_test(NAME eval_test
    SOURCES metrics_test.cc reference_chain_test.cc scene/scenario_test.cc
        scene/water_conditions_test.cc
    LIBS topomap_eval_lib)

# The small configuration of the whole evaluation against the real server,
# with the bounds a regression must not cross.
if(TOPOMAP_BUILD_TESTS AND EXISTS ${CMAKE_SOURCE_DIR}/tests/server_process.cc)
  topomap_add_test(NAME eval_small_test
      SOURCES eval_small_test.cc
      LIBS topomap_eval_lib topomap_test_support
      LABELS integration
      TIMEOUT 900)
  add_dependencies(eval_small_test topomapd)
endif()

# A scene built from outside (eval/outside: its own seabed, water and
# trajectory, rendered in Python) through the real topomapd and the Python
# client, with the issue's bounds against the plain chain.
if(TOPOMAP_BUILD_TESTS AND TARGET topomap_python)
  add_test(NAME outside_eval_test
      COMMAND /usr/bin/python3
              ${CMAKE_CURRENT_SOURCE_DIR}/outside/outside_eval_test.py
              $<TARGET_FILE:topomapd>)
  set_tests_properties(outside_eval_test PROPERTIES
      TIMEOUT 600 LABELS integration
      ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;PYTHONDONTWRITEBYTECODE=1")
endif()
