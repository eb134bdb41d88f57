# The search core: one interface (index.h), one file per method, one registry.
# It depends on nothing but Eigen and OpenMP: peer libraries live in bench/peers.
#
# One static library, posebench_search, from every search/*.cpp (a new method file joins through the
# glob). Methods register from static initialisers (POSEBENCH_REGISTER_INDEX at the bottom of each
# method file), and a linker drops the archive members nothing references, their registrations with
# them, so every user links it whole: in the tree `$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_search>`, and
# the installed package (posebench::search, cmake/PosebenchPackage.cmake) says the same in its
# exported interface, so a consumer needs no flag and no list of methods.
#
# What reaches whom:
#   in the tree    the source root as include dir (includes spelled "search/..."), posebench_flags
#                  (warnings, -march), Eigen and OpenMP, as before;
#   installed      include/ (public headers as <posebench/...>) and, link-only, OpenMP's runtime:
#                  no installed header includes Eigen or omp.h, so neither Eigen's include dir nor
#                  -fopenmp reaches a consumer's compile line.
file(GLOB POSEBENCH_SEARCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(posebench_search STATIC ${POSEBENCH_SEARCH_SOURCES})
target_include_directories(posebench_search PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# PRIVATE OpenMP on a static library exports as $<LINK_ONLY:OpenMP::OpenMP_CXX>: the runtime on the
# consumer's link line, no flag on its compile line (the config file finds OpenMP again for it).
target_link_libraries(posebench_search
  PUBLIC $<BUILD_INTERFACE:posebench_flags> $<BUILD_INTERFACE:Eigen3::Eigen> $<BUILD_INTERFACE:OpenMP::OpenMP_CXX>
  PRIVATE $<BUILD_INTERFACE:Eigen3::Eigen> OpenMP::OpenMP_CXX)
set_target_properties(posebench_search PROPERTIES EXPORT_NAME search_archive OUTPUT_NAME posebench_search)

# posebench::search: what a user links (in the tree for the Python module and tests/package, and
# exported): the archive, whole.
add_library(posebench_search_package INTERFACE)
# (An export does not rename targets inside $<LINK_LIBRARY:...>: the installed name is spelled out.)
target_link_libraries(posebench_search_package INTERFACE
  "$<BUILD_INTERFACE:$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench_search>>"
  "$<INSTALL_INTERFACE:$<LINK_LIBRARY:WHOLE_ARCHIVE,posebench::search_archive>>")
set_target_properties(posebench_search_package PROPERTIES EXPORT_NAME search)
add_library(posebench::search ALIAS posebench_search_package)

# The public headers: what a user of the package includes. The others (common.h, simd.h, tree_stream.h,
# projection.h, random.h, composite.h, brute.h) are the methods' own plumbing and stay in the tree.
set(POSEBENCH_PUBLIC_HEADERS index.h registry.h saved.h recall.h)
set(POSEBENCH_PUBLIC_HEADERS ${POSEBENCH_PUBLIC_HEADERS} PARENT_SCOPE)

if(POSEBENCH_INSTALL)
  # Installed as include/posebench/<name>.h with their own includes respelled from "search/x.h" to
  # "posebench/x.h", so they resolve in the installed layout; the tree keeps its spelling.
  set(_gen ${PROJECT_BINARY_DIR}/package-include/posebench)
  foreach(h ${POSEBENCH_PUBLIC_HEADERS})
    file(READ ${CMAKE_CURRENT_SOURCE_DIR}/${h} text)
    string(REPLACE "#include \"search/" "#include \"posebench/" text "${text}")
    file(GENERATE OUTPUT ${_gen}/${h} CONTENT "${text}")
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${h})
  endforeach()
  configure_file(${PROJECT_SOURCE_DIR}/cmake/version.h.in ${_gen}/version.h @ONLY)
  install(DIRECTORY ${_gen} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT search)
  install(TARGETS posebench_search posebench_search_package EXPORT posebenchTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT search)
endif()
