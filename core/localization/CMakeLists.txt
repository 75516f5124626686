# Localisation of a perception against a sensor's GCS map.
add_library(topomap_localization localizer.cc)
target_link_libraries(topomap_localization PUBLIC topomap_gcs topomap_common)

topomap_add_test(NAME localization_test SOURCES localizer_test.cc
                 LIBS topomap_localization)
