cmake_minimum_required(VERSION 3.22)
project(sutura VERSION 0.1.0 DESCRIPTION "Real-time soft-tissue cutting and suture simulation" LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

set(SUTURA_TOP_LEVEL OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(SUTURA_TOP_LEVEL ON)
endif()
option(SUTURA_BUILD_TESTS "Build the unit tests" ${SUTURA_TOP_LEVEL})
option(SUTURA_BUILD_BENCH "Build the benchmarks" ${SUTURA_TOP_LEVEL})
option(SUTURA_BUILD_APPS "Build the command-line runner" ON)

include(cmake/Dependencies.cmake)

# Warnings for our own code only; third-party headers come in as SYSTEM includes.
add_library(sutura_warnings INTERFACE)
target_compile_options(sutura_warnings INTERFACE -Wall -Wextra -Wpedantic)

# Each module is an object library whose include path only reaches the modules
# below it on the ladder (collision < tissue < suture, tools < engine), so an
# include that runs back up fails to compile.
add_subdirectory(collision)
add_subdirectory(tissue)
add_subdirectory(suture)
add_subdirectory(tools)
add_subdirectory(engine)

add_library(sutura SHARED)
add_library(sutura::sutura ALIAS sutura)
target_link_libraries(sutura
  PRIVATE sutura_collision sutura_tissue sutura_suture sutura_tools sutura_engine
  PUBLIC Eigen3::Eigen)
foreach(module collision tissue suture tools engine)
  target_include_directories(sutura PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/${module}/include>)
endforeach()
target_include_directories(sutura PUBLIC $<INSTALL_INTERFACE:include>)
set_target_properties(sutura PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})

if(SUTURA_BUILD_APPS)
  add_subdirectory(apps)
endif()

include(cmake/Install.cmake)

if(SUTURA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SUTURA_BUILD_BENCH)
  add_subdirectory(bench)
endif()
