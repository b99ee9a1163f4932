cmake_minimum_required(VERSION 3.16)
project(vivride_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AccelerationBlock.msg"
  "msg/VivMode.msg"
  "msg/VivState.msg"
  "msg/VehicleComfort.msg"
  "msg/ComfortEstimate.msg"
  "msg/VehicleLimit.msg"
  "msg/Advisory.msg"
  "msg/WindStats.msg"
  "msg/AnemometerWind.msg"
  "msg/LockinWatch.msg"
  "msg/EventWind.msg"
  "msg/WindState.msg"
  "srv/SetOverride.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

# The PyPI wheels of std_msgs/builtin_interfaces were built in a manylinux container and export
# that container's Python include directory (/opt/python/cp311-cp311/include/python3.11), which
# does not exist here; CMake then refuses to generate. Point such entries at this interpreter's
# real include directory (found by rosidl_generator_py's find_package(Python3)) and drop any
# other exported include directory that does not exist. On a system ROS 2 install nothing matches
# and this is a no-op.
function(vivride_fix_imported_include_dirs)
  get_directory_property(_targets IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_changed FALSE)
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      elseif(_dir MATCHES "/include/python3\\.[0-9]+$" AND Python3_INCLUDE_DIRS)
        list(APPEND _kept ${Python3_INCLUDE_DIRS})
        set(_changed TRUE)
      else()
        set(_changed TRUE)
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _kept)
      message(STATUS "vivride_msgs: ${_target}: replaced missing include dirs -> ${_kept}")
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()
vivride_fix_imported_include_dirs()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
