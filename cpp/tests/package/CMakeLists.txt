# A project outside hevcpp that uses its installed C++ package.
cmake_minimum_required(VERSION 3.25)
project(hevcpp_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(hevcpp 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE hevcpp::hevcore)
