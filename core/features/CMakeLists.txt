# core/features: the vision front end. Encoded bytes -> gate -> grey image ->
# preprocessing -> SIFT (and the dense texture) -> matching -> homography
# motion (or dense registration) -> visual odometry.
# libjpeg (libjpeg62-turbo, the one OpenCV decodes with) for the image
# gate's scan of the entropy-coded data before a decode.
find_package(JPEG REQUIRED)
add_library(topomap_features STATIC
    allocator_tuning.cc
    dense_registration.cc
    feature_matcher.cc
    front_end.cc
    homography_motion.cc
    image_data_check.cc
    image_gate.cc
    preprocessor.cc
    sift_extractor.cc
    visual_odometry.cc)
target_link_libraries(topomap_features PUBLIC
    topomap_common absl::span absl::str_format
    opencv_core opencv_imgproc opencv_imgcodecs opencv_features2d
    opencv_calib3d opencv_video
    PRIVATE JPEG::JPEG)

# zlib only to build a real PNG decompression bomb in image_gate_test.
find_package(ZLIB REQUIRED)
topomap_add_test(NAME features_test
    SOURCES
      allocator_tuning_test.cc
      dense_registration_test.cc
      feature_matcher_test.cc
      front_end_test.cc
      homography_motion_test.cc
      image_gate_test.cc
      preprocessor_test.cc
      sift_extractor_test.cc
    LIBS topomap_features topomap_testing ZLIB::ZLIB)

# Hundreds of frames over the synthetic seabed; a binary of its own so the
# fast unit tests stay fast.
topomap_add_test(NAME visual_odometry_test
    SOURCES visual_odometry_test.cc
    LIBS topomap_features topomap_testing)
