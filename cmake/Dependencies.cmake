# All dependencies come from Debian packages (scripts/setup installs them).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(tinyobjloader REQUIRED)
find_package(ccd REQUIRED)
find_package(fcl 0.7 REQUIRED)

# Bullet: Debian ships a double-precision build beside the float one. The engine
# uses the double build so that Bullet, FCL and Eigen all work in double. Its
# config file sets variables (with paths relative to BULLET_ROOT_DIR), not
# targets, so we wrap it in an imported target of our own.
find_package(Bullet REQUIRED CONFIGS BulletConfig-float64.cmake)
if(NOT BULLET_DEFINITIONS MATCHES "BT_USE_DOUBLE_PRECISION")
  message(FATAL_ERROR "sutura needs Bullet built in double precision (BulletConfig-float64.cmake); found: ${Bullet_CONFIG}")
endif()
if(NOT TARGET sutura_bullet)
  add_library(sutura_bullet INTERFACE IMPORTED)
  set(_bullet_libs "")
  foreach(lib LinearMath BulletCollision BulletDynamics BulletSoftBody)
    find_library(SUTURA_${lib}_LIBRARY NAMES ${lib}-float64
      HINTS "${BULLET_ROOT_DIR}/${BULLET_LIBRARY_DIRS}" REQUIRED NO_DEFAULT_PATH)
    list(APPEND _bullet_libs "${SUTURA_${lib}_LIBRARY}")
  endforeach()
  # Link order matters for static builds: dependants first.
  list(REVERSE _bullet_libs)
  set_target_properties(sutura_bullet PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${BULLET_ROOT_DIR}/${BULLET_INCLUDE_DIR}"
    INTERFACE_COMPILE_DEFINITIONS "BT_USE_DOUBLE_PRECISION"
    INTERFACE_LINK_LIBRARIES "${_bullet_libs}")
endif()

# sutura_module(<name> PUBLIC <lower modules...> PRIVATE <third-party...>)
# Declares the object library sutura_<name> from <name>/src/*.cpp.
function(sutura_module name)
  cmake_parse_arguments(ARG "" "" "PUBLIC;PRIVATE" ${ARGN})
  file(GLOB _sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/${name}/src/*.cpp)
  if(NOT _sources)
    # A module with no sources yet is header-only: keep the ladder, skip the objects.
    add_library(sutura_${name} INTERFACE)
    target_include_directories(sutura_${name} INTERFACE ${PROJECT_SOURCE_DIR}/${name}/include)
    target_link_libraries(sutura_${name} INTERFACE ${ARG_PUBLIC})
    return()
  endif()
  add_library(sutura_${name} OBJECT ${_sources})
  target_include_directories(sutura_${name} PUBLIC ${PROJECT_SOURCE_DIR}/${name}/include)
  target_link_libraries(sutura_${name} PUBLIC ${ARG_PUBLIC} PRIVATE sutura_warnings ${ARG_PRIVATE})
endfunction()
