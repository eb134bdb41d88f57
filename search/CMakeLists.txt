# The search core: one interface (index.h), one file per method, one registry.
# It depends on nothing but Eigen and OpenMP: peer libraries live in bench/peers.
file(GLOB POSEBENCH_SEARCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(posebench_search STATIC ${POSEBENCH_SEARCH_SOURCES})
target_include_directories(posebench_search PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(posebench_search PUBLIC posebench_flags Eigen3::Eigen OpenMP::OpenMP_CXX)
