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

# The command line's mesh generators: `sutura transect` cuts the generated vessel
# across with the incision in one edit and fails unless that leaves two pieces.
if(TARGET sutura_cli)
  add_test(NAME Cli.TransectLeavesTwoPiecesWithOpenRims
           COMMAND sutura_cli transect --out ${CMAKE_CURRENT_BINARY_DIR}/cli_transected.obj --radius 1.5e-3
                   --length 25e-3 --rings 26 --around 12 --at 12.5e-3 --gap 5e-3)
  set_tests_properties(Cli.TransectLeavesTwoPiecesWithOpenRims PROPERTIES LABELS apps
                       PASS_REGULAR_EXPRESSION "326 vertices, 624 triangles, 12 edges cut, 12 vertices snapped")
  # The suture scenes' two ends (assets/transected_ends.obj) are this command's
  # output: regenerated and compared byte for byte, so the asset cannot drift
  # from the incision code that makes it.
  add_test(NAME Cli.TransectMakesTheSutureScenesEnds
           COMMAND sutura_cli transect --out ${CMAKE_CURRENT_BINARY_DIR}/cli_suture_ends.obj --radius 1.5e-3
                   --length 20e-3 --rings 20 --around 12 --at 10e-3 --gap 5e-3)
  set_tests_properties(Cli.TransectMakesTheSutureScenesEnds PROPERTIES LABELS apps FIXTURES_SETUP suture_ends
                       PASS_REGULAR_EXPRESSION "258 vertices, 480 triangles, 16 edges cut, 16 vertices snapped")
  add_test(NAME Cli.TheSutureScenesEndsAreTheTransectOutput
           COMMAND ${CMAKE_COMMAND} -E compare_files ${CMAKE_CURRENT_BINARY_DIR}/cli_suture_ends.obj
                   ${PROJECT_SOURCE_DIR}/assets/transected_ends.obj)
  set_tests_properties(Cli.TheSutureScenesEndsAreTheTransectOutput PROPERTIES LABELS apps FIXTURES_REQUIRED suture_ends)
  add_test(NAME Cli.TransectOutsideTheVesselNamesTheOption
           COMMAND sutura_cli transect --out ${CMAKE_CURRENT_BINARY_DIR}/cli_bad.obj --at 0.1)
  set_tests_properties(Cli.TransectOutsideTheVesselNamesTheOption PROPERTIES LABELS apps
                       PASS_REGULAR_EXPRESSION "error: --at")
endif()
