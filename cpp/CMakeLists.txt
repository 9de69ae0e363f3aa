# One core library, linked by the Python module, hevsim and every ctest program.
add_library(hevcore STATIC
  src/table.cpp
  src/json_reader.cpp
  src/csv_reader.cpp
  src/cycle.cpp
  src/kernel.cpp
  src/simulation.cpp
  src/data.cpp
  src/components/engine.cpp
  src/components/machine.cpp
  src/components/battery.cpp
  src/components/gearbox.cpp
  src/components/vehicle.cpp
  src/vehicle_reader.cpp
  src/io/vehicle.cpp
  src/io/component_cache.cpp
  src/io/fit.cpp
  src/powertrains/driveline.cpp
  src/powertrains/conventional.cpp
  src/powertrains/hybrid.cpp
  src/powertrains/parallel.cpp
  src/powertrains/series.cpp
  src/powertrains/bas.cpp
  src/powertrains/oop.cpp
  src/forward/driver.cpp
  src/forward/integrator.cpp
  src/forward/cvode.cpp
  src/forward/hybrid.cpp
  src/optim/ga.cpp
  src/optim/dp.cpp
  src/optim/nlopt.cpp
  src/strategies/tlm.cpp
  src/strategies/tlst.cpp
  src/strategies/ecms.cpp
  src/strategies/plugin.cpp
  src/strategies/strategy.cpp
  src/strategies/bas_laws.cpp
  src/strategies/calibration.cpp
  src/strategies/recalibration.cpp
  src/workflows.cpp
)
add_library(hevcpp::hevcore ALIAS hevcore)
include(GNUInstallDirs)
target_include_directories(hevcore PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                          $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_options(hevcore PRIVATE ${HEV_WARNINGS})
target_compile_definitions(hevcore PRIVATE HEV_SOURCE_DATA_DIR="${PROJECT_SOURCE_DIR}"
                                           HEV_INSTALL_DATA_DIR="${CMAKE_INSTALL_FULL_DATADIR}/hevcpp")
target_link_libraries(hevcore
  PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX
  PRIVATE nlohmann_json::nlohmann_json SUNDIALS::cvode_shared SUNDIALS::nvecserial_shared ${NLOPT_LIBRARIES})

add_executable(hevsim src/hevsim/main.cpp src/hevsim/commands.cpp src/hevsim/json_out.cpp)
target_compile_options(hevsim PRIVATE ${HEV_WARNINGS})
target_compile_definitions(hevsim PRIVATE HEV_VERSION="${PROJECT_VERSION}")
target_link_libraries(hevsim PRIVATE hevcore nlohmann_json::nlohmann_json CLI11::CLI11)

if(HEV_BUILD_PYTHON)
  find_package(Python 3.10 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE src/bindings.cpp src/bindings_strategies.cpp)
  target_compile_options(_core PRIVATE ${HEV_WARNINGS})
  target_compile_definitions(_core PRIVATE HEV_VERSION="${PROJECT_VERSION}")
  target_link_libraries(_core PRIVATE hevcore)
  install(TARGETS _core DESTINATION hevcpp)
  # The CLI and the shipped data travel inside the package; the `hevsim` console script runs it.
  install(TARGETS hevsim DESTINATION hevcpp/bin)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/maps/ DESTINATION hevcpp/data/maps FILES_MATCHING PATTERN "*.json")
  # The cycles travel with their README (sources) and the licence texts of the packages they come from.
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/cycles/ DESTINATION hevcpp/data/cycles
          FILES_MATCHING PATTERN "*.csv" PATTERN "README.md" PATTERN "*.txt")
endif()

# The C++ library as a CMake package (outside the Python wheel): `cmake --install` puts the
# headers, libhevcore, hevsim, the shipped data and hevcppConfig.cmake with the exported target
# hevcpp::hevcore, so that another project says find_package(hevcpp).
if(NOT SKBUILD)
  include(CMakePackageConfigHelpers)
  set(hev_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/hevcpp)
  install(TARGETS hevcore EXPORT hevcppTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY include/hev DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(TARGETS hevsim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/maps/ DESTINATION ${CMAKE_INSTALL_DATADIR}/hevcpp/maps
          FILES_MATCHING PATTERN "*.json")
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/cycles/ DESTINATION ${CMAKE_INSTALL_DATADIR}/hevcpp/cycles
          FILES_MATCHING PATTERN "*.csv" PATTERN "README.md" PATTERN "*.txt")
  install(EXPORT hevcppTargets NAMESPACE hevcpp:: DESTINATION ${hev_cmake_dir})
  configure_package_config_file(hevcppConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/hevcppConfig.cmake
                                INSTALL_DESTINATION ${hev_cmake_dir})
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/hevcppConfigVersion.cmake
                                   COMPATIBILITY SameMinorVersion)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/hevcppConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/hevcppConfigVersion.cmake
          DESTINATION ${hev_cmake_dir})
endif()

if(HEV_BUILD_TESTS)
  add_subdirectory(tests)
endif()
