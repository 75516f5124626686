# Test-only support: synthetic scenes and cameras built from opencv-doc photos.
# Linked by tests and benchmarks only; never by the server.
add_library(topomap_testing STATIC
    image_encoding.cc
    murky_water.cc
    synthetic_seabed.cc
    trajectories.cc)
target_link_libraries(topomap_testing PUBLIC
    topomap_common opencv_core opencv_imgproc opencv_imgcodecs)

topomap_add_test(NAME testing_test
    SOURCES synthetic_seabed_test.cc trajectories_test.cc
    LIBS topomap_testing)
