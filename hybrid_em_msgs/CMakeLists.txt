# 3.21: the directory property IMPORTED_TARGETS used by the wheel workaround below.
cmake_minimum_required(VERSION 3.21)
project(hybrid_em_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AircraftState.msg"
  "msg/PowerSplitSetpoint.msg"
  "msg/SolverDiagnostics.msg"
  "msg/GuidanceProfile.msg"
  "msg/PlanChange.msg"
  "srv/GetGuidance.srv"
  "srv/AmendFlightPlan.srv"
  DEPENDENCIES std_msgs
)

# Workaround for ROS 2 Jazzy installed from PyPI wheels: their CMake
# exports put a non-existent include directory of the wheel build machine (/opt/python/cp3XX-...)
# on the imported *__rosidl_generator_py targets (std_msgs, builtin_interfaces, service_msgs, ...).
# Replace those entries with this machine's Python and NumPy include directories. It must run after
# rosidl_generate_interfaces(), which is what imports service_msgs. On an apt ROS install no target
# carries such an entry, so this changes nothing.
get_directory_property(_hybrid_em_imported_targets IMPORTED_TARGETS)
foreach(_target IN LISTS _hybrid_em_imported_targets)
  if(NOT _target MATCHES "__rosidl_generator_py$")
    continue()
  endif()
  get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _includes)
    continue()
  endif()
  set(_kept "")
  set(_dropped FALSE)
  foreach(_dir IN LISTS _includes)
    if(_dir MATCHES "^/opt/python/")
      set(_dropped TRUE)
    else()
      list(APPEND _kept "${_dir}")
    endif()
  endforeach()
  if(_dropped)
    if(NOT Python3_NumPy_INCLUDE_DIRS)
      find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
    endif()
    list(APPEND _kept ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    message(STATUS "hybrid_em_msgs: fixed wheel include directories of ${_target}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
