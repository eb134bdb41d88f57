# Mocap readers, forward kinematics, pose features and the on-disk pose database.
# Every .cpp here is part of the library: adding a reader is adding a file.
file(GLOB POSEBENCH_DATA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(posebench_data STATIC ${POSEBENCH_DATA_SOURCES})
target_include_directories(posebench_data PUBLIC ${CMAKE_SOURCE_DIR})
# Ground truth for query sets is computed with the search core's exact brute force.
target_link_libraries(posebench_data PUBLIC "$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_search>" posebench_flags Eigen3::Eigen nlohmann_json::nlohmann_json
                      OpenMP::OpenMP_CXX)
