cmake_minimum_required(VERSION 3.25)

if(NOT SKBUILD_PROJECT_NAME)
  set(SKBUILD_PROJECT_NAME hevcpp)
  set(SKBUILD_PROJECT_VERSION 0.1.0)
  message(WARNING
    "Configuring outside scikit-build-core: fine for C++ work (ctest, hevsim). "
    "For the Python package use `pip install .` "
    "(developers: `pip install --no-build-isolation -ve .`).")
endif()

project(${SKBUILD_PROJECT_NAME} VERSION ${SKBUILD_PROJECT_VERSION} LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(HEV_WERROR "Treat compiler warnings as errors" OFF)
option(HEV_BUILD_TESTS "Build the ctest suites" ON)
if(SKBUILD)
  set(hev_python_default ON)
else()
  set(hev_python_default OFF)
endif()
option(HEV_BUILD_PYTHON "Build the pybind11 module hevcpp._core" ${hev_python_default})

# A missing system library stops here with the Debian package that provides it.
macro(hev_require pkg debian)
  find_package(${pkg} ${ARGN} QUIET)
  if(NOT ${pkg}_FOUND)
    message(FATAL_ERROR "${pkg} not found: install the Debian package `${debian}` (apt-get install ${debian})")
  endif()
endmacro()

hev_require(Eigen3 libeigen3-dev 3.3 NO_MODULE)
hev_require(SUNDIALS libsundials-dev 6.4)
hev_require(NLopt libnlopt-cxx-dev)
hev_require(nlohmann_json nlohmann-json3-dev 3.10)
hev_require(CLI11 libcli11-dev 2.1 CONFIG)
if(HEV_BUILD_TESTS)
  hev_require(doctest doctest-dev)
endif()
find_package(OpenMP COMPONENTS CXX)
if(NOT OpenMP_CXX_FOUND)
  message(FATAL_ERROR "OpenMP for C++ not found: install g++ (Debian package `g++`), whose libgomp provides it")
endif()

set(HEV_WARNINGS -Wall -Wextra -Wpedantic)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  # GCC 12 reports false -Wrestrict positives inside libstdc++'s string concatenation (GCC bug 105329).
  list(APPEND HEV_WARNINGS -Wno-restrict)
endif()
if(HEV_WERROR)
  list(APPEND HEV_WARNINGS -Werror)
endif()

if(HEV_BUILD_TESTS)
  enable_testing()
endif()
add_subdirectory(cpp)
