# A tiny downstream project: find_package(zhskin) and shade nothing more than an SH sample.
cmake_minimum_required(VERSION 3.20)
project(zhskin_consumer CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(zhskin REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE zhskin::runtime)
