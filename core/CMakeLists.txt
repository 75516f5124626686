# The algorithms. Nothing here may include gRPC or SQLite headers.
add_subdirectory(common)
add_subdirectory(testing)
add_subdirectory(features)
add_subdirectory(gcs)
add_subdirectory(planning)
