include(doctest)
add_library(hev_test_main OBJECT test_main.cpp)
target_link_libraries(hev_test_main PUBLIC doctest::doctest)

# One program per suite; every doctest case becomes its own ctest test.
foreach(suite table cycle engine machine battery gearbox vehicle conventional parallel series bas oop forward forward_hybrid loaders loaders_cache fit fastsim ga dp nlopt golden strategies series_strategies)
  add_executable(test_${suite} test_${suite}.cpp)
  target_compile_options(test_${suite} PRIVATE ${HEV_WARNINGS})
  target_compile_definitions(test_${suite} PRIVATE
    HEV_SOURCE_DIR="${PROJECT_SOURCE_DIR}" HEV_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
  target_link_libraries(test_${suite} PRIVATE hevcore hev_test_main)
  doctest_discover_tests(test_${suite} TEST_PREFIX "${suite}: ")
endforeach()

# The installed C++ package, used from a project outside this tree (find_package(hevcpp)).
if(NOT SKBUILD)
  add_test(NAME "package: find_package(hevcpp) from an outside project runs a car over a cycle"
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/package
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/package -DGENERATOR=${CMAKE_GENERATOR}
                   "-DCXX_FLAGS=${CMAKE_CXX_FLAGS}" "-DLINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/package/run.cmake)
  set_tests_properties("package: find_package(hevcpp) from an outside project runs a car over a cycle"
                       PROPERTIES TIMEOUT 600)
endif()
