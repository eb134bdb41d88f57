# Mocap readers, forward kinematics, pose features and the on-disk pose database.
# Every .cpp here is part of the library: adding a reader is adding a file.
file(GLOB POSEBENCH_DATA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(posebench_data STATIC ${POSEBENCH_DATA_SOURCES})
target_include_directories(posebench_data PUBLIC ${CMAKE_SOURCE_DIR})
# No search library: the query sets' ground truth comes from an exact k-NN function the caller passes
# (database.h, ExactKnn). Only header-only types are taken from search/ (MatrixView, random.h).
target_link_libraries(posebench_data PUBLIC posebench_flags Eigen3::Eigen nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX)
