find_package(GTest REQUIRED)
include(GoogleTest)

# One test executable per module; one test file per unit inside tests/<module>/.
# Tests may reach module internals (detail/ headers, Bullet, FCL) directly.
foreach(module collision tissue suture tools engine)
  file(GLOB _sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/*.cpp)
  if(_sources)
    add_executable(test_${module} ${_sources})
    target_link_libraries(test_${module} PRIVATE sutura sutura_warnings GTest::gtest GTest::gtest_main
      sutura_bullet fcl ccd nlohmann_json::nlohmann_json)
    target_include_directories(test_${module} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
    target_compile_definitions(test_${module} PRIVATE
      SUTURA_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SUTURA_BINARY_DIR="${PROJECT_BINARY_DIR}")
    # Tests whose suite name ends in "Soak" are long runs (random sweeps):
    # labelled `long`, left out of scripts/test (ctest -LE long); run them with
    # `ctest -L long` (docs/testing.md).
    gtest_discover_tests(test_${module} DISCOVERY_TIMEOUT 60 TEST_FILTER "-*Soak.*" PROPERTIES LABELS ${module})
    gtest_discover_tests(test_${module} DISCOVERY_TIMEOUT 60 TEST_FILTER "*Soak.*" PROPERTIES LABELS long
                         TIMEOUT 3600)
  endif()
endforeach()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/consumer/CMakeLists.txt)
  add_subdirectory(consumer)
endif()
